# The paper's base case (§2.1, §3): an ideal Dubins HALE aircraft, a stationary target, still air.
# Ideal vehicle (turn_efficiency 1, no bank lag) so the minimum-radius circle is exactly flyable.
name: ardupilot_hale_stationary
description: ArduPlane-like HALE, stationary target, no wind, ideal turns
duration_s: 300
seed: 1
vehicles:
  - profile: ardupilot
    model: hale
    endpoint: udpin:127.0.0.1:14550
    start_lat_deg: -35.3650
    start_lon_deg: 149.1620
    start_alt_m: 684.0
    heading_deg: 0
    airspeed_m_s: 20
    roll_limit_deg: 45
    r_min_m: 80
    mode: LOITER
target:
  sysid: 2
  rate_hz: 5
  pos_noise_std_m: 0.5
  vel_noise_std_m_s: 0.1
  latency_s: 0.05
  motion:
    kind: stationary
