# ArduPlane, HALE (planar Dubins model), the paper's time-optimal synthesis, rate setpoints.
# SET_ATTITUDE_TARGET type_mask 0xC6: the roll atan(V w / (eta g)) alone (pitch, throttle and
# rudder stay ArduPlane's TECS and yaw damper), streamed in GUIDED only. airspeed_m_s is the TRUE
# airspeed; set turn_efficiency for your airframe (docs/real_sitl.md: ArduPlane SITL's plane
# turns at 0.70 g tan(bank) / V) and turn_lag_s for its roll response. Keys: docs/config.md.
link:
  autopilot: "udpin:127.0.0.1:14550"
  autopilot_sysid: 1
  heartbeat_timeout_s: 3.0
vehicle:
  profile: ardupilot
  model: hale
  airspeed_m_s: 20.0
  r_min_m: 80.0
  roll_limit_deg: 45.0
  # the roll loop's lag: the plan's switches come this much early, and its corrections shorter
  # than twice it are spread over twice it. Measure it on your airframe; 0.5 s is ArduPlane
  # SITL's plane (RLL2SRV_TCONST 0.25 s, RMAX 90 deg/s, docs/real_sitl.md). Flown there with 0,
  # the hold's roll swung 11.8 deg (1.7 with 0.5) and the approach reversed its bank 10 times
  # (2): the capture's small corrections went out as full-bank bangs (docs/design.md).
  turn_lag_s: 0.5
target:
  source: global_position_int
  sysid: 2
  lost_after_s: 2.0
  pos_std_m: 3.0
  max_predict_std_m: 30.0
guidance:
  law: time-optimal
  radius: min
  direction: ccw
output:
  style: rates
  rate_hz: 20
log:
  named_value_rate_hz: 1.0
