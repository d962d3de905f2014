# Stop-and-go convoy on a cornered road: 40 s driving at 5 m/s, 20 s stopped, 1 m/s^2.
name: px4_hale_stop_and_go
description: PX4-like HALE, stop-and-go target on a road with corners
duration_s: 600
seed: 6
vehicles:
  - profile: px4
    airspeed_m_s: 20
    roll_limit_deg: 40
    r_min_m: 70
    turn_efficiency: 0.85
    endpoint: udpin:127.0.0.1:14540
target:
  motion:
    kind: stop_and_go
    speed_m_s: 5
    go_s: 40
    stop_s: 20
    accel_m_s2: 1.0
    waypoints_en_m: [[0, 0], [500, 100], [700, 500]]
    corner_radius_m: 20
