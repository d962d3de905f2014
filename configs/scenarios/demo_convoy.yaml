# Convoy-protection demo: one ArduPlane-like HALE aircraft, a ground vehicle driving a road with
# corners at 5 m/s (25 % of airspeed), realistic GNSS noise, 0.2 s latency, 2 % dropouts,
# a steady 4 m/s wind with light gusts. The aircraft starts airborne in LOITER, armed.
name: demo_convoy
description: HALE orbits a convoy driving a road with corners (ArduPlane profile)
duration_s: 900
seed: 7
physics_rate_hz: 50
origin_lat_deg: -35.363262
origin_lon_deg: 149.165237
origin_alt_m: 584.0
vehicles:
  - sysid: 1
    profile: ardupilot
    model: hale
    endpoint: udpin:127.0.0.1:14550
    start_lat_deg: -35.365
    start_lon_deg: 149.163
    start_alt_m: 684.0
    heading_deg: 90
    airspeed_m_s: 20
    roll_limit_deg: 45
    r_min_m: 80
    bank_lag_s: 0.5
    turn_efficiency: 0.75
    mode: LOITER
    armed: true
    guided_timeout_s: 3
    wp_loiter_radius_m: 60
target:
  sysid: 2
  compid: 1
  message: global_position_int
  rate_hz: 5
  pos_noise_std_m: 2.0
  vel_noise_std_m_s: 0.3
  latency_s: 0.2
  dropout_prob: 0.02
  motion:
    kind: waypoints
    speed_m_s: 5
    corner_radius_m: 15
    loop: true
    waypoints_en_m:
      - [0, 0]
      - [800, 0]
      - [800, 600]
      - [200, 900]
      - [-300, 400]
wind:
  east_m_s: 3.0
  north_m_s: -2.5
  gust_std_m_s: 1.0
  gust_tau_s: 15
