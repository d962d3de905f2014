"""Value objects exchanged between the link layer and the pure core (sans-I/O boundary).

Everything here is in the paper's frames and SI units: world ENU metres relative to the
mission's tangent-plane origin, body FLU, heading from East counter-clockwise, vehicle time in
seconds. The link layer converts MAVLink (NED/FRD, degE7, mm, cdeg) into these and back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numpy.typing import NDArray

Vec3 = NDArray[np.float64]
Mat3 = NDArray[np.float64]


@dataclass(frozen=True)
class VehicleSample:
    """The vehicle's state from GLOBAL_POSITION_INT / ATTITUDE / VFR_HUD, in vehicle time."""

    t_s: float
    pos_enu_m: Vec3
    vel_enu_m_s: Vec3
    heading_rad: float  # course of the air-relative velocity; ENU, from East, CCW
    airspeed_m_s: float
    body_to_enu: Mat3 | None = None  # FLU -> ENU rotation, when ATTITUDE is known


@dataclass(frozen=True)
class AttitudeTargetEcho:
    """The autopilot's own attitude setpoint as it reports it (ATTITUDE_TARGET): is its
    quaternion finite? ``t_s``: the arrival, in vehicle time. ``setpoint_t_s``: the message's
    stamp, the setpoint's own time: PX4 re-sends the last one published, frozen, while none is
    (streams/ATTITUDE_TARGET.hpp; body-rate OFFBOARD publishes none)."""

    t_s: float
    q_finite: bool
    setpoint_t_s: float


@dataclass(frozen=True)
class TargetSample:
    """One target report (GLOBAL_POSITION_INT from the target's sysid, or FOLLOW_TARGET).

    ``t_s`` is the arrival time mapped onto the vehicle's time base (docs/design.md "Time").
    """

    t_s: float
    pos_enu_m: Vec3
    vel_enu_m_s: Vec3 | None = None  # None when the source has no velocity


@dataclass(frozen=True)
class AutopilotStatus:
    """What the pinned autopilot's HEARTBEAT says, decoded per profile by the link layer."""

    t_s: float
    armed: bool
    mode: str  # profile's mode name, e.g. "GUIDED", "OFFBOARD", "LOITER", "HOLD", "RTL"
    in_engage_mode: bool  # ardupilot GUIDED, px4 OFFBOARD


class SupervisionState(Enum):
    DISENGAGED = "DISENGAGED"
    TRACKING = "TRACKING"
    PREDICTING = "PREDICTING"  # target stale: orbit the predicted position
    HOLDING = "HOLDING"  # target lost: loiter at the last good estimate
    LINK_LOST = "LINK_LOST"
    TRIPPED = "TRIPPED"  # the envelope monitor stopped the setpoints: latched until re-entry


@dataclass(frozen=True)
class RateSetpoint:
    """The world turn rate (> 0 left) and FLU body rates: lyapunov3d's own (eq. 2.5), or for
    the 2D laws those of the steady coordinated turn at that rate (tracking.coordinated_body_rates).
    """

    turn_rate_rad_s: float
    body_rates_flu_rad_s: Vec3 | None = None
    airspeed_m_s: float | None = None


@dataclass(frozen=True)
class WaypointSetpoint:
    """A carrot point on the planned path (re-sent every step)."""

    pos_enu_m: Vec3


@dataclass(frozen=True)
class LoiterSetpoint:
    """The autopilot's own orbit: centre, radius and direction (also used for HOLDING)."""

    centre_enu_m: Vec3
    radius_m: float
    ccw: bool


@dataclass(frozen=True)
class PathSetpoint:
    """A point of the path to fly, its velocity and its lateral acceleration (ENU, physical).

    The path goes through ``pos_enu_m`` along ``vel_enu_m_s`` (ground velocity) and curves with
    ``accel_enu_m_s2`` (normal to the velocity, toward the turn's centre: |a| = |v| w for a turn
    rate w). The link layer encodes it as the autopilot reads it (PX4: docs/design.md).
    """

    pos_enu_m: Vec3
    vel_enu_m_s: Vec3
    accel_enu_m_s2: Vec3


Setpoint = RateSetpoint | WaypointSetpoint | LoiterSetpoint | PathSetpoint


@dataclass(frozen=True)
class StatusText:
    """A STATUSTEXT for the ground station; severity is MAV_SEVERITY (0 emergency .. 7 debug)."""

    severity: int
    text: str


@dataclass(frozen=True)
class CoreOutput:
    """What one control step decided."""

    state: SupervisionState
    setpoint: Setpoint | None  # None: send nothing (the autopilot's own timeout takes over)
    status_texts: tuple[StatusText, ...] = ()
    named_values: tuple[tuple[str, float], ...] = ()  # NAMED_VALUE_FLOAT, e.g. ("radial_err", 3.2)
    log_row: dict[str, float | str] = field(default_factory=dict)  # a steps.csv row
