# Target reported by a tracker with FOLLOW_TARGET (msg 144) instead of its own
# GLOBAL_POSITION_INT; the target drives a constant-rate circle (radius 5 / 0.0349 = 143 m).
name: ardupilot_hale_turn_follow_target
description: ArduPlane-like HALE, target on a constant turn, FOLLOW_TARGET from a tracker
duration_s: 400
seed: 3
vehicles:
  - profile: ardupilot
    airspeed_m_s: 22
    roll_limit_deg: 50
    r_min_m: 75
    turn_efficiency: 0.9
    start_lat_deg: -35.3620
    start_lon_deg: 149.1660
    start_alt_m: 700.0
target:
  sysid: 42
  compid: 158
  message: follow_target
  rate_hz: 2
  pos_noise_std_m: 3.0
  vel_noise_std_m_s: 0.5
  latency_s: 0.4
  motion:
    kind: turn
    speed_m_s: 5
    turn_rate_deg_s: 2.0
    heading_deg: 90
