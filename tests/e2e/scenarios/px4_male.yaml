# e2e: PX4-like MALE rigid body (eq. 2.5) with per-axis rate limits, starting 40 m
# below the wanted circle (100 m above a stationary target), target ~390 m away.
# The pilot switches from HOLD to OFFBOARD at 20 s. The target is reported with FOLLOW_TARGET.
name: e2e_px4_male
duration_s: 400
seed: 16
vehicles:
  - profile: px4
    model: male
    start_alt_m: 644.0
    heading_deg: 0
    airspeed_m_s: 20
    roll_limit_deg: 30
    r_min_m: 80
    body_rate_limits_rad_s: [0.5, 0.3, 0.3]
    mode: HOLD
    com_of_loss_t_s: 5
target:
  sysid: 2
  message: follow_target
  rate_hz: 5
  pos_noise_std_m: 0.5
  vel_noise_std_m_s: 0.1
  latency_s: 0.05
  motion:
    kind: stationary
    start_lat_deg: -35.361008
    start_lon_deg: 149.168541
faults:
  mode_changes:
    - {t_s: 20, sysid: 1, mode: OFFBOARD}
