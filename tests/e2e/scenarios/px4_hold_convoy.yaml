# e2e: PX4-like HALE, convoy on a straight road at 4 m/s (20 % of the airspeed), still air.
# Starts in HOLD, the mode PX4 flies DO_ORBIT in (the autopilot-loiter baseline).
name: e2e_px4_hold_convoy
duration_s: 150
seed: 12
vehicles:
  - profile: px4
    model: hale
    start_alt_m: 684.0
    heading_deg: 0
    airspeed_m_s: 20
    roll_limit_deg: 45
    r_min_m: 80
    mode: HOLD
target:
  sysid: 2
  rate_hz: 5
  pos_noise_std_m: 1.0
  vel_noise_std_m_s: 0.1
  latency_s: 0.1
  motion:
    kind: straight
    start_lat_deg: -35.361008
    start_lon_deg: 149.168541
    heading_deg: 30
    speed_m_s: 4
