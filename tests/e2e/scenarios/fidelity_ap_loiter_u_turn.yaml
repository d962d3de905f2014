# Fidelity case (5, docs/fidelity.md): the real_sitl flight "arduplane autopilot-loiter baseline,
# u-turn road 6 m/s, R 200 m" (test_arduplane.py::test_rates_beat_the_autopilot_loiter_baseline,
# 2026-12-24) on the stub. Real engagement state (record.json, t_boot 62.4 s): ENU (70.8, 300.2)
# m from home, 99.1 m up, heading -89.6 deg (from East, counter-clockwise), 23.6 m/s over ground.
# Built as case 4's scenario (the same line start construction, the same airframe, the same
# target path and schedule); only the start and the daemon's config
# (ardupilot_hale_autopilot_loiter.yaml) differ.
name: fidelity_ap_loiter_u_turn
duration_s: 240
seed: 24
origin_lat_deg: -35.3632621
origin_lon_deg: 149.1652374
origin_alt_m: 584.1
vehicles:
  - profile: ardupilot
    model: hale
    start_lat_deg: -35.35208497
    start_lon_deg: 149.16595296
    start_alt_m: 683.3
    heading_deg: -89.6
    airspeed_m_s: 23.5        # plane.parm AIRSPEED_CRUISE 22 m/s EAS = 23.5 m/s true at 684 m
    roll_limit_deg: 65        # ROLL_LIMIT_DEG in plane.parm
    turn_efficiency: 0.70     # measured on --model plane (docs/real_sitl.md)
    bank_lag_s: 0.25          # plane.parm RLL2SRV_TCONST: the roll loop's time constant
    bank_delay_s: 0.4         # and the dead time before it (roll loop, EKF, stream): the hold limit-cycled without its lead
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
