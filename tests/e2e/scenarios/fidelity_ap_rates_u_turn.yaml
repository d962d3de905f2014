# Fidelity case (4, docs/fidelity.md): the real_sitl flight "arduplane rates, u-turn road 6 m/s, R
# 200 m" on the stub. Real engagement state (record.json, t_boot 62.3 s): ENU (71.1, 301.9) m from
# home, 99.2 m up, heading -89.7 deg (from East, counter-clockwise), 23.6 m/s over ground. The stub
# reaches it by flying wings level in FBWA from the start for 40 s at its airspeed (the line start
# = that state minus 40 s x airspeed along the heading), then the pilot switches to GUIDED
# (scripted 39.95 s, seen in the 40 s HEARTBEAT). Target: flight.u_turn_road(6.0), its first leg
# started 240 m earlier so that it is at (-300, 700) at t = 40 s; exact positions, 5 Hz, no noise,
# no latency (the real target: GLOBAL_POSITION_INT from system 2 at 5 Hz on loopback). Written by
# hand from the tlog; test_fidelity.py checks both (the aircraft at the engagement within 3 m / 3
# deg of REAL, the target on the tests.real_sitl.flight path within 0.5 m).
name: fidelity_ap_rates_u_turn
duration_s: 340  # 40 s to the engagement + the real flight's 300 s
seed: 24
origin_lat_deg: -35.3632621
origin_lon_deg: 149.1652374
origin_alt_m: 584.1
vehicles:
  - profile: ardupilot
    model: hale
    start_lat_deg: -35.35206962
    start_lon_deg: 149.16596540
    start_alt_m: 683.3
    heading_deg: -89.7
    airspeed_m_s: 23.5        # plane.parm AIRSPEED_CRUISE 22 m/s EAS = 23.5 m/s true at 684 m
    roll_limit_deg: 65        # ROLL_LIMIT_DEG in plane.parm
    turn_efficiency: 0.70     # measured on --model plane (docs/real_sitl.md)
    bank_lag_s: 0.25          # plane.parm RLL2SRV_TCONST: the roll loop's time constant
    bank_delay_s: 0.4         # and the dead time before it (roll loop, EKF, stream): the hold limit-cycled without its lead
    bank_rate_max_deg_s: 90   # plane.parm RLL2SRV_RMAX: the bang-bang corrections could not be flown through it
    mode: FBWA
target:
  sysid: 2
  rate_hz: 5
  pos_noise_std_m: 0.0
  vel_noise_std_m_s: 0.0
  latency_s: 0.0
  motion:
    kind: waypoints
    speed_m_s: 6.0
    corner_radius_m: 0
    waypoints_en_m: [[-540, 700], [600, 700], [603.106, 700.409], [606, 701.608], [608.485, 703.515], [610.392, 706], [611.591, 708.894], [612, 712], [611.591, 715.106], [610.392, 718], [608.485, 720.485], [606, 722.392], [603.106, 723.591], [600, 724], [-400, 724]]
faults:
  mode_changes:
    - {t_s: 39.95, sysid: 1, mode: GUIDED}
