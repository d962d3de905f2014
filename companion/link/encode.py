"""core_types setpoints -> MAVLink messages, per autopilot profile and output style.

Mirrors docs/design.md "How the autopilots take commands":

- ardupilot, rates: SET_ATTITUDE_TARGET, type_mask 0xC6, roll phi = atan(V w / (eta g)) in q,
  clipped to the roll limit. GCS_MAVLINK_Plane::handle_set_attitude_target forces roll, pitch
  AND yaw whenever the attitude bit (0x80) is clear, and a forced yaw is a rudder command
  (Plane::calc_nav_yaw_coordinated): only "attitude ignored, roll-rate bit clear" forces the roll
  alone, leaving pitch and throttle to TECS and the rudder to the yaw damper. eta is the
  airframe's turn efficiency: it turns at eta g tan(phi) / V (ArduPlane SITL's plane ~0.70), so
  the bank is raised until the turn is the one asked for.
- px4, path: SET_POSITION_TARGET_GLOBAL_INT, type_mask 0x0C00 (position, velocity and
  acceleration), flown by FixedwingPositionControl::control_auto_path (NPFG + TECS): see
  :meth:`SetpointEncoder._path`.
- ardupilot, waypoints / loiter: COMMAND_INT MAV_CMD_DO_REPOSITION (or MISSION_ITEM_INT with
  current = 2), param2 = 0: never the CHANGE_MODE flag; param3 radius, param4 != 0 = CCW.
- px4, waypoints: SET_POSITION_TARGET_GLOBAL_INT (go-to-point, OFFBOARD); px4 autopilot-loiter:
  COMMAND_INT MAV_CMD_DO_ORBIT, param1 radius with the sign as direction (> 0 clockwise).

Command-style messages (DO_REPOSITION, MISSION_ITEM_INT, DO_ORBIT) are re-sent at most every
``command_period_s`` of vehicle time (re-sending DO_REPOSITION at 10 Hz upsets ArduPlane's
altitude hold), and a loiter only when its centre, radius or direction changed. The altitude of
an engagement is latched so it is not reset by every re-send.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.core_types import (
    LoiterSetpoint,
    PathSetpoint,
    RateSetpoint,
    Setpoint,
    StatusText,
    SupervisionState,
    VehicleSample,
    WaypointSetpoint,
)
from companion.geometry.frames import enu_to_ned, euler_ned_to_quat_floats, flu_to_frd
from companion.geometry.geodesy import LocalFrame

GRAVITY_M_S2 = 9.80665
MAV_CMD_DO_REPOSITION = 192
MAV_CMD_DO_ORBIT = 34
MAV_CMD_NAV_WAYPOINT = 16
MAV_DO_REPOSITION_FLAGS_CHANGE_MODE = 1
MAV_FRAME_GLOBAL = 0
MAV_FRAME_GLOBAL_INT = 5
# SET_ATTITUDE_TARGET type_mask bits
ATT_IGNORE_ROLL_RATE = 0x01
ATT_IGNORE_PITCH_RATE = 0x02
ATT_IGNORE_YAW_RATE = 0x04
ATT_IGNORE_THROTTLE = 0x40
ATT_IGNORE_ATTITUDE = 0x80
# ArduPlane: roll alone from q (attitude ignored, roll-rate bit clear): 0xC6.
ARDUPLANE_ROLL_ONLY = (
    ATT_IGNORE_ATTITUDE | ATT_IGNORE_PITCH_RATE | ATT_IGNORE_YAW_RATE | ATT_IGNORE_THROTTLE
)
# SET_POSITION_TARGET_*: ignore velocity, acceleration, yaw and yaw rate (position only).
POS_TARGET_POSITION_ONLY = 0x0DF8
# Position, velocity and acceleration used; yaw and yaw rate ignored (PX4 AUTO_PATH).
POS_TARGET_PATH = 0x0C00
# PX4 v1.16 FixedwingPositionControl::Run (offboard trajectory_setpoint branch) signs the path
# curvature as -v_hat x a_n_hat (NED), the opposite of navigateLoiter's (+1/r clockwise): a
# physical turn's acceleration gives NPFG the feed-forward of the opposite turn. The normal part
# is mirrored about the velocity so that NPFG's feed-forward is the turn we ask for.
PX4_PATH_NORMAL_SIGN = -1.0
# ArduPlane waypoints: the carrot's loiter radius (m). Plane::update_loiter takes <= 1 m as
# "use WP_LOITER_RAD", so 2 m is the smallest that is applied.
ARDUPLANE_CARROT_RADIUS_M = 2.0
# Below this move (m) a loiter centre is not worth a new command.
_LOITER_RESEND_MOVE_M = 1.0
# The latched altitude follows the setpoint only when it moves by more than this (m).
_ALTITUDE_LATCH_M = 1.0
STATUSTEXT_LEN = 50
NAMED_VALUE_LEN = 10


def _deg_e7(deg: float) -> int:
    return round(deg * 1e7)


@dataclass
class _LastCommand:
    t_s: float
    key: tuple[float, ...]


class SetpointEncoder:
    """Turns each step's setpoint into the messages the configured autopilot understands."""

    def __init__(
        self,
        *,
        profile: str,
        style: str,
        frame: LocalFrame,
        target_system: int,
        target_component: int,
        airspeed_m_s: float,
        roll_limit_deg: float = 45.0,
        turn_efficiency: float = 1.0,
        ardupilot_waypoint_message: str = "do_reposition",
        command_period_s: float = 1.0,
        thrust: float = 0.5,
    ) -> None:
        if profile not in ("ardupilot", "px4"):
            raise ValueError(f"profile must be 'ardupilot' or 'px4', got {profile!r}")
        if style not in ("rates", "waypoints", "path", "autopilot-loiter"):
            raise ValueError(
                f"style must be rates, waypoints, path or autopilot-loiter, got {style!r}"
            )
        if ardupilot_waypoint_message not in ("do_reposition", "mission_item_int"):
            raise ValueError(
                "ardupilot_waypoint_message must be 'do_reposition' or 'mission_item_int', "
                f"got {ardupilot_waypoint_message!r}"
            )
        if not (isinstance(turn_efficiency, (int, float)) and 0.0 < turn_efficiency <= 1.0):
            raise ValueError(f"turn_efficiency must be in (0, 1], got {turn_efficiency!r}")
        if not (isinstance(roll_limit_deg, (int, float)) and 0.0 < roll_limit_deg < 90.0):
            raise ValueError(f"roll_limit_deg must be in (0, 90) deg, got {roll_limit_deg!r}")
        self.profile = profile
        self.style = style
        self.frame = frame
        self.target_system = target_system
        self.target_component = target_component
        self.airspeed_m_s = airspeed_m_s
        self.roll_limit_rad = math.radians(roll_limit_deg)
        self.turn_efficiency = float(turn_efficiency)
        self.waypoint_message = ardupilot_waypoint_message
        self.command_period_s = command_period_s
        self.thrust = thrust
        self._alt_m: float | None = None
        self._last_cmd: _LastCommand | None = None

    def reset(self) -> None:
        """Forget the engagement (setpoint None): the next setpoint is sent at once."""
        self._alt_m = None
        self._last_cmd = None

    def encode(
        self,
        setpoint: Setpoint | None,
        *,
        state: SupervisionState,
        t_s: float,
        time_boot_ms: int,
        vehicle: VehicleSample | None,
    ) -> list[Any]:
        """The messages to send for this step (possibly none)."""
        if setpoint is None:
            self.reset()
            return []
        if isinstance(setpoint, RateSetpoint):
            self._last_cmd = None
            return [self._rates(setpoint, time_boot_ms, vehicle)]
        if isinstance(setpoint, WaypointSetpoint):
            return self._waypoint(setpoint, t_s, time_boot_ms)
        if isinstance(setpoint, LoiterSetpoint):
            return self._loiter(setpoint, state, t_s, time_boot_ms, vehicle)
        if isinstance(setpoint, PathSetpoint):
            self._last_cmd = None
            return [self._path(setpoint, time_boot_ms)]
        raise ValueError(f"setpoint must be a Rate/Waypoint/Loiter/PathSetpoint, got {setpoint!r}")

    def proof_of_life(self, *, time_boot_ms: int, vehicle: VehicleSample | None) -> list[Any]:
        """PX4's pre-OFFBOARD stream: a neutral setpoint PX4 ignores outside OFFBOARD.

        PX4 enters OFFBOARD only after setpoints have streamed above 2 Hz (docs/design.md "How the
        autopilots take commands"), so the pilot's switch can succeed. Rates: zero body rates
        (wings level); waypoints: a point 500 m straight ahead at the current altitude.
        """
        if self.profile != "px4" or self.style == "autopilot-loiter":
            return []
        if self.style == "rates":
            return [self._rates(RateSetpoint(0.0, np.zeros(3)), time_boot_ms, vehicle)]
        if vehicle is None:
            return []
        if self.style == "path":
            # Straight ahead at the current height: wings level until the pilot engages.
            e = np.array([math.cos(vehicle.heading_rad), math.sin(vehicle.heading_rad), 0.0])
            straight = PathSetpoint(vehicle.pos_enu_m, self.airspeed_m_s * e, np.zeros(3))
            return [self._path(straight, time_boot_ms)]
        ahead = vehicle.pos_enu_m + 500.0 * np.array(
            [math.cos(vehicle.heading_rad), math.sin(vehicle.heading_rad), 0.0]
        )
        lat, lon, alt = self.frame.to_geodetic(ahead)
        return [self._position_target(_deg_e7(lat), _deg_e7(lon), round(alt, 1), time_boot_ms)]

    # -- rates ----------------------------------------------------------------------------
    def _rates(self, sp: RateSetpoint, time_boot_ms: int, vehicle: VehicleSample | None) -> Any:
        if self.profile == "ardupilot":
            v = sp.airspeed_m_s or (vehicle.airspeed_m_s if vehicle else self.airspeed_m_s)
            # A left turn (w > 0) is a negative (left-wing-down) roll in FRD.
            roll = -math.atan(v * sp.turn_rate_rad_s / (self.turn_efficiency * GRAVITY_M_S2))
            roll = max(-self.roll_limit_rad, min(self.roll_limit_rad, roll))
            # Pitch and yaw in q are not read under 0xC6; zero them so that no reading of the
            # mask could turn them into a pitch demand or a rudder deflection.
            q = euler_ned_to_quat_floats(roll, 0.0, 0.0)
            return mav2.MAVLink_set_attitude_target_message(
                time_boot_ms,
                self.target_system,
                self.target_component,
                ARDUPLANE_ROLL_ONLY,
                list(q),
                0.0,
                0.0,
                0.0,
                0.0,
            )
        if sp.body_rates_flu_rad_s is not None:
            flu = np.asarray(sp.body_rates_flu_rad_s, dtype=float)
        elif vehicle is not None and vehicle.body_to_enu is not None:
            # A world yaw rate w seen in the body: R^T (0, 0, w) (coordinated turn at the bank).
            flu = vehicle.body_to_enu.T @ np.array([0.0, 0.0, sp.turn_rate_rad_s])
        else:
            flu = np.array([0.0, 0.0, sp.turn_rate_rad_s])
        p, q_, r = (float(c) for c in flu_to_frd(flu))
        return mav2.MAVLink_set_attitude_target_message(
            time_boot_ms,
            self.target_system,
            self.target_component,
            ATT_IGNORE_ATTITUDE,
            [1.0, 0.0, 0.0, 0.0],
            p,
            q_,
            r,
            self.thrust,
        )

    # -- positions ------------------------------------------------------------------------
    def _geodetic(self, pos_enu_m: np.ndarray) -> tuple[int, int, float]:
        lat, lon, alt = self.frame.to_geodetic(pos_enu_m)
        if self._alt_m is None or abs(alt - self._alt_m) > _ALTITUDE_LATCH_M:
            self._alt_m = round(alt, 1)
        return _deg_e7(lat), _deg_e7(lon), self._alt_m

    def _due(self, t_s: float, key: tuple[float, ...], *, only_on_change: bool) -> bool:
        last = self._last_cmd
        if last is None:
            return True
        if t_s - last.t_s < self.command_period_s:
            return False
        return not only_on_change or key != last.key

    def _waypoint(self, sp: WaypointSetpoint, t_s: float, time_boot_ms: int) -> list[Any]:
        lat, lon, alt = self._geodetic(np.asarray(sp.pos_enu_m, dtype=float))
        if self.profile == "px4":
            return [self._position_target(lat, lon, alt, time_boot_ms)]
        if not self._due(t_s, (lat, lon, alt), only_on_change=False):
            return []
        self._last_cmd = _LastCommand(t_s, (lat, lon, alt))
        if self.waypoint_message == "mission_item_int":
            return [
                mav2.MAVLink_mission_item_int_message(
                    self.target_system,
                    self.target_component,
                    0,
                    MAV_FRAME_GLOBAL,
                    MAV_CMD_NAV_WAYPOINT,
                    2,  # current = 2: a guided-mode target, not a mission item
                    0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    lat,
                    lon,
                    alt,
                    0,
                )
            ]
        # A carrot with a tiny loiter radius: Plane::update_loiter then homes on the point
        # instead of orbiting it at WP_LOITER_RAD (docs/design.md, waypoint style).
        return [self._reposition(lat, lon, alt, radius_m=ARDUPLANE_CARROT_RADIUS_M, ccw=False)]

    def _loiter(
        self,
        sp: LoiterSetpoint,
        state: SupervisionState,
        t_s: float,
        time_boot_ms: int,
        vehicle: VehicleSample | None = None,
    ) -> list[Any]:
        lat, lon, alt = self._geodetic(np.asarray(sp.centre_enu_m, dtype=float))
        if self.profile == "px4" and self.style == "path":
            # PX4 leaves OFFBOARD without a >2 Hz stream: stream the circle itself as a path.
            return [self._path(self._circle_path(sp, vehicle), time_boot_ms)]
        if self.profile == "px4" and self.style != "autopilot-loiter":
            # PX4 circles over a lone position target at its tightest turn.
            return [self._position_target(lat, lon, alt, time_boot_ms)]
        key: tuple[float, ...] = (float(lat), float(lon), alt, round(sp.radius_m, 1), float(sp.ccw))
        last = self._last_cmd
        if last is not None and key != last.key:
            moved = self._moved_m(last.key, key)
            if moved < _LOITER_RESEND_MOVE_M and key[2:] == last.key[2:]:
                key = last.key
        if not self._due(t_s, key, only_on_change=True):
            return []
        self._last_cmd = _LastCommand(t_s, key)
        if self.profile == "px4":
            return [self._orbit(lat, lon, alt, sp.radius_m, sp.ccw)]
        return [self._reposition(lat, lon, alt, radius_m=sp.radius_m, ccw=sp.ccw)]

    def _circle_path(self, sp: LoiterSetpoint, vehicle: VehicleSample | None) -> PathSetpoint:
        """The loiter circle as a path: its point nearest the vehicle, the tangent there in the
        orbit's direction at the airspeed, and the centripetal acceleration V^2 / R."""
        c = np.asarray(sp.centre_enu_m, dtype=float)
        pos = c + np.array([sp.radius_m, 0.0, 0.0]) if vehicle is None else vehicle.pos_enu_m
        phi = math.atan2(pos[1] - c[1], pos[0] - c[0])
        radial = np.array([math.cos(phi), math.sin(phi), 0.0])
        sign = 1.0 if sp.ccw else -1.0
        tangent = sign * np.array([-radial[1], radial[0], 0.0])
        v = self.airspeed_m_s
        point = c + sp.radius_m * radial
        point[2] = c[2]
        return PathSetpoint(point, v * tangent, -(v * v / sp.radius_m) * radial)

    def _path(self, sp: PathSetpoint, time_boot_ms: int) -> Any:
        """PX4 offboard path: SET_POSITION_TARGET_GLOBAL_INT, type_mask 0x0C00.

        mavlink_receiver.cpp handle_message_set_position_target_global_int takes lat/lon/alt
        (AMSL in MAV_FRAME_GLOBAL_INT), NED velocity and acceleration; with the velocity finite
        FixedwingPositionControl flies FW_POSCTRL_MODE_AUTO_PATH (control_auto_path): NPFG
        follows the line through the point along the velocity with the curvature taken from
        the acceleration's normal part (PX4_PATH_NORMAL_SIGN), TECS holds the altitude and the
        airspeed. The altitude is latched like the other position styles'.
        """
        lat, lon, alt = self._geodetic(np.asarray(sp.pos_enu_m, dtype=float))
        vel = np.asarray(sp.vel_enu_m_s, dtype=float)
        acc = np.asarray(sp.accel_enu_m_s2, dtype=float)
        speed_h = math.hypot(vel[0], vel[1])
        if speed_h > 1e-6:
            t_hat = np.array([vel[0] / speed_h, vel[1] / speed_h, 0.0])
            along = float(acc @ t_hat)
            normal = acc - along * t_hat
            normal[2] = 0.0
            acc = along * t_hat + PX4_PATH_NORMAL_SIGN * normal + np.array([0.0, 0.0, acc[2]])
        v_ned = enu_to_ned(vel)
        a_ned = enu_to_ned(acc)
        return mav2.MAVLink_set_position_target_global_int_message(
            time_boot_ms,
            self.target_system,
            self.target_component,
            MAV_FRAME_GLOBAL_INT,
            POS_TARGET_PATH,
            lat,
            lon,
            alt,
            float(v_ned[0]),
            float(v_ned[1]),
            float(v_ned[2]),
            float(a_ned[0]),
            float(a_ned[1]),
            float(a_ned[2]),
            0.0,
            0.0,
        )

    @staticmethod
    def _moved_m(a: tuple[float, ...], b: tuple[float, ...]) -> float:
        dlat_m = (b[0] - a[0]) * 1e-7 * 111_320.0
        dlon_m = (b[1] - a[1]) * 1e-7 * 111_320.0 * math.cos(math.radians(a[0] * 1e-7))
        return math.hypot(dlat_m, dlon_m)

    def _reposition(self, lat: int, lon: int, alt: float, *, radius_m: float, ccw: bool) -> Any:
        return mav2.MAVLink_command_int_message(
            self.target_system,
            self.target_component,
            MAV_FRAME_GLOBAL,
            MAV_CMD_DO_REPOSITION,
            0,
            0,
            -1.0,  # ground speed: the autopilot's default
            0.0,  # flags: never MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
            float(radius_m),
            1.0 if ccw else 0.0,
            lat,
            lon,
            alt,
        )

    def _orbit(self, lat: int, lon: int, alt: float, radius_m: float, ccw: bool) -> Any:
        return mav2.MAVLink_command_int_message(
            self.target_system,
            self.target_component,
            MAV_FRAME_GLOBAL,
            MAV_CMD_DO_ORBIT,
            0,
            0,
            -radius_m if ccw else radius_m,  # > 0 clockwise
            math.nan,  # velocity: default
            math.nan,  # yaw behaviour: default
            0.0,
            lat,
            lon,
            alt,
        )

    def _position_target(self, lat: int, lon: int, alt: float, time_boot_ms: int) -> Any:
        return mav2.MAVLink_set_position_target_global_int_message(
            time_boot_ms,
            self.target_system,
            self.target_component,
            MAV_FRAME_GLOBAL_INT,
            POS_TARGET_POSITION_ONLY,
            lat,
            lon,
            alt,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        )


def statustext_messages(st: StatusText) -> list[Any]:
    """STATUSTEXT; longer than 49 bytes, in 50-byte chunks (MAVLink 2 ``id`` / ``chunk_seq``)
    whose last one holds a terminating zero: an empty chunk when the text fills the last one.

    PX4 zero-terminates a lone text at its 50th byte (``MavlinkStatustextHandler::
    should_publish_current``: a 50-byte one loses its last character) and publishes a chunked
    one only at a chunk with a zero in it (held, then shown as "[ missing ... ]", after one
    of 100 bytes); it keeps 126 bytes of it (LogMessage's text). A zero ends a text (the MAVLink
    spec), so every chunk but the last is a full 50 bytes: receivers join the bytes, and a
    UTF-8 character cut between two chunks is whole again."""
    raw = st.text.encode("utf-8", errors="replace")
    if len(raw) < STATUSTEXT_LEN:
        return [mav2.MAVLink_statustext_message(st.severity, raw, 0, 0)]
    chunk_id = (hash(st.text) & 0xFFFE) + 1
    chunks = [raw[i : i + STATUSTEXT_LEN] for i in range(0, len(raw), STATUSTEXT_LEN)]
    if len(chunks[-1]) == STATUSTEXT_LEN:
        chunks.append(b"")
    return [
        mav2.MAVLink_statustext_message(st.severity, c, chunk_id, seq)
        for seq, c in enumerate(chunks)
    ]


def named_value_message(name: str, value: float, time_boot_ms: int) -> Any:
    """NAMED_VALUE_FLOAT (name up to 10 characters), e.g. ("radial_err", 3.2)."""
    if len(name) > NAMED_VALUE_LEN:
        raise ValueError(f"name must be at most {NAMED_VALUE_LEN} characters, got {name!r}")
    return mav2.MAVLink_named_value_float_message(time_boot_ms, name.encode(), float(value))
