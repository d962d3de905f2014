# PX4 fixed-wing, MALE (3D model on SO(3), §2.2), Lyapunov body-rate law eq. 2.9-2.11 (damped:
# guidance.vertical), the circle 100 m above the target, flown as offboard path setpoints in
# OFFBOARD (the law's turn as the path's curvature, on the law's own roll about the real nose;
# TECS holds the circle's height and the airspeed).
link:
  autopilot: "udpin:127.0.0.1:14540"
  autopilot_sysid: 1
vehicle:
  profile: px4
  model: male
  airspeed_m_s: 20.0
  r_min_m: 80.0
  roll_limit_deg: 45.0
  roll_rate_max_rad_s: 0.3
  pitch_rate_max_rad_s: 0.3
target:
  source: follow_target
  sysid: 2
guidance:
  law: lyapunov3d
  radius: auto
  direction: ccw
  a_rad_s: 0.15
  eps_m: 10.0
  sigma: 4.0
  # eq. 2.8's V with vertical damping (docs/design.md, issue 12 §3); "paper": eq. 2.9-2.11
  vertical: damped
  height_above_target_m: 100.0
output:
  style: path
  rate_hz: 25
