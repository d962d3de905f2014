# MALE rigid body (eq. 2.5) under the PX4 profile tracking a target that does not move in a
# plane (paper Figure 25: a turning target that also climbs and descends).
name: px4_male_3d
description: PX4-like MALE on SO(3), 3D target path (paper Figure 25)
duration_s: 500
seed: 8
vehicles:
  - profile: px4
    model: male
    endpoint: udpin:127.0.0.1:14540
    start_lat_deg: -35.3640
    start_lon_deg: 149.1630
    start_alt_m: 700.0
    airspeed_m_s: 20
    # A coordinated turn at 30 deg bank and 20 m/s needs (q, r) = (0.14, 0.25) rad/s in the body:
    # the limits leave room for it, and the 30 deg bank allows r_min = 80 m. The autopilot's own
    # loiters keep 20 % of the rate limits for their attitude loops: they bank at most 26 deg
    # (tightest 83 m; sitl_stub.nav.max_coordinated_bank_rad). OFFBOARD body rates are not capped.
    roll_limit_deg: 30
    r_min_m: 80
    body_rate_limits_rad_s: [0.5, 0.2, 0.3]
    mode: HOLD
target:
  rate_hz: 5
  pos_noise_std_m: 1.0
  vel_noise_std_m_s: 0.2
  latency_s: 0.1
  motion:
    kind: path3d
    speed_m_s: 4
    turn_rate_deg_s: 1.0
    climb_amplitude_m: 30
    climb_period_s: 150
    climb_rate_m_s: 0.1
