# PX4 fixed-wing, HALE, time-optimal synthesis, offboard path setpoints in OFFBOARD
# (SET_POSITION_TARGET_GLOBAL_INT position + velocity + acceleration, flown by NPFG with TECS
# holding height and airspeed; the stream must stay above 2 Hz).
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
  style: path
  rate_hz: 25
