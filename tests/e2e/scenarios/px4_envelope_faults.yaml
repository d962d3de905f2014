# e2e (issue 13): PX4-like HALE on offboard path setpoints around a stationary target. It loiters
# in HOLD (NAV_LOITER_RAD 80 m, clockwise) until the pilot selects OFFBOARD at 42 s; the daemon
# captures C (R 80 m, counter-clockwise). Then the roll jams wings level (70-84 s): the monitor
# must trip (response); the daemon stops streaming and PX4's COM_OF_LOSS_T failsafe puts it in
# HOLD. (Re-entering OFFBOARD needs a setpoint stream first, which the daemon stops for good
# once OFFBOARD is left: one trip per PX4 run.)
name: e2e_px4_envelope_faults
duration_s: 88
seed: 22
vehicles:
  - profile: px4
    model: hale
    start_lat_deg: -35.363262
    start_lon_deg: 149.165237
    start_alt_m: 684.0
    heading_deg: 90
    airspeed_m_s: 20
    roll_limit_deg: 45
    r_min_m: 80
    bank_lag_s: 0.3
    mode: HOLD
target:
  sysid: 2
  rate_hz: 5
  pos_noise_std_m: 0.5
  vel_noise_std_m_s: 0.1
  latency_s: 0.05
  motion:
    kind: stationary
    start_lat_deg: -35.363262
    start_lon_deg: 149.165237
faults:
  vehicle_faults:
    - {kind: roll_stuck, sysid: 1, start_s: 70, end_s: 84, value: 0}
  mode_changes:
    - {t_s: 42, sysid: 1, mode: OFFBOARD}
