# `companion demo`: ArduPlane-like HALE aircraft over a convoy (configs/scenarios/demo_convoy.yaml).
# The paper's time-optimal synthesis (§3) toward the predicted circle C_{t+t*} (§4.2), streamed as
# rate setpoints (SET_ATTITUDE_TARGET bank angle) in GUIDED. The demo overrides link.autopilot
# (a free local port), origin (the scenario's) and log.dir (its output directory) in the copy it
# writes next to the logs. Keys: docs/config.md.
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
  # the scenario's airframe turns at 0.75 g tan(bank) / V, near ArduPlane SITL's plane (0.70
  # measured, docs/design.md): the bank sent for a turn rate w is atan(V w / (0.75 g)).
  turn_efficiency: 0.75
  # the scenario's airframe turns 0.5 s behind the bank asked (its bank_lag_s, ArduPlane SITL's
  # plane too): the plan leads it by that much. With 0 here the roll moved 2.3 x as much
  # (395 against 174 deg/min over the last 120 s) for 0.2 m less RMS.
  turn_lag_s: 0.5
target:
  source: global_position_int
  sysid: 2
  lost_after_s: 2.0
  pos_std_m: 2.0
  max_predict_std_m: 30.0
guidance:
  law: time-optimal
  # A target driving at 5 m/s under a 4 m/s wind: the exact r_min circle is not flyable
  # (docs/design.md "Physical limits": R >= r_min (1 + |v - W| / V)^2). With the bank compensated
  # for vehicle.turn_efficiency the airframe turns at V / r_min, and auto picks the smallest
  # flyable circle plus guidance.radius_margin_m (157-167 m measured on this scenario).
  radius: auto
  direction: ccw
output:
  style: rates
  # 10 Hz of vehicle time: the demo runs the simulator at 4x, 40 steps per wall second.
  rate_hz: 10
origin:
  lat_deg: -35.363262
  lon_deg: 149.165237
  alt_m: 584.0
log:
  named_value_rate_hz: 1.0
  level: INFO
