# Seeded random target (OU speed and heading) and gusty wind: the target's path is unknown
# in advance (paper §4.2, "behaviour unknown"), the wind is not steady.
name: ardupilot_hale_random_gusts
description: ArduPlane-like HALE, random-walk target, 5 m/s wind with 1.5 m/s gusts
duration_s: 600
seed: 4
vehicles:
  - profile: ardupilot
    airspeed_m_s: 20
    roll_limit_deg: 45
    r_min_m: 90
    bank_lag_s: 0.4
    turn_efficiency: 0.75
    mode: LOITER
target:
  rate_hz: 4
  pos_noise_std_m: 2.0
  vel_noise_std_m_s: 0.3
  latency_s: 0.2
  dropout_prob: 0.05
  motion:
    kind: random
    speed_m_s: 5
    speed_std_m_s: 1.5
    speed_tau_s: 30
    heading_deg: 30
    heading_std_deg: 40
    heading_tau_s: 60
wind:
  east_m_s: -4.0
  north_m_s: 3.0
  gust_std_m_s: 1.5
  gust_tau_s: 8
