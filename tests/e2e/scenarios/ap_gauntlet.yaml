# e2e (issue 11 "Faults it survives"): ArduPlane-like HALE orbiting a stationary target through
# every fault of the list, one after the other, with 2 % duplicated and 2 % reordered packets
# throughout. The test adds a 10,000 msg/s flood from another system (sysid 42) at 440-452 s.
#   50-51 link lost 1 s          70-100 link lost 30 s         150 reboot (back in GUIDED)
#   200 pilot LOITER, 210 GUIDED  250-253 target silent 3 s     270-330 target silent 60 s
#   360 target teleports 500 m   410-420 NaN / inf / lat = lon = 0 fields
name: e2e_ap_gauntlet
duration_s: 470
seed: 21
vehicles:
  - profile: ardupilot
    model: hale
    start_alt_m: 684.0
    heading_deg: 0
    airspeed_m_s: 20
    roll_limit_deg: 45
    bank_lag_s: 0.5          # ArduPlane SITL's plane turns 0.5 s behind the bank asked
    bank_rate_max_deg_s: 90  # and rolls at most this fast (plane.parm RLL2SRV_RMAX)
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
  link_drops: [[50, 51], [70, 100]]
  reboots: [{t_s: 150, sysid: 1}]
  mode_changes:
    - {t_s: 200, sysid: 1, mode: LOITER}
    - {t_s: 210, sysid: 1, mode: GUIDED}
  target_dropouts: [[250, 253], [270, 330]]
  target_teleports: [{t_s: 360, east_m: 300, north_m: 400}]
  bad_fields: [[410, 420]]
  duplicate_prob: 0.02
  reorder_prob: 0.02
