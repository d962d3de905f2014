"""What ArduPlane and PX4 share on the link: identity, telemetry, streams, commands, reboot.

Sans-I/O: :meth:`Autopilot.handle` takes a decoded message and the simulated time,
:meth:`Autopilot.update` returns the :class:`Demand` for the vehicle, :meth:`Autopilot.telemetry`
queues the due messages; :meth:`Autopilot.drain` hands the queued replies to the link. Profiles
(:mod:`.ardupilot`, :mod:`.px4`) supply the mode table and the guided-control rules.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from sitl_stub.autopilot import telemetry as tm
from sitl_stub.autopilot.commands import Cmd as Cmd  # re-exported
from sitl_stub.autopilot.commands import finite as finite  # re-exported
from sitl_stub.autopilot.streams import STREAM_GROUPS, Streams
from sitl_stub.autopilot.telemetry import EPOCH_UNIX_US as EPOCH_UNIX_US  # re-exported
from sitl_stub.autopilot.wgs84 import LocalFrame
from sitl_stub.mav import MAV
from sitl_stub.nav import L1Loiter, Loiter
from sitl_stub.scenario import VehicleSpec
from sitl_stub.vehicles import HaleInputs, VehicleTruth

FloatArray = NDArray[np.float64]

REBOOT_SILENCE_S = 2.0
FORCE_DISARM_MAGIC = 21196.0
ACCEPTED = MAV.MAV_RESULT_ACCEPTED
DENIED = MAV.MAV_RESULT_DENIED
FAILED = MAV.MAV_RESULT_FAILED
UNSUPPORTED = MAV.MAV_RESULT_UNSUPPORTED
TEMPORARILY_REJECTED = MAV.MAV_RESULT_TEMPORARILY_REJECTED


@dataclass(frozen=True)
class Demand:
    """What the autopilot asks of the airframe: a bank/pitch attitude, or body rates (FRD).

    ``altitude_m`` (ENU up): the autopilot's own navigation holds this height (a MALE airframe
    then pitches for it instead of holding ``pitch_rad``); None when the pitch is forced.
    ``airframe``: what a HALE airframe flies besides the bank (ArduPlane's forced pitch, rudder
    and throttle, :class:`sitl_stub.vehicles.HaleInputs`); None: TECS holds ``altitude_m`` (or
    the height it last held) and the trim airspeed.
    """

    bank_rad: float = 0.0
    pitch_rad: float = 0.0
    rates_frd_rad_s: tuple[float, float, float] | None = None
    altitude_m: float | None = None
    airframe: HaleInputs | None = None

    def hale_inputs(self) -> HaleInputs:
        """The :class:`HaleInputs` a HALE airframe flies for this demand."""
        return self.airframe if self.airframe is not None else HaleInputs(self.altitude_m)


class Autopilot:
    """Base of the two profiles. Subclasses set the class attributes and the hooks below."""

    autopilot_id: ClassVar[int]
    profile: ClassVar[str]
    default_rates_hz: ClassVar[dict[str, float]]
    stream_buckets: ClassVar[bool] = False  # Streams(buckets=...): ArduPilot's
    modes: ClassVar[tuple[str, ...]]
    # The ``command`` of the COMMAND_ACK that answers a SET_MODE message.
    set_mode_ack_command: ClassVar[int] = MAV.MAV_CMD_DO_SET_MODE

    def __init__(self, spec: VehicleSpec, frame: LocalFrame, physics_rate_hz: float) -> None:
        self.spec = spec
        self.sysid = spec.sysid
        self.frame = frame
        self.roll_limit_rad = math.radians(spec.roll_limit_deg)
        self.streams = Streams(self.default_rates_hz, physics_rate_hz, buckets=self.stream_buckets)
        self.outbox: list[Any] = []
        self.counters: dict[str, int] = {
            "not_for_us": 0,
            "nan_fields": 0,
            "ignored_messages": 0,
            "unsupported_commands": 0,
            "refused_commands": 0,
            "dropped_while_rebooting": 0,
            "internal_errors": 0,
        }
        self.last_command = ""
        self.armed = spec.armed
        self.mode = spec.mode
        self._boot_t0_s = 0.0
        self._silent_until_s = -1.0
        self._pending_reboot_s: float | None = None
        self._last_t_s = 0.0
        self._loiter: Loiter | None = None
        self._bank_hold_rad: float | None = 0.0
        self._started = False
        self.home_enu_m = (0.0, 0.0, 0.0)
        # Height the autopilot's own navigation holds (set on every mode entry).
        self.hold_altitude_m = float(spec.start_enu_m[2])
        self._home_lla = (frame.lat_deg, frame.lon_deg, frame.alt_m)

    # ----- profile hooks -------------------------------------------------------------------------
    def heartbeat_mode(self) -> tuple[int, int]:
        """(base_mode flags without SAFETY_ARMED, custom_mode) as the firmware encodes them."""
        raise NotImplementedError

    def enter_mode(self, name: str, t_s: float, truth: VehicleTruth) -> None:
        """Switch to ``name`` (already validated) and set up its navigation."""
        raise NotImplementedError

    def mode_from_set_mode(self, base_mode: float, custom: float, sub: float) -> str | None:
        raise NotImplementedError

    def profile_command(self, cmd: Cmd, t_s: float, truth: VehicleTruth) -> int | None:
        """Result for commands the profile handles, None to fall through to the common table."""
        return None

    def profile_message(self, msg: Any, t_s: float, truth: VehicleTruth) -> bool:
        """True if the profile consumed ``msg``."""
        return False

    def guided_demand(self, t_s: float, truth: VehicleTruth, dt_s: float) -> Demand | None:
        """Demand from companion setpoints, or None to fly the mode's own navigation."""
        return None

    def tick(self, t_s: float, truth: VehicleTruth) -> None:
        """Timeouts and failsafes, before the demand is computed."""

    def attitude_target_stamp_ms(self, t_s: float) -> int:
        """time_boot_ms of ATTITUDE_TARGET: the setpoint's stamp (here: now)."""
        return self.boot_ms(t_s)

    # ----- time and identity ---------------------------------------------------------------------
    def boot_s(self, t_s: float) -> float:
        return max(0.0, t_s - self._boot_t0_s)

    def boot_ms(self, t_s: float) -> int:
        return int(self.boot_s(t_s) * 1000.0) & 0xFFFFFFFF

    def silent(self, t_s: float) -> bool:
        return t_s < self._silent_until_s

    def queue(self, msg: Any) -> None:
        self.outbox.append(msg)

    def drain(self) -> list[Any]:
        out, self.outbox = self.outbox, []
        return out

    def ack(self, cmd: int, result: int, src_sys: int, src_comp: int) -> None:
        self.queue(MAV.MAVLink_command_ack_message(cmd, result, 0, 0, src_sys, src_comp))

    # ----- modes ----------------------------------------------------------------------------------
    def set_mode(self, name: str, t_s: float, truth: VehicleTruth, why: str) -> bool:
        if name not in self.modes:
            return False
        if name == self.mode and self._started and why != "pilot":
            return True  # both firmwares return early for the current mode: no re-entry
        # Loiter, HOLD, GUIDED and RTL keep the height the mode was entered at (kinematic models
        # have no climb commands; a MALE that climbed under OFFBOARD stays up in HOLD).
        self.hold_altitude_m = float(truth.pos_enu_m[2])
        self.enter_mode(name, t_s, truth)
        self.last_command = f"mode {name} ({why})"
        return True

    def pilot_mode(self, name: str, t_s: float, truth: VehicleTruth) -> None:
        """Scripted RC mode switch (a failsafe the companion must notice in HEARTBEAT)."""
        if not self.set_mode(name, t_s, truth, "pilot"):
            raise ValueError(f"mode {name!r} is not a {self.profile} mode {self.modes}")

    def loiter_at(self, centre_en_m: tuple[float, float], radius_m: float, ccw: bool) -> None:
        self._bank_hold_rad = None
        if self._loiter is None:
            self._loiter = self.make_loiter(centre_en_m, radius_m, ccw)
        else:
            self._loiter.retarget(centre_en_m, radius_m, ccw)

    def make_loiter(self, centre_en_m: tuple[float, float], radius_m: float, ccw: bool) -> Loiter:
        return L1Loiter(centre_en_m, radius_m, ccw)

    def hold_bank(self, bank_rad: float) -> None:
        """Fly a constant bank (0 = wings level: manual modes with centred sticks)."""
        self._loiter = None
        self._bank_hold_rad = bank_rad

    # ----- reboot ---------------------------------------------------------------------------------
    def reboot(self, t_s: float, truth: VehicleTruth) -> None:
        """Restart: silent for REBOOT_SILENCE_S, then time_boot_ms from 0, defaults restored."""
        self._silent_until_s = t_s + REBOOT_SILENCE_S
        self._boot_t0_s = t_s + REBOOT_SILENCE_S
        self.streams.reset(self._silent_until_s)
        self.outbox.clear()
        self.armed = self.spec.armed
        self.mode = self.spec.mode  # it comes back in its start mode (the RC switch position)
        self.hold_bank(0.0)  # the airframe glides wings level while the autopilot boots
        self._started = False
        self.last_command = "reboot"
        self.on_reboot()

    def on_reboot(self) -> None:
        """Profile state to forget on reboot."""

    # ----- input ----------------------------------------------------------------------------------
    def handle(self, msg: Any, t_s: float, truth: VehicleTruth) -> None:
        """Take one decoded message addressed to anyone; foreign or broken ones are counted."""
        if self.silent(t_s):
            self.counters["dropped_while_rebooting"] += 1
            return
        target_sys = getattr(msg, "target_system", 0)
        target_comp = getattr(msg, "target_component", 0)
        if target_sys not in (0, self.sysid):
            self.counters["not_for_us"] += 1
            return
        if target_sys == self.sysid and target_comp not in (0, MAV.MAV_COMP_ID_AUTOPILOT1):
            self.counters["not_for_us"] += 1  # for a camera, gimbal, ...: routed, not handled
            return
        kind = msg.get_type()
        src_sys, src_comp = msg.get_srcSystem(), msg.get_srcComponent()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._handle_command(msg, kind == "COMMAND_INT", t_s, truth, src_sys, src_comp)
        elif kind == "SET_MODE":
            self._handle_set_mode(msg, t_s, truth, src_sys, src_comp)
        elif kind == "TIMESYNC":
            if msg.tc1 == 0:
                # Answer with our boot clock in ns, echoing ts1 (both firmwares do this).
                self.queue(MAV.MAVLink_timesync_message(int(self.boot_s(t_s) * 1e9), msg.ts1))
        elif kind == "MISSION_REQUEST_LIST":
            self.queue(MAV.MAVLink_mission_count_message(src_sys, src_comp, 0, msg.mission_type))
        elif kind == "PARAM_REQUEST_LIST":
            self._send_params()
        elif kind == "PARAM_REQUEST_READ":
            self._send_params(msg.param_id, msg.param_index)
        elif kind == "HEARTBEAT":
            pass  # a GCS or companion saying hello
        elif not self.profile_message(msg, t_s, truth):
            self.counters["ignored_messages"] += 1

    def params(self) -> dict[str, float]:
        return {}

    def _send_params(self, only_id: str | None = None, only_index: int = -1) -> None:
        """PARAM_VALUE for all (read-only) parameters, or the one asked for by id or index."""
        items = sorted(self.params().items())
        for index, (name, value) in enumerate(items):
            if only_id is not None and name != only_id and index != only_index:
                continue
            self.queue(
                MAV.MAVLink_param_value_message(
                    name.encode(), value, MAV.MAV_PARAM_TYPE_REAL32, len(items), index
                )
            )

    def _handle_set_mode(
        self, msg: Any, t_s: float, truth: VehicleTruth, src_sys: int, src_comp: int
    ) -> None:
        name = self.mode_from_set_mode(float(msg.base_mode), float(msg.custom_mode), math.nan)
        result = self._apply_mode_request(name, t_s, truth)
        self.ack(self.set_mode_ack_command, result, src_sys, src_comp)

    def _apply_mode_request(self, name: str | None, t_s: float, truth: VehicleTruth) -> int:
        if name is None or not self.set_mode(name, t_s, truth, "command"):
            self.counters["refused_commands"] += 1
            return FAILED
        return ACCEPTED

    def _handle_command(
        self, msg: Any, is_int: bool, t_s: float, truth: VehicleTruth, src_sys: int, src_comp: int
    ) -> None:
        cmd = Cmd.of_message(msg, is_int, src_sys, src_comp)
        self.last_command = f"{'COMMAND_INT' if is_int else 'COMMAND_LONG'} {cmd.command}"
        result = self.profile_command(cmd, t_s, truth)
        if result is None:
            result = self._common_command(cmd, t_s, truth)
        if result == UNSUPPORTED:
            self.counters["unsupported_commands"] += 1
        elif result != ACCEPTED:
            self.counters["refused_commands"] += 1
        self.ack(cmd.command, result, src_sys, src_comp)

    def _common_command(self, cmd: Cmd, t_s: float, truth: VehicleTruth) -> int:
        c = cmd.command
        if c == MAV.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(cmd, t_s)
        if c == MAV.MAV_CMD_GET_MESSAGE_INTERVAL:
            name = tm.message_name(cmd.p1)
            if name is None or not self.streams.known(name):
                return FAILED
            self.queue(
                MAV.MAVLink_message_interval_message(int(cmd.p1), self.streams.interval_us(name))
            )
            return ACCEPTED
        if c == MAV.MAV_CMD_REQUEST_MESSAGE:
            if not finite(cmd.p1):
                self.counters["nan_fields"] += 1
                return DENIED
            return ACCEPTED if self._send_one(int(cmd.p1), t_s, truth, None) else FAILED
        if c == MAV.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.queue(self.autopilot_version())
            return ACCEPTED
        if c == MAV.MAV_CMD_GET_HOME_POSITION:
            self.queue(self.home_position(t_s))
            return ACCEPTED
        if c == MAV.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm_disarm(cmd)
        if c == MAV.MAV_CMD_DO_SET_MODE:
            if not finite(cmd.p1, cmd.p2):
                self.counters["nan_fields"] += 1
                return DENIED
            if not int(cmd.p1) & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return UNSUPPORTED
            name = self.mode_from_set_mode(cmd.p1, cmd.p2, cmd.p3)
            return self._apply_mode_request(name, t_s, truth)
        if c == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self.set_mode("RTL", t_s, truth, "command")
            return ACCEPTED
        if c == MAV.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            if cmd.p1 == 1.0:
                self._pending_reboot_s = t_s + 0.5  # the ack goes out first, as on the firmware
                return ACCEPTED
            return UNSUPPORTED
        return UNSUPPORTED

    def _arm_disarm(self, cmd: Cmd) -> int:
        if not finite(cmd.p1):
            self.counters["nan_fields"] += 1
            return DENIED
        if cmd.p1 == 1.0:
            self.armed = True
            return ACCEPTED
        if cmd.p1 == 0.0:
            # Both firmwares refuse to disarm a flying aircraft unless forced (param2 21196).
            if cmd.p2 != FORCE_DISARM_MAGIC:
                return FAILED
            self.armed = False
            return ACCEPTED
        return DENIED

    def _set_interval(self, cmd: Cmd, t_s: float) -> int:
        if not finite(cmd.p1, cmd.p2):
            self.counters["nan_fields"] += 1
            return DENIED
        name = tm.message_name(cmd.p1)
        if name is None or not self.streams.known(name):
            return FAILED
        self.streams.set_interval_us(name, cmd.p2, t_s)
        return ACCEPTED

    def request_data_stream(self, msg: Any, t_s: float) -> None:
        """REQUEST_DATA_STREAM (ArduPilot): a group rate, 0 or start_stop 0 stops it."""
        groups = STREAM_GROUPS.keys() if msg.req_stream_id == 0 else (msg.req_stream_id,)
        for group in groups:
            for name in STREAM_GROUPS.get(group, ()):
                hz = float(msg.req_message_rate) if msg.start_stop else 0.0
                self.streams.set_rate_hz(name, hz, t_s)

    # ----- per step -------------------------------------------------------------------------------
    def update(self, t_s: float, truth: VehicleTruth, dt_s: float) -> Demand:
        """Timeouts, scripted reboots and the navigation demand for this physics step.

        A HALE airframe gets the demand's other inputs (:meth:`Demand.hale_inputs`) through its
        truth's input port, read at its next step; the simulation loop hands it only the bank.
        """
        demand = self._demand(t_s, truth, dt_s)
        if truth.input_port is not None:
            truth.input_port.inputs = demand.hale_inputs()
        return demand

    def _demand(self, t_s: float, truth: VehicleTruth, dt_s: float) -> Demand:
        if self._pending_reboot_s is not None and t_s >= self._pending_reboot_s:
            self._pending_reboot_s = None
            self.reboot(t_s, truth)
        if self.silent(t_s):
            return Demand(0.0)
        if not self._started:
            self._started = True
            self.hold_altitude_m = float(truth.pos_enu_m[2])
            self.enter_mode(self.mode, t_s, truth)
        if self._bank_hold_rad is None and self._loiter is None:
            self.enter_mode(self.mode, t_s, truth)
        self.tick(t_s, truth)
        guided = self.guided_demand(t_s, truth, dt_s)
        if guided is not None:
            return guided
        if self._loiter is not None:
            bank = self._loiter.bank(truth, self.roll_limit_rad, dt_s)
        else:
            bank = self._bank_hold_rad or 0.0
        return Demand(bank, altitude_m=self.hold_altitude_m)

    # ----- output ---------------------------------------------------------------------------------
    def telemetry(self, t_s: float, truth: VehicleTruth, wind_enu_m_s: FloatArray) -> None:
        """Queue every stream that is due at ``t_s``."""
        if self.silent(t_s):
            return
        if not self._started:
            return
        cache: dict[str, Any] = {}
        for name in self.streams.due(t_s):
            self._send_one_name(name, t_s, truth, wind_enu_m_s, cache)

    def _send_one(
        self, msg_id: int, t_s: float, truth: VehicleTruth, wind: FloatArray | None
    ) -> bool:
        if msg_id == MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self.queue(self.autopilot_version())
            return True
        name = tm.message_name(float(msg_id))
        if name is None or (not self.streams.known(name) and name != "HOME_POSITION"):
            return False
        self._send_one_name(name, t_s, truth, wind, {})
        return True

    def _geodetic(self, truth: VehicleTruth, cache: dict[str, Any]) -> tuple[float, float, float]:
        lla = cache.get("lla")
        if lla is None:
            p = truth.pos_enu_m
            lla = self.frame.to_geodetic(float(p[0]), float(p[1]), float(p[2]))
            cache["lla"] = lla
        return lla

    def _send_one_name(
        self,
        name: str,
        t_s: float,
        truth: VehicleTruth,
        wind: FloatArray | None,
        cache: dict[str, Any],
    ) -> None:
        ms = self.boot_ms(t_s)
        if name == "HEARTBEAT":
            base, custom = self.heartbeat_mode()
            if self.armed:
                base |= MAV.MAV_MODE_FLAG_SAFETY_ARMED
            msg = tm.heartbeat(self.autopilot_id, base, custom)
        elif name == "GLOBAL_POSITION_INT":
            msg = tm.global_position_int(ms, truth, self._geodetic(truth, cache), self._home_lla[2])
        elif name == "ATTITUDE":
            msg = tm.attitude(ms, truth)
        elif name == "AHRS2":
            msg = tm.ahrs2(truth, self._geodetic(truth, cache))
        elif name == "LOCAL_POSITION_NED":
            msg = tm.local_position_ned(ms, truth, self.home_enu_m)
        elif name == "VFR_HUD":
            msg = tm.vfr_hud(truth, self._geodetic(truth, cache)[2])
        elif name == "SYS_STATUS":
            msg = tm.sys_status(self.bad_input_total())
        elif name == "SYSTEM_TIME":
            msg = tm.system_time(t_s, ms)
        elif name == "HOME_POSITION":
            msg = self.home_position(t_s)
        elif name == "WIND":
            msg = tm.wind(wind)
        elif name == "ATTITUDE_TARGET":
            msg = tm.attitude_target(self.attitude_target_stamp_ms(t_s), truth)
        else:
            return
        self.queue(msg)

    def bad_input_total(self) -> int:
        """SYS_STATUS errors_comm: malformed or misaddressed input (not merely unhandled)."""
        c = self.counters
        return c["not_for_us"] + c["nan_fields"]

    def home_position(self, t_s: float) -> Any:
        return tm.home_position(self._home_lla, t_s)

    def autopilot_version(self) -> Any:
        return tm.autopilot_version(self.sysid, self.flight_sw_version())

    def flight_sw_version(self) -> int:
        return 0

    # ----- geometry helpers for the profiles ------------------------------------------------------
    def en_of(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        e, n, _ = self.frame.to_enu(lat_deg, lon_deg, self.frame.alt_m)
        return e, n

    def here(self, truth: VehicleTruth) -> tuple[float, float]:
        return float(truth.pos_enu_m[0]), float(truth.pos_enu_m[1])
