# PX4 fixed-wing, HALE: the baseline -- PX4's own orbit (MAV_CMD_DO_ORBIT, flown in HOLD)
# around the predicted centre, re-sent as the centre moves.
link:
  autopilot: "udpin:127.0.0.1:14540"
  autopilot_sysid: 1
vehicle:
  profile: px4
  model: hale
  airspeed_m_s: 20.0
  r_min_m: 80.0
  roll_limit_deg: 45.0
target:
  source: global_position_int
  sysid: 2
guidance:
  law: time-optimal
  radius: min
output:
  style: autopilot-loiter
  rate_hz: 10
  command_period_s: 1.0
