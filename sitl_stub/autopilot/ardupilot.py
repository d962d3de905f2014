"""ArduPlane as a companion meets it (docs/design.md "How the autopilots take commands").

Mirrors ArduPlane's GCS_MAVLink_Plane / mode_guided behaviour:

- HEARTBEAT: MAV_AUTOPILOT_ARDUPILOTMEGA, custom_mode = the Plane mode number, base_mode as
  GCS_MAVLINK_Plane::base_mode() builds it (stick mixing on: MANUAL_INPUT set in every mode).
- GUIDED (15) only: SET_ATTITUDE_TARGET as GCS_MAVLINK_Plane::handle_set_attitude_target
  reads it (type_mask inverted, attitude_mask = ~type_mask & 0x87): the roll, pitch and yaw of
  q (Euler, NED) are forced when the attitude bit 0x80 or that axis's rate bit (0x01 roll, 0x02
  pitch, 0x04 yaw) is clear, so a clear 0x80 forces all three; the throttle (thrust) is forced
  when 0x40 is clear; body rates are never flown. Each input is held for GUIDED_TIMEOUT from
  its last update, timed apart, after which TECS and the loiter at the guided point take over
  again. The forced pitch replaces TECS's pitch (ModeGuided::update), the forced yaw is a
  rudder deflection, not a heading (Plane::calc_nav_yaw_coordinated: commanded_rudder =
  forced_rpy_cd.z, +-4500 full scale), the forced throttle replaces TECS's; a HALE airframe
  flies them (:class:`sitl_stub.vehicles.HaleVehicle`).
- COMMAND_INT DO_REPOSITION (param3 radius > 0 applied, param4 != 0 counter-clockwise) and
  MISSION_ITEM_INT current=2 move the guided point. Outside GUIDED they are refused
  (COMMAND_ACK FAILED, MISSION_ACK MAV_MISSION_ERROR) unless DO_REPOSITION carries the
  CHANGE_MODE flag, which switches to GUIDED as the firmware does.
- loiter: the L1 law of :class:`sitl_stub.nav.L1Loiter` (no integral term), so the flown circle
  is larger than the commanded one when the airframe turns less than asked.
- SET_MESSAGE_INTERVAL faster than 40 Hz (under 1.25 loop periods at SCHED_LOOP_RATE 50) is
  DENIED with a STATUSTEXT, the stream left as it was (GCS_MAVLINK::set_message_interval).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from sitl_stub.autopilot.common import (
    ACCEPTED,
    DENIED,
    FAILED,
    UNSUPPORTED,
    Autopilot,
    Cmd,
    Demand,
    finite,
)
from sitl_stub.autopilot.telemetry import isa_density_ratio
from sitl_stub.mav import MAV
from sitl_stub.nav import L1Loiter
from sitl_stub.vehicles import HaleInputs, VehicleTruth

# SCHED_LOOP_RATE's default for a plane (50 Hz, AP_Scheduler): the shortest stream interval
# set_message_interval allows is 1.25 of it.
LOOP_PERIOD_US = 20_000

# ArduPlane Mode::Number for the modes the stub flies.
MODE_NUMBERS: dict[str, int] = {
    "MANUAL": 0,
    "CIRCLE": 1,
    "STABILIZE": 2,
    "FBWA": 5,
    "FBWB": 6,
    "CRUISE": 7,
    "AUTO": 10,
    "RTL": 11,
    "LOITER": 12,
    "GUIDED": 15,
}
_MODE_NAMES = {v: k for k, v in MODE_NUMBERS.items()}
# NAVL1_PERIOD: Tools/autotest/models/plane.parm sets 15 s (ArduPlane's default is 17 s). With
# the turn efficiency measured on --model plane (0.70) and loiter_radius's EAS2TAS^2 it
# reproduces the three loiter radii measured in ArduPlane SITL (40 -> 60.5, 60 -> 78, 100 ->
# 116 m) within 2.5 %, and the waypoints style's real flight within 4 % (docs/fidelity.md case
# 6). An earlier fit, 18 s with an efficiency of 0.75 and no scaling, matched the loiters but
# flew the waypoints carrot 41 % too well and the 200 m loiter 10 m too tight.
NAVL1_PERIOD_S = 15.0
NAVL1_DAMPING = 0.75
# PTCH_LIM_MAX_DEG / PTCH_LIM_MIN_DEG defaults: ModeGuided::update constrains a forced pitch.
PITCH_LIMIT_MAX_DEG = 20.0
PITCH_LIMIT_MIN_DEG = -25.0
# Plane::calc_nav_yaw_coordinated: the rudder output is constrained to +-4500 (full scale).
RUDDER_FULL_SCALE_CD = 4500.0
# SET_ATTITUDE_TARGET type_mask bits, as inverted by handle_set_attitude_target: an input is
# used when its bit in ~type_mask is set.
ROLL_BITS, PITCH_BITS, YAW_BITS, THROTTLE_BIT = 0x81, 0x82, 0x84, 0x40


def euler_of_quaternion(q: Any) -> tuple[float, float, float]:
    """Roll, pitch, yaw (rad, NED/FRD, Z-Y-X) of an attitude quaternion (w, x, y, z), as
    Quaternion::get_euler_roll / _pitch / _yaw compute them."""
    w, x, y, z = (float(c) for c in q)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def roll_pitch_of_quaternion(q: Any) -> tuple[float, float]:
    """Roll and pitch (rad) of a NED/FRD attitude quaternion (w, x, y, z)."""
    roll, pitch, _ = euler_of_quaternion(q)
    return roll, pitch


def rudder_of_yaw(yaw_rad: float) -> float:
    """The rudder deflection (-1..1, > 0 nose right) a forced yaw commands: forced_rpy_cd.z
    taken as commanded_rudder and constrained to +-4500 (calc_nav_yaw_coordinated)."""
    yaw_cd = math.degrees(yaw_rad) * 100.0
    return max(-1.0, min(1.0, yaw_cd / RUDDER_FULL_SCALE_CD))


class ArduPlane(Autopilot):
    """The ``ardupilot`` profile."""

    autopilot_id: ClassVar[int] = MAV.MAV_AUTOPILOT_ARDUPILOTMEGA
    profile: ClassVar[str] = "ardupilot"
    modes: ClassVar[tuple[str, ...]] = tuple(MODE_NUMBERS)
    # GCS_MAVLINK::handle_set_mode acks with the message id (11), "extraordinarily improper"
    # as its own comment says, not with MAV_CMD_DO_SET_MODE.
    set_mode_ack_command: ClassVar[int] = MAV.MAVLINK_MSG_ID_SET_MODE
    # ArduPlane's SRx_ defaults (GCS_MAVLink_Parameters.cpp, AP_MAV_DEFAULT_STREAM_RATE_* for
    # APM_BUILD_ArduPlane): every stream group at 1 Hz on every port, so a companion that does
    # not ask gets positions at 1 Hz (measured on real SITL's SERIAL1). HOME_POSITION is the
    # stub's own slow beacon. In ap_message order (ap_message.h), the order a bucket sends them.
    default_rates_hz: ClassVar[dict[str, float]] = {
        "HEARTBEAT": 1.0,
        "AHRS2": 1.0,  # STREAM_EXTRA1
        "ATTITUDE": 1.0,  # STREAM_EXTRA1
        "GLOBAL_POSITION_INT": 1.0,  # MSG_LOCATION, STREAM_POSITION
        "VFR_HUD": 1.0,  # STREAM_EXTRA2
        "SYS_STATUS": 1.0,  # STREAM_EXTENDED_STATUS
        "SYSTEM_TIME": 1.0,  # STREAM_EXTRA3
        "WIND": 1.0,  # STREAM_EXTRA3
        "LOCAL_POSITION_NED": 1.0,  # MSG_LOCAL_POSITION, STREAM_POSITION
        "HOME_POSITION": 0.2,
    }
    stream_buckets: ClassVar[bool] = True

    def on_reboot(self) -> None:
        # SET_ATTITUDE_TARGET inputs, axis -> (value, time set); ArduPlane times each apart:
        # roll, pitch (rad), rudder (-1..1, the forced yaw), throttle (0..1).
        self._forced: dict[str, tuple[float, float]] = {}
        self._guided_radius_m: float | None = None
        self._guided_ccw = False
        self._guided_wp: tuple[float, float] | None = None

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.on_reboot()

    def _set_interval(self, cmd: Any, t_s: float) -> int:
        """GCS_MAVLINK::set_message_interval: an interval (whole ms) that cap_message_interval
        would lengthen (under the loop period in us / 800, cut to whole ms) is DENIED with a
        STATUSTEXT: 40 Hz is the fastest at SCHED_LOOP_RATE 50."""
        us = cmd.p2
        if not finite(cmd.p1, us):
            return super()._set_interval(cmd, t_s)  # counted and DENIED there
        ms = 1 if us < 1000.0 else min(int(us // 1000), 60_000)
        capped_ms = int(LOOP_PERIOD_US / 800.0) if ms * 800 < LOOP_PERIOD_US else ms
        if us > 0.0 and capped_ms > ms:
            text = f"Requested rate for message ID {int(cmd.p1)} too fast. Increase SCHED_LOOP_RATE"
            self.queue(MAV.MAVLink_statustext_message(MAV.MAV_SEVERITY_INFO, text.encode(), 0, 0))
            return DENIED
        return super()._set_interval(cmd, t_s)

    def make_loiter(self, centre_en_m: tuple[float, float], radius_m: float, ccw: bool) -> L1Loiter:
        return L1Loiter(centre_en_m, radius_m, ccw, NAVL1_PERIOD_S, NAVL1_DAMPING)

    def loiter_radius_m(self, radius_m: float) -> float:
        """AP_L1_Control::loiter_radius: with NAVL1_LIM_BANK 0 (the default, and plane.parm's)
        the radius times EAS2TAS^2 (ISA here, at the height the loiter holds): 200 m becomes
        214 m at 684 m AMSL."""
        return radius_m / isa_density_ratio(self.frame.alt_m + self.hold_altitude_m)

    def loiter_at(self, centre_en_m: tuple[float, float], radius_m: float, ccw: bool) -> None:
        """AP_L1_Control::update_loiter flies ``loiter_radius(radius)``."""
        super().loiter_at(centre_en_m, self.loiter_radius_m(radius_m), ccw)

    def heartbeat_mode(self) -> tuple[int, int]:
        f = MAV
        if self.mode == "MANUAL":
            base = f.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        elif self.mode in ("STABILIZE", "FBWA", "FBWB", "CRUISE"):
            base = f.MAV_MODE_FLAG_STABILIZE_ENABLED
        else:
            base = f.MAV_MODE_FLAG_GUIDED_ENABLED | f.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode != "MANUAL":
            base |= f.MAV_MODE_FLAG_STABILIZE_ENABLED
        base |= f.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | f.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        return base, MODE_NUMBERS[self.mode]

    def mode_from_set_mode(self, base_mode: float, custom: float, sub: float) -> str | None:
        if not finite(base_mode) or not int(base_mode) & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return None  # _set_mode_common only takes custom modes
        if not finite(custom) or custom != int(custom):
            return None
        return _MODE_NAMES.get(int(custom))

    def _handle_set_mode(
        self, msg: Any, t_s: float, truth: VehicleTruth, src_sys: int, src_comp: int
    ) -> None:
        if not int(msg.base_mode) & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.counters["unsupported_commands"] += 1
            self.ack(self.set_mode_ack_command, UNSUPPORTED, src_sys, src_comp)
            return
        super()._handle_set_mode(msg, t_s, truth, src_sys, src_comp)

    def flight_sw_version(self) -> int:
        return (4 << 24) | (5 << 16) | (7 << 8) | 255  # 4.5.7 official

    def params(self) -> dict[str, float]:
        return {
            "SYSID_THISMAV": float(self.sysid),
            "WP_LOITER_RAD": self.spec.wp_loiter_radius_m,
            "RTL_RADIUS": 0.0,
            "ROLL_LIMIT_DEG": self.spec.roll_limit_deg,
            "NAVL1_PERIOD": NAVL1_PERIOD_S,
            "NAVL1_DAMPING": NAVL1_DAMPING,
            "GUID_TIMEOUT": self.spec.guided_timeout_s,
            "PTCH_LIM_MAX_DEG": PITCH_LIMIT_MAX_DEG,
            "PTCH_LIM_MIN_DEG": PITCH_LIMIT_MIN_DEG,
        }

    # ----- modes ----------------------------------------------------------------------------------
    def enter_mode(self, name: str, t_s: float, truth: VehicleTruth) -> None:
        self.mode = name
        self._clear_forced()
        radius = abs(self.spec.wp_loiter_radius_m)
        ccw = self.spec.wp_loiter_radius_m < 0.0  # WP_LOITER_RAD < 0 loiters counter-clockwise
        if name in ("MANUAL", "STABILIZE", "FBWA", "FBWB", "CRUISE"):
            self.hold_bank(0.0)  # sticks centred: wings level
        elif name == "CIRCLE":
            self.hold_bank(self.roll_limit_rad / 3.0)  # ModeCircle: nav_roll = roll_limit / 3
        elif name in ("RTL", "AUTO"):
            # RTL_RADIUS 0 -> WP_LOITER_RAD; AUTO without a mission ends in the same loiter at home.
            self.loiter_at((self.home_enu_m[0], self.home_enu_m[1]), radius, ccw)
        elif name == "LOITER":
            self.loiter_at(self.here(truth), radius, ccw)
        elif name == "GUIDED":
            self._guided_radius_m = None
            self._guided_ccw = ccw
            self._guided_wp = self.here(truth)
            self.loiter_at(self._guided_wp, radius, ccw)

    def _apply_guided(self) -> None:
        assert self._guided_wp is not None
        radius = self._guided_radius_m or abs(self.spec.wp_loiter_radius_m)
        self.loiter_at(self._guided_wp, radius, self._guided_ccw)

    # ----- companion input ------------------------------------------------------------------------
    def _clear_forced(self) -> None:
        self._forced.clear()

    def forced_inputs(self, t_s: float) -> dict[str, float]:
        """The SET_ATTITUDE_TARGET inputs in force at ``t_s``: ``roll``, ``pitch`` (rad),
        ``rudder`` (-1..1, > 0 nose right), ``throttle`` (0..1); absent when not forced."""
        if self.mode != "GUIDED":
            return {}
        timeout = self.spec.guided_timeout_s
        return {axis: v for axis, (v, t_set) in self._forced.items() if t_s - t_set <= timeout}

    def guided_demand(self, t_s: float, truth: VehicleTruth, dt_s: float) -> Demand | None:
        """Forced inputs while fresh (ModeGuided::update, calc_nav_yaw_coordinated), the loiter
        and TECS for the rest; None when nothing is forced."""
        if self.mode != "GUIDED" or not self._forced:
            return None
        forced = self.forced_inputs(t_s)
        if len(forced) < len(self._forced):
            self._forced = {a: self._forced[a] for a in forced}
            self.last_command = "guided timeout"  # back to the loiter at the last guided point
        if not forced:
            return None
        roll, pitch = forced.get("roll"), forced.get("pitch")
        if roll is not None:
            bank = roll
        elif self._loiter is not None:
            bank = self._loiter.bank(truth, self.roll_limit_rad, dt_s)
        else:
            bank = 0.0
        airframe = HaleInputs(
            self.hold_altitude_m, pitch, forced.get("rudder", 0.0), forced.get("throttle")
        )
        if pitch is None:
            return Demand(bank, altitude_m=self.hold_altitude_m, airframe=airframe)
        return Demand(bank, pitch, airframe=airframe)

    def profile_message(self, msg: Any, t_s: float, truth: VehicleTruth) -> bool:
        kind = msg.get_type()
        if kind == "SET_ATTITUDE_TARGET":
            self._attitude_target(msg, t_s)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._mission_item(msg, kind == "MISSION_ITEM_INT", t_s, truth)
        elif kind == "REQUEST_DATA_STREAM":
            self.request_data_stream(msg, t_s)
        elif kind == "SET_POSITION_TARGET_GLOBAL_INT":
            self.last_command = "SET_POSITION_TARGET_GLOBAL_INT (altitude only on Plane)"
        else:
            return False
        return True

    def _attitude_target(self, msg: Any, t_s: float) -> None:
        """GCS_MAVLINK_Plane::handle_set_attitude_target: type_mask inverted; roll, pitch and
        yaw each forced from q when 0x80 or its rate bit is clear (0x80 clear: all three), the
        throttle from thrust when 0x40 is clear; body rates are never flown."""
        if self.mode != "GUIDED":
            self.counters["ignored_messages"] += 1  # Plane only takes it in GUIDED; no ack exists
            return
        used = ~int(msg.type_mask) & 0xFF
        axes = [a for a, bits in (("roll", ROLL_BITS), ("pitch", PITCH_BITS), ("rudder", YAW_BITS))
                if used & bits]  # fmt: skip
        take_throttle = bool(used & THROTTLE_BIT)
        if not (axes or take_throttle):
            self.counters["ignored_messages"] += 1
            return
        values: dict[str, float] = {}
        if axes:
            if not finite(*(float(c) for c in msg.q)):
                self.counters["nan_fields"] += 1
                return
            norm = math.sqrt(sum(float(c) ** 2 for c in msg.q))
            if norm < 1e-6:
                self.counters["nan_fields"] += 1
                return
            roll, pitch, yaw = euler_of_quaternion([float(c) / norm for c in msg.q])
            lo, hi = math.radians(PITCH_LIMIT_MIN_DEG), math.radians(PITCH_LIMIT_MAX_DEG)
            angles = {"roll": roll, "pitch": max(lo, min(hi, pitch)), "rudder": rudder_of_yaw(yaw)}
            values.update((a, angles[a]) for a in axes)
        if take_throttle:
            if not finite(float(msg.thrust)):
                self.counters["nan_fields"] += 1
                return
            values["throttle"] = max(0.0, min(1.0, float(msg.thrust)))  # forced_throttle, %
        for axis, value in values.items():
            self._forced[axis] = (value, t_s)
        self.last_command = "SET_ATTITUDE_TARGET"

    def _mission_item(self, msg: Any, is_int: bool, t_s: float, truth: VehicleTruth) -> None:
        src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
        mission_type = getattr(msg, "mission_type", 0)

        def reply(result: int) -> None:
            self.queue(MAV.MAVLink_mission_ack_message(src_sys, src_comp, result, mission_type))

        self.last_command = f"{msg.get_type()} current={msg.current}"
        if msg.current == 3:
            reply(MAV.MAV_MISSION_ACCEPTED)  # altitude change: the HALE model keeps its altitude
            return
        if msg.current != 2:
            reply(MAV.MAV_MISSION_ERROR)  # no upload transaction open
            self.counters["refused_commands"] += 1
            return
        lat, lon = (msg.x * 1e-7, msg.y * 1e-7) if is_int else (msg.x, msg.y)
        if not finite(lat, lon) or abs(lat) > 90.0 or abs(lon) > 180.0:
            self.counters["nan_fields"] += 1
            reply(MAV.MAV_MISSION_INVALID_PARAM5_X)
            return
        if self.mode != "GUIDED":
            self.counters["refused_commands"] += 1
            reply(MAV.MAV_MISSION_ERROR)  # handle_guided_request fails outside GUIDED
            return
        self._guided_wp = self.en_of(lat, lon)
        self._clear_forced()
        self._apply_guided()
        reply(MAV.MAV_MISSION_ACCEPTED)

    def profile_command(self, cmd: Cmd, t_s: float, truth: VehicleTruth) -> int | None:
        c = cmd.command
        if c == MAV.MAV_CMD_DO_REPOSITION:
            return self._reposition(cmd, t_s, truth)
        if c == MAV.MAV_CMD_GUIDED_CHANGE_SPEED:
            return ACCEPTED if self.mode == "GUIDED" else FAILED  # the models keep their speed
        if c == MAV.MAV_CMD_GUIDED_CHANGE_ALTITUDE:
            return self._change_altitude(cmd, truth)
        if c == MAV.MAV_CMD_DO_CHANGE_SPEED:
            return ACCEPTED if self.mode in ("GUIDED", "AUTO") else FAILED
        if c == MAV.MAV_CMD_DO_CHANGE_ALTITUDE:
            return ACCEPTED
        if c == MAV.MAV_CMD_NAV_LOITER_UNLIM:
            self.set_mode("LOITER", t_s, truth, "command")
            return ACCEPTED
        if c == MAV.MAV_CMD_MISSION_START:
            self.set_mode("AUTO", t_s, truth, "command")
            return ACCEPTED
        if c == MAV.MAV_CMD_DO_ORBIT:
            return UNSUPPORTED
        return None

    def _change_altitude(self, cmd: Cmd, truth: VehicleTruth) -> int:
        """GUIDED_CHANGE_ALTITUDE (handle_command_int_guided_slew_commands): z in the frame given,
        only MAV_FRAME_GLOBAL (AMSL) or MAV_FRAME_GLOBAL_RELATIVE_ALT (home); -1 and 0 refused.
        A MALE climbs to it (at most 2 m/s); a HALE's TECS (at most 5 m/s, then first order)."""
        if self.mode != "GUIDED":
            return FAILED
        if not finite(cmd.z):
            self.counters["nan_fields"] += 1
            return DENIED
        if cmd.z in (-1.0, 0.0):
            return DENIED
        if cmd.frame == MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT:
            amsl_m = cmd.z + self._home_lla[2]
        elif cmd.frame == MAV.MAV_FRAME_GLOBAL:
            amsl_m = cmd.z
        else:
            return DENIED
        p = truth.pos_enu_m
        lat, lon, _ = self.frame.to_geodetic(float(p[0]), float(p[1]), float(p[2]))
        self.hold_altitude_m = self.frame.to_enu(lat, lon, amsl_m)[2]
        self.last_command = f"GUIDED_CHANGE_ALTITUDE {amsl_m:.1f} m AMSL"
        return ACCEPTED

    def _reposition(self, cmd: Cmd, t_s: float, truth: VehicleTruth) -> int:
        lat, lon = cmd.lat_lon_deg()
        if not finite(lat, lon):
            self.counters["nan_fields"] += 1
            return DENIED
        if abs(lat) > 90.0 or abs(lon) > 180.0:
            return DENIED
        change_mode = finite(cmd.p2) and int(cmd.p2) & MAV.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        if not (change_mode or self.mode == "GUIDED"):
            return FAILED
        if self.mode != "GUIDED":
            self.set_mode("GUIDED", t_s, truth, "DO_REPOSITION CHANGE_MODE")
        self._guided_wp = self.en_of(lat, lon)
        self._guided_ccw = finite(cmd.p4) and cmd.p4 != 0.0
        if finite(cmd.p3) and cmd.p3 > 0.0:
            self._guided_radius_m = cmd.p3
        self._clear_forced()
        self._apply_guided()
        self.last_command = (
            f"DO_REPOSITION {lat:.7f},{lon:.7f} r={cmd.p3:g} {'ccw' if self._guided_ccw else 'cw'}"
        )
        return ACCEPTED
