# Two aircraft in one run, each its own system id and endpoint (one per profile), and no
# simulated target (the target comes from elsewhere, e.g. a GCS or a test sending FOLLOW_TARGET).
name: two_vehicles_no_target
description: ArduPlane-like and PX4-like HALEs side by side, no target
duration_s: 300
seed: 10
vehicles:
  - sysid: 1
    profile: ardupilot
    endpoint: udpin:127.0.0.1:14550
    start_lat_deg: -35.3650
    start_lon_deg: 149.1620
    heading_deg: 0
  - sysid: 3
    profile: px4
    endpoint: udpin:127.0.0.1:14540
    start_lat_deg: -35.3600
    start_lon_deg: 149.1700
    heading_deg: 180
    airspeed_m_s: 18
target: null
