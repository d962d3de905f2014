# e2e (issue 13): the checks the other fault runs do not reach first. ArduPlane-like HALE
# orbiting a stationary target (as ap_envelope_faults.yaml), GUIDED at 42 s, C captured (R 80 m)
# and flown from ~100 s:
#   105-125 roll reversed in the settled orbit (the 6 h soak's case: out 460 m in 25 s before
#           the way back was judged by progress) -> response or progress
#   190-232 the airframe turns at 0.55 g tan(bank) / V (above half the command, so the response
#           check holds): the tightest circle it can fly is 145 m, 65 m off C -> the way back
#           slips (progress) or the orbit check
#   238-    the engine loses all thrust; the daemon's airspeed floor is set low (8 m/s) and its
#           height band to +-10 m, so the glide leaves the band first -> height
name: e2e_ap_envelope_orbit_height
duration_s: 265
seed: 22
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
    - {kind: roll_reversed, sysid: 1, start_s: 105, end_s: 125}
    - {kind: turn_efficiency, sysid: 1, start_s: 190, end_s: 232, value: 0.55}
    - {kind: thrust_loss, sysid: 1, start_s: 238, value: 0}
  mode_changes:
    - {t_s: 42, sysid: 1, mode: GUIDED}
    - {t_s: 125, sysid: 1, mode: LOITER}
    - {t_s: 127, sysid: 1, mode: GUIDED}
    - {t_s: 232, sysid: 1, mode: LOITER}
    - {t_s: 234, sysid: 1, mode: GUIDED}
