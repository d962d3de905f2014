# e2e: ArduPlane-like HALE, convoy on a straight road at 4 m/s (20 % of the airspeed), still air.
name: e2e_ap_convoy
duration_s: 150
seed: 12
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
  pos_noise_std_m: 1.0
  vel_noise_std_m_s: 0.1
  latency_s: 0.1
  motion:
    kind: straight
    start_lat_deg: -35.361008
    start_lon_deg: 149.168541
    heading_deg: 30
    speed_m_s: 4
