# e2e: PX4-like HALE in OFFBOARD: the link drops for 4 s (shorter than COM_OF_LOSS_T, so PX4
# stays in OFFBOARD and the daemon resumes), then the pilot switches to HOLD mid-orbit. The pilot
# enters OFFBOARD at 20 s (from HOLD, with the pre-OFFBOARD stream running).
name: e2e_px4_faults
duration_s: 110
seed: 15
vehicles:
  - profile: px4
    model: hale
    start_alt_m: 684.0
    heading_deg: 0
    airspeed_m_s: 20
    roll_limit_deg: 45
    r_min_m: 80
    mode: HOLD
    com_of_loss_t_s: 5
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
  link_drops: [[60, 64]]
  mode_changes:
    - {t_s: 20, sysid: 1, mode: OFFBOARD}
    - {t_s: 85, sysid: 1, mode: HOLD}
