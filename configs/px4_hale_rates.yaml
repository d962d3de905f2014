# PX4 fixed-wing, HALE, time-optimal synthesis, body-rate setpoints in OFFBOARD
# (SET_ATTITUDE_TARGET, type_mask 0x80; the stream must stay above 2 Hz).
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
  style: rates
  rate_hz: 25
