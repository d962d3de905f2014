# e2e / bench_convoy_models: ArduPlane-like HALE over a convoy that stops and goes on a road
# with corners (6 m/s cruise, 25 s go, 8 s stopped, 1.5 m/s^2), light steady wind.
name: e2e_ap_stop_and_go
duration_s: 180
seed: 14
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
    kind: stop_and_go
    waypoints_en_m: [[300, 250], [700, 250], [700, 650], [300, 850], [-300, 850]]
    corner_radius_m: 15
    speed_m_s: 6
    go_s: 25
    stop_s: 8
    accel_m_s2: 1.5
