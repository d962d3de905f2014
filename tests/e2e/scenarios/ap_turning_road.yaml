# e2e: ArduPlane-like HALE with realistic turns (eff 0.9, 0.3 s bank lag), convoy at 4 m/s on a
# road with three rounded corners, light steady wind.
name: e2e_ap_turning_road
duration_s: 150
seed: 13
vehicles:
  - profile: ardupilot
    model: hale
    start_alt_m: 684.0
    heading_deg: 0
    airspeed_m_s: 20
    roll_limit_deg: 50
    r_min_m: 80
    bank_lag_s: 0.3
    turn_efficiency: 0.9
    mode: GUIDED
wind:
  east_m_s: 2.0
  north_m_s: -1.0
target:
  sysid: 2
  rate_hz: 5
  pos_noise_std_m: 1.0
  vel_noise_std_m_s: 0.2
  latency_s: 0.1
  motion:
    kind: waypoints
    waypoints_en_m: [[300, 250], [600, 250], [600, 600], [200, 800], [-200, 800]]
    corner_radius_m: 40
    speed_m_s: 4
