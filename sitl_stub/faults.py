"""The scenario's fault schedule applied to one vehicle's link and autopilot (issue 5, faults).

- link drop windows: nothing in, nothing out (a radio out of range);
- duplicate_prob: a frame is sent twice; reorder_prob: a frame is held back and sent after the
  next one (both only on the vehicle -> client direction, where a radio or router does it);
- mode changes and reboots at scripted times, each fired once;
- bad-field windows (:class:`BadFields`): every state message is followed by a poisoned copy
  (lat = lon = 0, latitude out of range, NaN and inf floats), as a broken GPS or a hostile
  sender gives them;
- vehicle faults in time windows (:class:`VehicleFaults`): a reversed or stuck roll, a thrust
  loss, another turn efficiency (the airframe, :class:`sitl_stub.vehicles.HaleVehicle`), an
  autopilot that ignores the companion's setpoints, or sends nothing but HEARTBEAT, or whose
  attitude setpoint is NaN (ATTITUDE_TARGET's q NaN, the bank held: PX4 v1.16 SITL's OFFBOARD
  entry, 2026-12-25).

Deterministic: the draws come from the runner's seeded Generator, one pair per frame.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sitl_stub.mav import MAV
from sitl_stub.scenario import FaultSpec, ModeChange, Reboot, VehicleFault

# What "ignore_setpoints" drops: every way a companion steers (docs/design.md).
SETPOINT_MESSAGES = frozenset(
    {"SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_GLOBAL_INT", "SET_POSITION_TARGET_LOCAL_NED",
     "MISSION_ITEM_INT", "MISSION_ITEM"}
)  # fmt: skip
SETPOINT_COMMANDS = frozenset({192, 34})  # MAV_CMD_DO_REPOSITION, MAV_CMD_DO_ORBIT


class LinkFaults:
    """Fault filter for one vehicle's link."""

    def __init__(self, faults: FaultSpec, rng: np.random.Generator) -> None:
        self.faults = faults
        self._rng = rng
        self._held: list[bytes] | None = None
        self.dropped_out = 0
        self.dropped_in = 0
        self.duplicated = 0
        self.reordered = 0

    def link_up(self, t_s: float) -> bool:
        return not any(w.start_s <= t_s < w.end_s for w in self.faults.link_drops)

    def incoming(self, t_s: float, n_messages: int) -> bool:
        """True if messages received at ``t_s`` reach the autopilot."""
        if self.link_up(t_s):
            return True
        self.dropped_in += n_messages
        return False

    def outgoing(self, t_s: float, frames: list[bytes]) -> list[bytes]:
        """Frames that leave at ``t_s`` after drops, duplicates and reordering."""
        if not self.link_up(t_s):
            self.dropped_out += len(frames)
            if self._held is not None:
                self.dropped_out += len(self._held)
                self._held = None
            return []
        dup_p, reo_p = self.faults.duplicate_prob, self.faults.reorder_prob
        if dup_p <= 0.0 and reo_p <= 0.0:
            return frames
        out: list[bytes] = []
        for frame in frames:
            u_dup, u_reo = self._rng.random(2)
            copies = [frame] * (2 if u_dup < dup_p else 1)
            self.duplicated += len(copies) - 1
            if self._held is None and u_reo < reo_p:
                self._held = copies  # the duplicate, if any, travels with it
                self.reordered += 1
                continue
            out.extend(copies)
            if self._held is not None:
                out.extend(self._held)
                self._held = None
        return out


class EventSchedule:
    """Scripted pilot mode changes and reboots for one system id, in time order."""

    def __init__(self, faults: FaultSpec, sysid: int) -> None:
        self._modes: list[ModeChange] = sorted(
            (m for m in faults.mode_changes if m.sysid == sysid), key=lambda m: m.t_s
        )
        self._reboots: list[Reboot] = sorted(
            (r for r in faults.reboots if r.sysid == sysid), key=lambda r: r.t_s
        )

    def due(self, t_s: float) -> tuple[list[str], bool]:
        """(modes to switch to, whether to reboot) for events with time <= ``t_s`` not yet fired."""
        modes = []
        while self._modes and self._modes[0].t_s <= t_s + 1e-9:
            modes.append(self._modes.pop(0).mode)
        reboot = False
        while self._reboots and self._reboots[0].t_s <= t_s + 1e-9:
            self._reboots.pop(0)
            reboot = True
        return modes, reboot


class VehicleFaults:
    """The scripted vehicle faults of one system id (``faults.vehicle_faults``)."""

    def __init__(self, faults: FaultSpec, sysid: int) -> None:
        self._faults: list[VehicleFault] = [f for f in faults.vehicle_faults if f.sysid == sysid]
        self.dropped_setpoints = 0
        self.dropped_telemetry = 0

    def active(self, t_s: float) -> dict[str, float]:
        """kind -> value of the faults in force at ``t_s`` (a later entry wins)."""
        return {f.kind: f.value for f in self._faults if f.start_s <= t_s < f.end_s}

    def incoming(self, t_s: float, msgs: list[Any]) -> list[Any]:
        """The messages the autopilot takes: no setpoint while ``ignore_setpoints``."""
        if not self._faults or "ignore_setpoints" not in self.active(t_s):
            return msgs
        kept = [m for m in msgs if not _is_setpoint(m)]
        self.dropped_setpoints += len(msgs) - len(kept)
        return kept

    def outgoing(self, t_s: float, msgs: list[Any]) -> list[Any]:
        """The messages that leave: HEARTBEAT alone while ``telemetry_stop``; ATTITUDE_TARGET
        with a NaN q while ``attitude_setpoint_nan`` (PX4 sends q_d as it is)."""
        if not self._faults:
            return msgs
        active = self.active(t_s)
        if "attitude_setpoint_nan" in active:
            msgs = [_nan_q(m) if m.get_type() == "ATTITUDE_TARGET" else m for m in msgs]
        if "telemetry_stop" not in active:
            return msgs
        kept = [m for m in msgs if m.get_type() == "HEARTBEAT"]
        self.dropped_telemetry += len(msgs) - len(kept)
        return kept


def _nan_q(msg: Any) -> Any:
    nan = float("nan")
    return MAV.MAVLink_attitude_target_message(
        msg.time_boot_ms, msg.type_mask, [nan] * 4, msg.body_roll_rate, msg.body_pitch_rate,
        msg.body_yaw_rate, msg.thrust,
    )  # fmt: skip


def _is_setpoint(msg: Any) -> bool:
    kind = msg.get_type()
    if kind in SETPOINT_MESSAGES:
        return True
    return kind in ("COMMAND_INT", "COMMAND_LONG") and int(msg.command) in SETPOINT_COMMANDS


# Per message type, the poisoned copies it cycles through (field -> value).
_POISONS: dict[str, tuple[dict[str, float], ...]] = {
    "GLOBAL_POSITION_INT": ({"lat": 0, "lon": 0}, {"lat": 1_000_000_000}),
    "ATTITUDE": ({"roll": float("nan")}, {"yaw": float("inf")}),
    "VFR_HUD": ({"airspeed": float("nan")}, {"airspeed": float("-inf")}),
    "FOLLOW_TARGET": ({"lat": 0, "lon": 0}, {"alt": float("nan")}),
}


class BadFields:
    """In ``faults.bad_fields`` windows each state message is followed by a poisoned copy."""

    def __init__(self, faults: FaultSpec) -> None:
        self._windows = faults.bad_fields
        self.injected = 0

    def active(self, t_s: float) -> bool:
        return any(w.start_s <= t_s < w.end_s for w in self._windows)

    def inject(self, t_s: float, msgs: list[Any]) -> list[Any]:
        if not self._windows or not self.active(t_s):
            return msgs
        out: list[Any] = []
        for msg in msgs:
            out.append(msg)
            poisons = _POISONS.get(msg.get_type())
            if poisons is not None:
                fields = {f: getattr(msg, f) for f in msg.fieldnames}
                fields.update(poisons[self.injected % len(poisons)])
                out.append(type(msg)(**fields))
                self.injected += 1
        return out
