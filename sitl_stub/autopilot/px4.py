"""PX4 (fixed wing, v1.16) as a companion meets it.

docs/design.md "How the autopilots take commands".

- HEARTBEAT: MAV_AUTOPILOT_PX4, custom_mode packs the main mode in bits 16-23 and the sub mode in
  bits 24-31 (px4_custom_mode union); base_mode flags as PX4's commander reports them.
- OFFBOARD (main 6) is entered only if setpoints have streamed above 2 Hz for
  ``OFFBOARD_MIN_STREAM_S``; an earlier request is acked ACCEPTED and the mode stays (measured on
  PX4 v1.16 SITL). In OFFBOARD: SET_ATTITUDE_TARGET body rates (type_mask 0x80) or attitude;
  SET_POSITION_TARGET_GLOBAL_INT / _LOCAL_NED read as mavlink_receiver.cpp does
  (:meth:`Px4._position_target`): position + velocity = FW_POSCTRL_MODE_AUTO_PATH, flown by
  :mod:`sitl_stub.npfg` (NPFG on the point and tangent, the curvature from the acceleration with
  the firmware's sign), position alone = go-to-point (loiter bits 0x3000 are not read, so it
  circles over the point at its tightest turn). After COM_OF_LOSS_T without a setpoint it
  falls back to HOLD.
- HOLD (AUTO.LOITER): loiter at NAV_LOITER_RAD (positive = clockwise); MAV_CMD_DO_ORBIT
  (param1 radius, sign = direction, positive clockwise; x/y centre) re-centres it. Flown as
  control_auto_loiter does (:class:`NpfgLoiter`): navigateLoiter, NPFG, the roll slew.
"""

from __future__ import annotations

import math
from dataclasses import KW_ONLY, dataclass
from typing import Any, ClassVar

from sitl_stub.autopilot.ardupilot import roll_pitch_of_quaternion
from sitl_stub.autopilot.common import (
    ACCEPTED,
    DENIED,
    TEMPORARILY_REJECTED,
    Autopilot,
    Cmd,
    Demand,
    finite,
)
from sitl_stub.mav import MAV
from sitl_stub.nav import Loiter, course_bank, goto_bank
from sitl_stub.npfg import (
    FW_AIRSPD_MAX,
    FW_AIRSPD_TRIM,
    Npfg,
    NpfgParams,
    RollSlewRate,
    Vec2,
    control_interval_s,
    normalized,
    offboard_loiter_radius_m,
    path_curvature,
)
from sitl_stub.vehicles import VehicleTruth

MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL, MAIN_AUTO, MAIN_OFFBOARD, MAIN_STABILIZED = 1, 2, 3, 4, 6, 7
SUB_LOITER, SUB_MISSION, SUB_RTL = 3, 4, 5
MODE_CODES: dict[str, tuple[int, int]] = {
    "MANUAL": (MAIN_MANUAL, 0),
    "ALTCTL": (MAIN_ALTCTL, 0),
    "POSCTL": (MAIN_POSCTL, 0),
    "STABILIZED": (MAIN_STABILIZED, 0),
    "OFFBOARD": (MAIN_OFFBOARD, 0),
    "HOLD": (MAIN_AUTO, SUB_LOITER),
    "MISSION": (MAIN_AUTO, SUB_MISSION),
    "RTL": (MAIN_AUTO, SUB_RTL),
}
_MODE_BY_CODE = {v: k for k, v in MODE_CODES.items()}
OFFBOARD_MIN_STREAM_S = 2.0  # PX4 docs: "more than a second"; 1.5 s was refused on v1.16 SITL
STREAM_MAX_GAP_S = 0.5  # above 2 Hz
# POSITION_TARGET_TYPEMASK bits
_POS_IGNORE = 0x7
_VEL_IGNORE = 0x38
_ACC_IGNORE = 0x1C0
_FORCE_SET = 0x200
_LOITER_BITS = 0x3000  # not POSITION_TARGET_TYPEMASK bits: v1.16's receiver never reads them
_ATT_IGNORE = 0x80
# handle_message_set_position_target_global_int takes a position only in these frames
# (MAV_FRAME_GLOBAL_INT, _RELATIVE_ALT_INT, _TERRAIN_ALT_INT); any other frame with a position
# is refused ("invalid coordinate frame"), a frame without a position is not checked.
_FRAME_GLOBAL_INT, _FRAME_GLOBAL_RELATIVE_ALT_INT, _FRAME_GLOBAL_TERRAIN_ALT_INT = 5, 6, 11
_INT32_MAX = 2**31 - 1


def custom_mode_of(main: int, sub: int) -> int:
    """px4_custom_mode: main mode in bits 16-23, sub mode in bits 24-31."""
    return (main << 16) | (sub << 24)


@dataclass(frozen=True)
class _Setpoint:
    """One offboard setpoint: rates (a, b, c FRD), attitude (a roll, b pitch), course (a),
    point / path (a east, b north, ENU metres; ``alt_m`` ENU up of pos_sp.alt; a path also has
    ``vel_ned_m_s`` and ``loiter_radius_m`` as FixedwingPositionControl::Run() computes it)."""

    kind: str  # "rates" | "attitude" | "point" | "course" | "path"
    a: float = 0.0
    b: float = 0.0
    c: float = 0.0
    _: KW_ONLY
    alt_m: float = math.nan
    vel_ned_m_s: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    loiter_radius_m: float = math.nan


class Px4(Autopilot):
    """The ``px4`` profile."""

    autopilot_id: ClassVar[int] = MAV.MAV_AUTOPILOT_PX4
    profile: ClassVar[str] = "px4"
    modes: ClassVar[tuple[str, ...]] = tuple(MODE_CODES)
    default_rates_hz: ClassVar[dict[str, float]] = {
        "HEARTBEAT": 1.0,
        "SYS_STATUS": 1.0,
        "GLOBAL_POSITION_INT": 5.0,
        "ATTITUDE": 20.0,
        "LOCAL_POSITION_NED": 1.0,
        "VFR_HUD": 4.0,
        "SYSTEM_TIME": 1.0,
        "HOME_POSITION": 0.5,
        "ATTITUDE_TARGET": 10.0,  # mavlink_main.cpp: 10 Hz on the onboard link
    }

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.on_reboot()

    def on_reboot(self) -> None:
        self._sp: _Setpoint | None = None
        self._sp_t_s = -math.inf
        self._stream_start_s = math.inf
        # FixedwingPositionControl's NPFG instance and roll slew (parameters at their defaults,
        # FW_R_LIM = the vehicle's roll limit).
        self._npfg = Npfg(NpfgParams(roll_limit_rad=self.roll_limit_rad))
        self._roll_slew = RollSlewRate()
        self._position_control = False

    def attitude_target_stamp_ms(self, t_s: float) -> int:
        """Boot time of the last setpoint received (0 before any), frozen while none arrives:
        PX4's MavlinkStreamAttitudeTarget re-sends the last att_sp with its own timestamp
        (zeroed if none), streams/ATTITUDE_TARGET.hpp."""
        return self.boot_ms(self._sp_t_s) if math.isfinite(self._sp_t_s) else 0

    def make_loiter(self, centre_en_m: tuple[float, float], radius_m: float, ccw: bool) -> Loiter:
        return NpfgLoiter(self, centre_en_m, radius_m, ccw)

    def npfg_inputs(self, truth: VehicleTruth) -> tuple[Vec2, Vec2, Vec2]:
        """(position, ground velocity, wind) in local NED (north, east) for NPFG, whose nominal
        airspeed is set to the vehicle's and its maximum to that x FW_AIRSPD_MAX / TRIM."""
        vel, air = truth.vel_enu_m_s, truth.air_vel_enu_m_s
        self._npfg.set_airspeed_nom(truth.airspeed_m_s)
        self._npfg.set_airspeed_max(truth.airspeed_m_s * FW_AIRSPD_MAX / FW_AIRSPD_TRIM)
        return (
            (float(truth.pos_enu_m[1]), float(truth.pos_enu_m[0])),
            (float(vel[1]), float(vel[0])),
            (float(vel[1] - air[1]), float(vel[0] - air[0])),
        )

    def position_roll(self, roll_rad: float, truth: VehicleTruth, dt_s: float) -> float:
        """Run()'s roll slew on the position controller's roll: it starts from the roll flown
        when the position controller takes over (setForcedValue outside position control)."""
        if not self._position_control:
            self._roll_slew.set_forced_value(truth.roll_rad)
            self._position_control = True
        return self._roll_slew.update(roll_rad, control_interval_s(dt_s))

    def heartbeat_mode(self) -> tuple[int, int]:
        f = MAV
        main, sub = MODE_CODES[self.mode]
        if main == MAIN_MANUAL:
            base = f.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        elif main in (MAIN_STABILIZED, MAIN_ALTCTL):
            base = f.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | f.MAV_MODE_FLAG_STABILIZE_ENABLED
        elif main == MAIN_POSCTL:
            base = (
                f.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                | f.MAV_MODE_FLAG_STABILIZE_ENABLED
                | f.MAV_MODE_FLAG_GUIDED_ENABLED
            )
        else:
            base = (
                f.MAV_MODE_FLAG_AUTO_ENABLED
                | f.MAV_MODE_FLAG_STABILIZE_ENABLED
                | f.MAV_MODE_FLAG_GUIDED_ENABLED
            )
        return base | f.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode_of(main, sub)

    def mode_from_set_mode(self, base_mode: float, custom: float, sub: float) -> str | None:
        if math.isnan(sub):  # SET_MODE message: packed custom_mode
            if not finite(custom):
                return None
            packed = int(custom)
            main, sub_i = (packed >> 16) & 0xFF, (packed >> 24) & 0xFF
        else:  # DO_SET_MODE: param2 main, param3 sub
            if not finite(custom, sub):
                return None
            main, sub_i = int(custom), int(sub)
        if main == MAIN_AUTO and sub_i == 0:
            sub_i = SUB_LOITER
        return _MODE_BY_CODE.get((main, sub_i))

    def flight_sw_version(self) -> int:
        return (1 << 24) | (16 << 16) | (0 << 8) | 255  # v1.16.0 release

    def params(self) -> dict[str, float]:
        return {
            "MAV_SYS_ID": float(self.sysid),
            "NAV_LOITER_RAD": self.spec.wp_loiter_radius_m,
            "COM_OF_LOSS_T": self.spec.com_of_loss_t_s,
            "FW_R_LIM": self.spec.roll_limit_deg,
        }

    # ----- modes ----------------------------------------------------------------------------------
    def offboard_available(self, t_s: float) -> bool:
        """Setpoints above 2 Hz, unbroken for OFFBOARD_MIN_STREAM_S (PX4's proof of life)."""
        fresh = t_s - self._sp_t_s <= STREAM_MAX_GAP_S
        return fresh and t_s - self._stream_start_s >= OFFBOARD_MIN_STREAM_S

    def _apply_mode_request(self, name: str | None, t_s: float, truth: VehicleTruth) -> int:
        if name is None:
            self.counters["refused_commands"] += 1
            return DENIED
        if name == "OFFBOARD" and not self.offboard_available(t_s):
            # v1.16: accepted on the wire, mode unchanged; read the mode from HEARTBEAT.
            self.last_command = "mode OFFBOARD requested (no setpoint stream yet)"
            return ACCEPTED
        self.set_mode(name, t_s, truth, "command")
        return ACCEPTED

    def enter_mode(self, name: str, t_s: float, truth: VehicleTruth) -> None:
        self.mode = name
        radius = abs(self.spec.wp_loiter_radius_m)
        ccw = self.spec.wp_loiter_radius_m < 0.0  # NAV_LOITER_RAD > 0 is clockwise
        if name in ("MANUAL", "STABILIZED", "ALTCTL", "POSCTL"):
            self.hold_bank(0.0)
        elif name in ("HOLD", "MISSION"):
            # MISSION without an uploaded mission holds where it is.
            self.loiter_at(self.here(truth), radius, ccw)
        elif name == "RTL":
            self.loiter_at((self.home_enu_m[0], self.home_enu_m[1]), radius, ccw)
        elif name == "OFFBOARD" and self._loiter is None and self._bank_hold_rad is None:
            self.hold_bank(0.0)

    def tick(self, t_s: float, truth: VehicleTruth) -> None:
        if self.mode == "OFFBOARD" and t_s - self._sp_t_s > self.spec.com_of_loss_t_s:
            self.set_mode("HOLD", t_s, truth, "offboard loss COM_OF_LOSS_T")

    def guided_demand(self, t_s: float, truth: VehicleTruth, dt_s: float) -> Demand | None:
        if self.mode != "OFFBOARD" or self._sp is None:
            if self._loiter is None:  # no position control: the slew restarts from the roll
                self._position_control = False
            return None
        sp = self._sp
        if sp.kind == "path":
            return self._control_auto_path(truth, sp, dt_s)
        self._position_control = False
        if sp.kind == "rates":
            return Demand(rates_frd_rad_s=(sp.a, sp.b, sp.c))
        if sp.kind == "attitude":
            return Demand(sp.a, sp.b)
        if sp.kind == "point":
            bank = goto_bank(truth, (sp.a, sp.b), self.roll_limit_rad)
        else:
            bank = course_bank(truth, sp.a, self.roll_limit_rad)
        return Demand(bank, altitude_m=self.hold_altitude_m)

    def _control_auto_path(self, truth: VehicleTruth, sp: _Setpoint, dt_s: float) -> Demand:
        """FixedwingPositionControl::control_auto_path (FW_POSCTRL_MODE_AUTO_PATH).

        curvature = 1 / loiter_radius (0 if NaN); navigatePathTangent -> NPFG guideToPath on
        (vehicle, ground velocity, wind, unit velocity of the setpoint, setpoint point,
        curvature); roll = NPFG's roll setpoint, then Run()'s roll slew (FW_PN_R_SLEW_MAX).
        TECS holds pos_sp.alt and the airspeed: the altitude goes to the airframe's height hold
        (a ``hale`` keeps its height anyway), the airspeed is the vehicle's. NPFG's nominal
        airspeed is the vehicle's airspeed, its maximum that times FW_AIRSPD_MAX /
        FW_AIRSPD_TRIM (20 / 15, the defaults). Frames: local NED (north, east).
        """
        pos, ground_vel, wind = self.npfg_inputs(truth)
        curvature = path_curvature(sp.loiter_radius_m)
        tangent = normalized((sp.vel_ned_m_s[0], sp.vel_ned_m_s[1]))
        self._npfg.navigate_path_tangent(pos, (sp.b, sp.a), tangent, ground_vel, wind, curvature)
        roll = self.position_roll(self._npfg.roll_setpoint, truth, dt_s)
        return Demand(roll, altitude_m=sp.alt_m)

    # ----- companion input ------------------------------------------------------------------------
    def _setpoint(self, sp: _Setpoint, t_s: float, what: str) -> None:
        if t_s - self._sp_t_s > STREAM_MAX_GAP_S:
            self._stream_start_s = t_s
        self._sp_t_s = t_s
        self._sp = sp
        self.last_command = what

    def profile_message(self, msg: Any, t_s: float, truth: VehicleTruth) -> bool:
        kind = msg.get_type()
        if kind == "SET_ATTITUDE_TARGET":
            if msg.type_mask & _ATT_IGNORE:
                rates = [
                    0.0 if msg.type_mask & bit else float(v)
                    for bit, v in ((1, msg.body_roll_rate), (2, msg.body_pitch_rate),
                                   (4, msg.body_yaw_rate))
                ]  # fmt: skip
                if not finite(*rates):
                    self.counters["nan_fields"] += 1
                    return True
                self._setpoint(_Setpoint("rates", *rates), t_s, "SET_ATTITUDE_TARGET rates")
            else:
                q = [float(c) for c in msg.q]
                norm = math.sqrt(sum(c * c for c in q)) if finite(*q) else 0.0
                if norm < 1e-6:
                    self.counters["nan_fields"] += 1
                    return True
                roll, pitch = roll_pitch_of_quaternion([c / norm for c in q])
                self._setpoint(_Setpoint("attitude", roll, pitch), t_s, "SET_ATTITUDE_TARGET q")
            return True
        if kind in ("SET_POSITION_TARGET_GLOBAL_INT", "SET_POSITION_TARGET_LOCAL_NED"):
            self._position_target(msg, kind, t_s)
            return True
        return False

    def _position_target(self, msg: Any, kind: str, t_s: float) -> None:
        """mavlink_receiver.cpp handle_message_set_position_target_global_int / _local_ned, then
        FixedwingPositionControl::Run()'s offboard branch and set_control_mode_current.

        Receiver: a type_mask bit makes its field NaN (GLOBAL_INT: any of the X/Y/Z bits drops
        the whole position); GLOBAL_INT alt -> local z = ref_alt - alt (frame 5), = (home.alt -
        alt) - ref_alt (frame 6, as the source writes it; the same as ref_alt - (home.alt + alt)
        here, where home is the EKF origin), = ref_alt - (alt + terrain) (frame 11; the stub's
        terrain is flat at home); other frames with a position are refused. A message with an
        acceleration and the FORCE bit is refused. Refused messages are no proof of life.
        Position controller: position and velocity all finite -> AUTO_PATH ("path", with
        loiter_radius from the acceleration, :func:`sitl_stub.npfg.offboard_loiter_radius_m`);
        position only -> AUTO (go-to-point). Velocity without a position steers the course
        (the stub's own reading). pos_sp.alt = ref_alt - z.
        """
        mask = msg.type_mask & ~_LOITER_BITS
        nan = math.nan

        def used(bit: int, value: float) -> float:
            return nan if mask & bit else float(value)

        ref_alt = self._home_lla[2]  # the EKF origin is home, the scenario origin
        if kind == "SET_POSITION_TARGET_GLOBAL_INT":
            e = n = z = nan
            if not mask & _POS_IGNORE:
                frame = msg.coordinate_frame
                lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
                if frame not in (
                    _FRAME_GLOBAL_INT,
                    _FRAME_GLOBAL_RELATIVE_ALT_INT,
                    _FRAME_GLOBAL_TERRAIN_ALT_INT,
                ):
                    self.counters["ignored_messages"] += 1
                    return
                if abs(lat) > 90.0 or abs(lon) > 180.0:
                    self.counters["nan_fields"] += 1
                    return
                e, n = self.en_of(lat, lon)
                if frame == _FRAME_GLOBAL_INT:
                    z = ref_alt - float(msg.alt)
                elif frame == _FRAME_GLOBAL_RELATIVE_ALT_INT:
                    z = (self._home_lla[2] - float(msg.alt)) - ref_alt
                else:
                    z = ref_alt - (float(msg.alt) + self._home_lla[2])
        else:
            if msg.coordinate_frame != MAV.MAV_FRAME_LOCAL_NED:
                self.counters["ignored_messages"] += 1  # BODY_NED (velocity only) not emulated
                return
            x, y, z = used(0x1, msg.x), used(0x2, msg.y), used(0x4, msg.z)
            e, n = y + self.home_enu_m[0], x + self.home_enu_m[1]
        vel = (used(0x8, msg.vx), used(0x10, msg.vy), used(0x20, msg.vz))
        acc = (used(0x40, msg.afx), used(0x80, msg.afy), used(0x100, msg.afz))
        has_pos = not all(math.isnan(c) for c in (e, n, z))
        has_vel = not all(math.isnan(c) for c in vel)
        has_acc = not all(math.isnan(c) for c in acc)
        if has_acc and mask & _FORCE_SET:
            self.counters["ignored_messages"] += 1  # "force not supported"
            return
        if not (has_pos or has_vel or has_acc):
            self.counters["ignored_messages"] += 1
            return
        if finite(e, n, z):
            alt_up = (ref_alt - z) - self.frame.alt_m  # pos_sp.alt, as ENU up
            if finite(*vel):
                radius = offboard_loiter_radius_m(vel, acc)
                sp = _Setpoint("path", e, n, alt_m=alt_up, vel_ned_m_s=vel, loiter_radius_m=radius)
                self._setpoint(sp, t_s, f"{kind} path")
            else:
                self._setpoint(_Setpoint("point", e, n, alt_m=alt_up), t_s, f"{kind} point")
        elif has_pos and not has_vel:
            self.counters["nan_fields"] += 1  # a position with a NaN in it, nothing else
        elif not mask & (0x8 | 0x10):
            if not finite(vel[0], vel[1]) or math.hypot(vel[0], vel[1]) < 1e-3:
                self.counters["nan_fields"] += 1
                return
            course = math.atan2(vel[0], vel[1])  # NED (vx north, vy east) -> ENU course
            self._setpoint(_Setpoint("course", course), t_s, f"{kind} velocity")
        else:
            self.counters["ignored_messages"] += 1

    def profile_command(self, cmd: Cmd, t_s: float, truth: VehicleTruth) -> int | None:
        if cmd.command == MAV.MAV_CMD_DO_ORBIT:
            return self._orbit(cmd, t_s, truth)
        if cmd.command == MAV.MAV_CMD_DO_REPOSITION:
            lat, lon = cmd.lat_lon_deg()
            if not finite(lat, lon) or abs(lat) > 90.0 or abs(lon) > 180.0:
                self.counters["nan_fields"] += 1
                return DENIED
            self.set_mode("HOLD", t_s, truth, "DO_REPOSITION")  # navigator repositions in HOLD
            radius = cmd.p3 if finite(cmd.p3) and cmd.p3 > 0.0 else self.spec.wp_loiter_radius_m
            assert self._loiter is not None
            self._loiter.retarget(self.en_of(lat, lon), abs(radius), self._loiter.ccw)
            return ACCEPTED
        return None

    def _orbit(self, cmd: Cmd, t_s: float, truth: VehicleTruth) -> int:
        if self.mode != "HOLD":
            return TEMPORARILY_REJECTED
        radius = cmd.p1 if finite(cmd.p1) and cmd.p1 != 0.0 else self.spec.wp_loiter_radius_m
        unset = (cmd.is_int and int(cmd.x) == _INT32_MAX) or not finite(cmd.x, cmd.y)
        if unset:
            centre = self._loiter.centre_en_m if self._loiter is not None else self.here(truth)
        else:
            lat, lon = cmd.lat_lon_deg()
            if abs(lat) > 90.0 or abs(lon) > 180.0:
                return DENIED
            centre = self.en_of(lat, lon)
        self.loiter_at(centre, abs(radius), ccw=radius < 0.0)  # positive radius: clockwise
        self.last_command = f"DO_ORBIT r={radius:g}"
        return ACCEPTED


class NpfgLoiter:
    """control_auto_loiter's lateral part (HOLD and MAV_CMD_DO_ORBIT, FixedwingPositionControl):
    navigateLoiter on the circle -> NPFG guideToPath -> Run()'s roll slew, with the airspeeds
    set as for a path (:meth:`Px4._control_auto_path`). Re-centring keeps NPFG's state, as a
    new position setpoint does in the firmware. Frames: ENU in, local NED inside."""

    def __init__(self, px4: Px4, centre_en_m: tuple[float, float], radius_m: float, ccw: bool):
        self._px4 = px4
        self.retarget(centre_en_m, radius_m, ccw)

    def retarget(self, centre_en_m: tuple[float, float], radius_m: float, ccw: bool) -> None:
        self.centre_en_m, self.radius_m, self.ccw = centre_en_m, radius_m, ccw

    def bank(self, truth: VehicleTruth, roll_limit_rad: float, dt_s: float) -> float:
        npfg = self._px4._npfg
        pos, ground_vel, wind = self._px4.npfg_inputs(truth)
        centre = (self.centre_en_m[1], self.centre_en_m[0])
        npfg.navigate_loiter(centre, pos, self.radius_m, self.ccw, ground_vel, wind)
        return self._px4.position_roll(npfg.roll_setpoint, truth, dt_s)
