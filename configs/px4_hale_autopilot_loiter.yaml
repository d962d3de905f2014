# PX4 fixed-wing, HALE: the baseline -- PX4's own orbit (MAV_CMD_DO_ORBIT, flown in HOLD)
# around the predicted centre, re-sent as the centre moves. A comparison, not for flight: on a
# fixed-wing PX4 every DO_ORBIT is also a switch to HOLD (Commander::handle_command), so one sent
# just after a pilot's mode change undoes it (check-config warns; fly style path).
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
