# Everything a companion must survive: link drop windows, target dropouts, duplicated and
# reordered packets, a pilot taking the aircraft back (RTL at 120 s) and an autopilot reboot.
name: ardupilot_faults
description: ArduPlane-like HALE, straight target, full fault schedule
duration_s: 300
seed: 9
vehicles:
  - profile: ardupilot
    airspeed_m_s: 20
    roll_limit_deg: 45
    r_min_m: 80
    turn_efficiency: 0.75
    bank_lag_s: 0.5
    mode: GUIDED
target:
  rate_hz: 5
  dropout_prob: 0.1
  motion:
    kind: straight
    speed_m_s: 5
    heading_deg: 0
wind:
  east_m_s: 2.0
  north_m_s: 2.0
  gust_std_m_s: 0.5
faults:
  link_drops: [[30, 35], [90, 92]]
  target_dropouts: [[50, 60]]
  duplicate_prob: 0.05
  reorder_prob: 0.05
  mode_changes:
    - {t_s: 120, sysid: 1, mode: RTL}
    - {t_s: 150, sysid: 1, mode: GUIDED}
  reboots:
    - {t_s: 200, sysid: 1}
