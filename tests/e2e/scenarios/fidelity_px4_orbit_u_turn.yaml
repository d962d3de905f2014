# Fidelity case (3, docs/fidelity.md): the real_sitl flight "px4 DO_ORBIT baseline, target 3 m/s, R
# 60 m" on the stub. Real engagement state (tlog, t_boot 31.36 s, when the daemon engaged in HOLD;
# the target started 6.82 s later): ENU (-0.6, 232.2) m from home, 100.7 m up, heading 88.7 deg
# (from East, counter-clockwise), 9.97 m/s over ground. The stub reaches it by flying wings level
# in POSCTL from the start for 40 s at its airspeed (the line start = that state minus 40 s x
# airspeed along the heading), then the pilot switches to HOLD (scripted 39.95 s, seen in the 40 s
# HEARTBEAT). Target: flight.u_turn_road(3.0, north_m=300.0), at (-300, 300) at t = 46.82 s (6.82 s
# after HOLD, as in the real flight); exact positions, 5 Hz, no noise, no latency (the real target:
# GLOBAL_POSITION_INT from system 2 at 5 Hz on loopback). Written by hand from the tlog;
# test_fidelity.py checks both (the aircraft at the engagement within 3 m / 3 deg of REAL, the
# target on the tests.real_sitl.flight path within 0.5 m).
name: fidelity_px4_orbit_u_turn
duration_s: 240
seed: 23
origin_lat_deg: 47.3977763
origin_lon_deg: 8.5455932
origin_alt_m: 489.6
vehicles:
  - profile: px4
    model: hale
    start_lat_deg: 47.39482941
    start_lon_deg: 8.54541698
    start_alt_m: 590.3
    heading_deg: 88.7
    airspeed_m_s: 14.0        # the SIH airplane's steady airspeed (12-14.4 m/s measured)
    roll_limit_deg: 50        # FW_R_LIM default (not set by airframe 10041)
    turn_efficiency: 1.0
    mode: POSCTL
    com_of_loss_t_s: 1.0      # COM_OF_LOSS_T default
target:
  sysid: 2
  rate_hz: 5
  pos_noise_std_m: 0.0
  vel_noise_std_m_s: 0.0
  latency_s: 0.0
  motion:
    kind: waypoints
    speed_m_s: 3.0
    corner_radius_m: 0
    waypoints_en_m: [[-440.46, 300], [600, 300], [603.106, 300.409], [606, 301.608], [608.485, 303.515], [610.392, 306], [611.591, 308.894], [612, 312], [611.591, 315.106], [610.392, 318], [608.485, 320.485], [606, 322.392], [603.106, 323.591], [600, 324], [-400, 324]]
faults:
  mode_changes:
    - {t_s: 39.95, sysid: 1, mode: HOLD}
