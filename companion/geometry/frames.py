"""ENU/NED, heading/yaw, FLU/FRD and quaternion conversions (docs/design.md "Conventions").

The core uses the paper's frames: world ENU, body FLU, heading theta from East,
counter-clockwise. MAVLink uses world NED, body FRD, yaw clockwise from North. These functions
are the only place where one becomes the other.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.validation import finite, finite_array

# Swaps x/y and flips z: maps NED coordinates to ENU and back (it is its own inverse).
_NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
# Flips y and z: maps FRD body coordinates to FLU and back (its own inverse).
_FRD_FLU = np.diag([1.0, -1.0, -1.0])


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to (-pi, pi] (radians)."""
    a = math.fmod(finite("angle_rad", angle_rad), 2.0 * math.pi)
    if a <= -math.pi:
        a += 2.0 * math.pi
    elif a > math.pi:
        a -= 2.0 * math.pi
    return a


def ned_to_enu(v_ned: ArrayLike) -> NDArray[np.float64]:
    """(north, east, down) -> (east, north, up); positions in m or velocities in m/s."""
    v = finite_array("v_ned", v_ned, (3,))
    return np.array([v[1], v[0], -v[2]])


def enu_to_ned(v_enu: ArrayLike) -> NDArray[np.float64]:
    """(east, north, up) -> (north, east, down); positions in m or velocities in m/s."""
    v = finite_array("v_enu", v_enu, (3,))
    return np.array([v[1], v[0], -v[2]])


def yaw_ned_to_heading(yaw_ned_rad: float) -> float:
    """Yaw clockwise from North (rad) -> heading theta from East, CCW, in (-pi, pi]."""
    return wrap_pi(math.pi / 2.0 - finite("yaw_ned_rad", yaw_ned_rad))


def heading_rate_from_body_rates(
    roll_rad: float, pitch_rad: float, pitch_rate_frd_rad_s: float, yaw_rate_frd_rad_s: float
) -> float:
    """Heading rate (rad/s, theta CCW from East) from FRD body rates: minus the ZYX Euler yaw
    rate psi' = (q sin(phi) + r cos(phi)) / cos(theta). MAVLink ATTITUDE's rates are body rates
    (ArduPlane ``GCS_MAVLINK_Plane::send_attitude``: ``ahrs.get_gyro()``; PX4
    ``MavlinkStreamAttitude``: vehicle_angular_velocity). 0 beyond 84 deg of pitch
    (|cos| < 0.1), where the yaw is ill-defined and 1 / cos would blow the rate up."""
    cp = math.cos(finite("pitch_rad", pitch_rad))
    q = finite("pitch_rate_frd_rad_s", pitch_rate_frd_rad_s)
    r = finite("yaw_rate_frd_rad_s", yaw_rate_frd_rad_s)
    if abs(cp) < 0.1:
        return 0.0
    phi = finite("roll_rad", roll_rad)
    return -(q * math.sin(phi) + r * math.cos(phi)) / cp


def heading_to_yaw_ned(heading_rad: float) -> float:
    """Heading theta from East, CCW (rad) -> yaw clockwise from North, in (-pi, pi]."""
    return wrap_pi(math.pi / 2.0 - finite("heading_rad", heading_rad))


def flu_to_frd(rates_flu: ArrayLike) -> NDArray[np.float64]:
    """Body vector or body rates FLU -> FRD: (p, q, r) -> (p, -q, -r)."""
    w = finite_array("rates_flu", rates_flu, (3,))
    return np.array([w[0], -w[1], -w[2]])


def frd_to_flu(rates_frd: ArrayLike) -> NDArray[np.float64]:
    """Body vector or body rates FRD -> FLU: (p, q, r) -> (p, -q, -r)."""
    w = finite_array("rates_frd", rates_frd, (3,))
    return np.array([w[0], -w[1], -w[2]])


def quat_to_matrix(q_wxyz: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion (w, x, y, z) -> rotation matrix (Hamilton convention, active rotation).

    The quaternion is normalised first; a zero quaternion is refused.
    """
    q = finite_array("q_wxyz", q_wxyz, (4,))
    n = float(np.linalg.norm(q))
    if n < 1e-9:
        raise ValueError(f"q_wxyz must be a non-zero quaternion, got {q_wxyz!r}")
    w, x, y, z = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(rot: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix -> unit quaternion (w, x, y, z) with w >= 0 (Shepperd's method)."""
    m = finite_array("rot", rot, (3, 3))
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = np.array(
            [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
        )
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = np.array(
            [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
        )
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = np.array(
            [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
        )
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = np.array(
            [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
        )
    q = q / np.linalg.norm(q)
    return -q if q[0] < 0.0 else q


def quat_ned_frd_to_body_to_enu(q_wxyz: ArrayLike) -> NDArray[np.float64]:
    """MAVLink attitude quaternion (FRD body -> NED world) -> FLU body -> ENU world matrix."""
    r_ned_frd = quat_to_matrix(q_wxyz)
    return _NED_ENU @ r_ned_frd @ _FRD_FLU


def body_to_enu_to_quat_ned_frd(body_to_enu: ArrayLike) -> NDArray[np.float64]:
    """FLU body -> ENU world matrix -> MAVLink quaternion (w, x, y, z), FRD body -> NED world."""
    r = finite_array("body_to_enu", body_to_enu, (3, 3))
    return matrix_to_quat(_NED_ENU @ r @ _FRD_FLU)


def euler_ned_to_body_to_enu(
    roll_rad: float, pitch_rad: float, yaw_rad: float
) -> NDArray[np.float64]:
    """Aerospace ZYX Euler angles (FRD body in NED) -> FLU body -> ENU world matrix.

    ``quat_ned_frd_to_body_to_enu(euler_ned_to_quat(...))`` in closed form: the ZYX direction
    cosine matrix with NED -> ENU (swap the first two rows, negate the third) and FRD -> FLU
    (negate the last two columns) applied to its entries; five times cheaper, for ATTITUDE at
    50 Hz.
    """
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    # rows N, E, D of R_ned_frd = Rz(yaw) Ry(pitch) Rx(roll)
    n0, n1, n2 = cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy
    e0, e1, e2 = cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy
    d0, d1, d2 = -sp, sr * cp, cr * cp
    return np.array([[e0, -e1, -e2], [n0, -n1, -n2], [-d0, d1, d2]])


def euler_ned_to_quat(roll_rad: float, pitch_rad: float, yaw_rad: float) -> NDArray[np.float64]:
    """Aerospace ZYX Euler angles (FRD body in NED) -> quaternion (w, x, y, z)."""
    return np.array(euler_ned_to_quat_floats(roll_rad, pitch_rad, yaw_rad))


def euler_ned_to_quat_floats(
    roll_rad: float, pitch_rad: float, yaw_rad: float
) -> tuple[float, float, float, float]:
    """:func:`euler_ned_to_quat` as floats (the ArduPlane roll setpoint, every step)."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quat_to_euler_ned(q_wxyz: ArrayLike) -> tuple[float, float, float]:
    """Quaternion (w, x, y, z) -> aerospace ZYX Euler angles (roll, pitch, yaw) in radians."""
    m = quat_to_matrix(q_wxyz)
    pitch = -math.asin(max(-1.0, min(1.0, float(m[2, 0]))))
    roll = math.atan2(float(m[2, 1]), float(m[2, 2]))
    yaw = math.atan2(float(m[1, 0]), float(m[0, 0]))
    return roll, pitch, yaw
