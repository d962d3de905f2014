# Convoy on a road with rounded corners (not looped: it stops at the last waypoint).
# Realistic aircraft: ArduPlane SITL-like turn efficiency 0.75, 0.5 s bank lag, steady wind.
name: ardupilot_hale_convoy_corners
description: ArduPlane-like HALE, target drives a cornered road at 5 m/s, 3 m/s wind
duration_s: 600
seed: 2
vehicles:
  - profile: ardupilot
    model: hale
    start_lat_deg: -35.3660
    start_lon_deg: 149.1640
    start_alt_m: 684.0
    heading_deg: 45
    airspeed_m_s: 20
    roll_limit_deg: 45
    r_min_m: 80
    bank_lag_s: 0.5
    turn_efficiency: 0.75
    mode: GUIDED
    guided_timeout_s: 3
    wp_loiter_radius_m: 60
target:
  rate_hz: 5
  pos_noise_std_m: 1.5
  vel_noise_std_m_s: 0.2
  latency_s: 0.15
  dropout_prob: 0.01
  motion:
    kind: waypoints
    speed_m_s: 5
    corner_radius_m: 12
    waypoints_en_m: [[0, 0], [600, 0], [600, 500], [0, 800], [-400, 300]]
wind:
  east_m_s: 3.0
  north_m_s: 0.0
