# ArduPlane, HALE, time-optimal plan flown as a carrot point 8 s (160 m) ahead on the planned path
# (DO_REPOSITION in GUIDED, altitude kept). Radius "auto" leaves room for a moving target.
link:
  autopilot: "udpin:127.0.0.1:14550"
  autopilot_sysid: 1
vehicle:
  profile: ardupilot
  model: hale
  airspeed_m_s: 20.0
  r_min_m: 80.0
  roll_limit_deg: 45.0
target:
  source: global_position_int
  sysid: 2
guidance:
  law: time-optimal
  radius: auto
  radius_margin_m: 5.0
  direction: ccw
output:
  style: waypoints
  rate_hz: 10
  lookahead_s: 8.0
  ardupilot_waypoint_message: do_reposition
  command_period_s: 1.0
