# e2e (issue 13): PX4-like HALE on offboard path setpoints, as px4_envelope_faults.yaml, but the
# pilot's OFFBOARD at 30 s meets PX4 v1.16's lock-up (real SIH, 2026-12-25, one flight in
# four): its attitude setpoint NaN from the switch on (ATTITUDE_TARGET q NaN), the HOLD bank
# kept. The monitor must trip (setpoint) at once, not after the turn check's 6.6 s.
name: e2e_px4_envelope_nan_setpoint
duration_s: 40
seed: 23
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
    - {kind: attitude_setpoint_nan, sysid: 1, start_s: 30}
  mode_changes:
    - {t_s: 30, sysid: 1, mode: OFFBOARD}
