# e2e: ArduPlane-like HALE orbiting a stationary target through faults: the target is not
# measured for 25 s (PREDICTING, then HOLDING), the link drops for 6 s, then the pilot switches
# to LOITER mid-orbit (no setpoint may follow), and back to GUIDED (a fresh entry re-engages).
name: e2e_ap_faults
duration_s: 145
seed: 14
vehicles:
  - profile: ardupilot
    model: hale
    start_alt_m: 684.0
    heading_deg: 0
    airspeed_m_s: 20
    roll_limit_deg: 45
    r_min_m: 80
    mode: GUIDED
target:
  sysid: 2
  rate_hz: 5
  pos_noise_std_m: 0.5
  vel_noise_std_m_s: 0.1
  latency_s: 0.05
  motion:
    kind: stationary
    start_lat_deg: -35.361008
    start_lon_deg: 149.168541
faults:
  target_dropouts: [[40, 65]]
  link_drops: [[75, 81]]
  mode_changes:
    - {t_s: 90, sysid: 1, mode: LOITER}
    - {t_s: 100, sysid: 1, mode: GUIDED}
