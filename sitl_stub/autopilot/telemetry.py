"""Telemetry encoders: true state (ENU, FLU, SI) -> the MAVLink messages both firmwares stream.

Pure functions of their arguments. NED/FRD and wire units (degE7, mm, cm/s, cdeg) appear only
here: position (e, n, u) -> (x_ned, y_ned, z_ned) = (n, e, -u), yaw_ned = pi/2 - heading,
body rates p_frd = p_flu, q_frd = -q_flu, r_frd = -r_flu (docs/design.md, Conventions).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from sitl_stub.mav import MAV
from sitl_stub.vehicles import VehicleTruth, wrap_pi

FloatArray = NDArray[np.float64]

# Simulated wall clock for SYSTEM_TIME: 2026-01-01T00:00:00Z plus simulated time (deterministic).
EPOCH_UNIX_US = 1_767_225_600_000_000

SENSORS = (
    MAV.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | MAV.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | MAV.MAV_SYS_STATUS_SENSOR_3D_MAG
    | MAV.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | MAV.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
    | MAV.MAV_SYS_STATUS_SENSOR_GPS
    | MAV.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | MAV.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | MAV.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | MAV.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | MAV.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | MAV.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | MAV.MAV_SYS_STATUS_AHRS
    | MAV.MAV_SYS_STATUS_SENSOR_BATTERY
)
CAPABILITIES = (
    MAV.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | MAV.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | MAV.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | MAV.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | MAV.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | MAV.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
# ArduPilot reports the geofence as healthy (not breached) even when no fence is present;
# MAVProxy announces "fence breach" when that health bit is missing.
HEALTH = SENSORS | MAV.MAV_SYS_STATUS_GEOFENCE

LatLonAlt = tuple[float, float, float]


def yaw_ned_rad(truth: VehicleTruth) -> float:
    """Body heading as MAVLink yaw: clockwise from North, in (-pi, pi]."""
    return wrap_pi(0.5 * math.pi - truth.heading_rad)


def i16(x: float) -> int:
    """Round and saturate to int16 (cm/s velocity fields)."""
    return max(-32768, min(32767, round(x)))


def heartbeat(autopilot_id: int, base_mode: int, custom_mode: int) -> Any:
    return MAV.MAVLink_heartbeat_message(
        MAV.MAV_TYPE_FIXED_WING, autopilot_id, base_mode, custom_mode, MAV.MAV_STATE_ACTIVE, 3
    )


def global_position_int(
    boot_ms: int, truth: VehicleTruth, lla: LatLonAlt, home_alt_m: float
) -> Any:
    lat, lon, alt = lla
    v = truth.vel_enu_m_s
    hdg = round(math.degrees(yaw_ned_rad(truth)) * 100.0) % 36000
    return MAV.MAVLink_global_position_int_message(
        boot_ms,
        round(lat * 1e7),
        round(lon * 1e7),
        round(alt * 1000.0),
        round((alt - home_alt_m) * 1000.0),
        i16(v[1] * 100.0),
        i16(v[0] * 100.0),
        i16(-v[2] * 100.0),
        hdg,
    )


def attitude(boot_ms: int, truth: VehicleTruth) -> Any:
    w = truth.body_rates_flu_rad_s
    return MAV.MAVLink_attitude_message(
        boot_ms,
        truth.roll_rad,
        truth.pitch_rad,
        yaw_ned_rad(truth),
        float(w[0]),
        -float(w[1]),
        -float(w[2]),
    )


def ahrs2(truth: VehicleTruth, lla: LatLonAlt) -> Any:
    """AHRS2, ArduPilot's secondary estimate (``GCS_MAVLINK::send_ahrs2``), streamed in the
    EXTRA1 group beside ATTITUDE: a companion that asks for EXTRA1 gets it at that rate too."""
    lat, lon, alt = lla
    return MAV.MAVLink_ahrs2_message(
        truth.roll_rad, truth.pitch_rad, yaw_ned_rad(truth), alt, round(lat * 1e7), round(lon * 1e7)
    )


def attitude_target(boot_ms: int, truth: VehicleTruth) -> Any:
    """ATTITUDE_TARGET stamped ``boot_ms``, the *setpoint's* time, not now (PX4 sends
    att_sp.timestamp, streams/ATTITUDE_TARGET.hpp); the target is the true attitude and rates."""
    half_r, half_p, half_y = 0.5 * truth.roll_rad, 0.5 * truth.pitch_rad, 0.5 * yaw_ned_rad(truth)
    cr, sr = math.cos(half_r), math.sin(half_r)
    cp, sp = math.cos(half_p), math.sin(half_p)
    cy, sy = math.cos(half_y), math.sin(half_y)
    q = [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
    w = truth.body_rates_flu_rad_s
    return MAV.MAVLink_attitude_target_message(
        boot_ms, 0, q, float(w[0]), -float(w[1]), -float(w[2]), 0.5
    )


def local_position_ned(
    boot_ms: int, truth: VehicleTruth, home_enu_m: tuple[float, float, float]
) -> Any:
    p, v, h = truth.pos_enu_m, truth.vel_enu_m_s, home_enu_m
    return MAV.MAVLink_local_position_ned_message(
        boot_ms,
        float(p[1]) - h[1],
        float(p[0]) - h[0],
        -(float(p[2]) - h[2]),
        float(v[1]),
        float(v[0]),
        -float(v[2]),
    )


def isa_density_ratio(alt_m: float) -> float:
    """rho / rho_0 of the ISA troposphere (0 to 11 km; above it, the 11 km value)."""
    h = min(max(alt_m, -500.0), 11000.0)
    return (1.0 - 2.25577e-5 * h) ** 4.2559


def vfr_hud(truth: VehicleTruth, alt_m: float) -> Any:
    """VFR_HUD with an equivalent airspeed, as both autopilots send: ArduPilot's
    ``GCS_MAVLINK::vfr_hud_airspeed`` is ``AP_Airspeed::get_airspeed()`` (EAS), PX4's
    ``streams/VFR_HUD.hpp`` sends ``calibrated_airspeed_m_s``; the true airspeed is higher by
    EAS2TAS = sqrt(rho_0 / rho) (ISA here: 3.4 % at the default 684 m)."""
    heading_deg = round(math.degrees(yaw_ned_rad(truth))) % 360
    climb = float(truth.vel_enu_m_s[2])
    eas = truth.airspeed_m_s * math.sqrt(isa_density_ratio(alt_m))
    return MAV.MAVLink_vfr_hud_message(eas, truth.ground_speed_m_s, heading_deg, 50, alt_m, climb)


def sys_status(errors_comm: int) -> Any:
    """Sensors present, enabled and healthy; ``errors_comm`` counts bad input (saturated)."""
    return MAV.MAVLink_sys_status_message(
        SENSORS, SENSORS, HEALTH, 250, 12600, 1000, 80, 0, min(errors_comm, 0xFFFF), 0, 0, 0, 0
    )


def system_time(t_s: float, boot_ms: int) -> Any:
    return MAV.MAVLink_system_time_message(EPOCH_UNIX_US + int(t_s * 1e6), boot_ms)


def home_position(home_lla: LatLonAlt, t_s: float) -> Any:
    lat, lon, alt = home_lla
    return MAV.MAVLink_home_position_message(
        round(lat * 1e7),
        round(lon * 1e7),
        round(alt * 1000.0),
        0.0,
        0.0,
        0.0,
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        EPOCH_UNIX_US + int(t_s * 1e6),
    )


def wind(wind_enu_m_s: FloatArray | None) -> Any:
    """ArduPilot WIND: direction the wind comes FROM (deg clockwise from North), speed, vertical."""
    w = np.zeros(3) if wind_enu_m_s is None else wind_enu_m_s
    speed = math.hypot(float(w[0]), float(w[1]))
    direction = math.degrees(math.atan2(-float(w[0]), -float(w[1])))
    return MAV.MAVLink_wind_message(direction, speed, float(w[2]))


def autopilot_version(sysid: int, flight_sw_version: int) -> Any:
    uid = 0x5157_0000 + sysid
    return MAV.MAVLink_autopilot_version_message(
        CAPABILITIES, flight_sw_version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid
    )


_NAMES_BY_ID: dict[int, str] = {
    cls.id: cls.msgname for cls in MAV.mavlink_map.values() if hasattr(cls, "msgname")
}


def message_name(msg_id: float) -> str | None:
    """Message name of a MAVLink id given as a float command parameter; None if not one."""
    if not math.isfinite(msg_id) or msg_id != int(msg_id):
        return None
    return _NAMES_BY_ID.get(int(msg_id))
