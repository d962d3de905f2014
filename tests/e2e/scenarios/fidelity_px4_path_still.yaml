# Fidelity case (1, docs/fidelity.md): the real_sitl flight "px4 path, still target, R 60 m" on the
# stub. Real engagement state (tlog, t_boot 38.20 s): ENU (43.4, 281.6) m from home, 97.3 m up,
# heading -16.1 deg (from East, counter-clockwise), 11.7 m/s over ground. The stub reaches it by
# flying wings level in POSCTL from the start for 40 s at its airspeed (the line start = that state
# minus 40 s x airspeed along the heading), then the pilot switches to OFFBOARD (scripted 39.95 s,
# seen in the 40 s HEARTBEAT). Target: flight.still(north_m=300.0), at (0, 300) m; exact positions,
# 5 Hz, no noise, no latency (the real target: GLOBAL_POSITION_INT from system 2 at 5 Hz on
# loopback). Written by hand from the tlog; test_fidelity.py checks both (the aircraft at the
# engagement within 3 m / 3 deg of REAL, the target on the tests.real_sitl.flight path within 0.5
# m).
name: fidelity_px4_path_still
duration_s: 240
seed: 21
origin_lat_deg: 47.3977763
origin_lon_deg: 8.5455932
origin_alt_m: 489.6
vehicles:
  - profile: px4
    model: hale
    start_lat_deg: 47.40170549
    start_lon_deg: 8.53904085
    start_alt_m: 586.9
    heading_deg: -16.1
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
    kind: stationary
    start_lat_deg: 47.40047445
    start_lon_deg: 8.5455932
faults:
  mode_changes:
    - {t_s: 39.95, sysid: 1, mode: OFFBOARD}
