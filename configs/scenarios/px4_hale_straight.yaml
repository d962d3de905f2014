# PX4 profile: the aircraft starts in HOLD (loiter); the companion must stream setpoints before
# OFFBOARD is taken. Target drives a straight road at 6 m/s (30 % of airspeed).
name: px4_hale_straight
description: PX4-like HALE, straight-road target at 6 m/s
duration_s: 400
seed: 5
vehicles:
  - profile: px4
    model: hale
    endpoint: udpin:127.0.0.1:14540
    start_lat_deg: -35.3650
    start_lon_deg: 149.1620
    start_alt_m: 684.0
    heading_deg: 0
    airspeed_m_s: 20
    roll_limit_deg: 45
    r_min_m: 80
    bank_lag_s: 0.3
    mode: HOLD
    com_of_loss_t_s: 1.0
    wp_loiter_radius_m: 80
target:
  rate_hz: 5
  pos_noise_std_m: 1.0
  vel_noise_std_m_s: 0.2
  latency_s: 0.1
  motion:
    kind: straight
    speed_m_s: 6
    heading_deg: 20
