# e2e (issue 13): ArduPlane-like HALE orbiting a stationary target while its airframe and
# autopilot fail one after the other. It loiters (WP_LOITER_RAD 60 m, clockwise) until the
# pilot selects GUIDED at 42 s; the daemon captures C (R 80 m, counter-clockwise). The envelope
# monitor must trip in each block and send no setpoint until the pilot leaves GUIDED and enters
# it again (the mode changes below, each just after the block's bound):
#   72-80    the airframe turns at 0.4 g tan(bank) / V      -> response (under half)
#   100-114  roll reversed (a crossed aileron)              -> response
#   134-172  the autopilot ignores every setpoint           -> response or progress
#            (GUIDED_TIMEOUT, then the loiter at the guided point: clockwise; where the
#            plan turns the same way as that loiter only progress can see it, after its
#            20 s margin: the block is long enough for either)
#   185-189  telemetry stops, heartbeats continue           -> telemetry
#   194-     the engine loses all thrust                    -> airspeed
name: e2e_ap_envelope_faults
duration_s: 210
seed: 21
vehicles:
  - profile: ardupilot
    model: hale
    start_lat_deg: -35.363262
    start_lon_deg: 149.165237
    start_alt_m: 684.0
    heading_deg: 90
    airspeed_m_s: 20
    roll_limit_deg: 45
    r_min_m: 80
    bank_lag_s: 0.3
    mode: LOITER
target:
  sysid: 2
  rate_hz: 5
  pos_noise_std_m: 0.5
  vel_noise_std_m_s: 0.1
  latency_s: 0.05
  motion:
    kind: stationary
    start_lat_deg: -35.363262
    start_lon_deg: 149.165237
faults:
  vehicle_faults:
    - {kind: turn_efficiency, sysid: 1, start_s: 72, end_s: 80.5, value: 0.4}
    - {kind: roll_reversed, sysid: 1, start_s: 100, end_s: 114.5}
    - {kind: ignore_setpoints, sysid: 1, start_s: 134, end_s: 172.5}
    - {kind: telemetry_stop, sysid: 1, start_s: 185, end_s: 189}
    - {kind: thrust_loss, sysid: 1, start_s: 194, value: 0}
  mode_changes:
    - {t_s: 42, sysid: 1, mode: GUIDED}
    - {t_s: 80.5, sysid: 1, mode: LOITER}
    - {t_s: 82.5, sysid: 1, mode: GUIDED}
    - {t_s: 114.5, sysid: 1, mode: LOITER}
    - {t_s: 116.5, sysid: 1, mode: GUIDED}
    - {t_s: 172.5, sysid: 1, mode: LOITER}
    - {t_s: 174.5, sysid: 1, mode: GUIDED}
    - {t_s: 189.5, sysid: 1, mode: LOITER}
    - {t_s: 191.5, sysid: 1, mode: GUIDED}
