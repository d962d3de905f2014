"""The last check before a packet leaves: only what the daemon means to send, never arm/mode/param.

Issue 6 "Supervision: never fight the pilot" and issue 11 "Hostile input" (the allow-list). Two
lists, both checked by :func:`check_outgoing`:

- a forbid-list: SET_MODE, PARAM_SET, PARAM_EXT_SET, the arm/disarm and set-mode commands and
  DO_REPOSITION with the CHANGE_MODE flag are never sent, whatever else is allowed;
- an allow-list: the daemon sends its HEARTBEAT (requests.heartbeat_message), the stream
  requests (requests.stream_requests: COMMAND_LONG SET_MESSAGE_INTERVAL / REQUEST_MESSAGE; no
  REQUEST_DATA_STREAM, which would raise whole groups of ArduPilot's streams), its status
  (STATUSTEXT, NAMED_VALUE_FLOAT) and the setpoints of its profile and style
  (encode.SetpointEncoder, including the HOLD loiter and PX4's pre-OFFBOARD stream). Anything
  else is refused.

The encoder cannot produce anything else; the guard makes a future change that could fail loudly
instead of commanding the vehicle. Without a profile, the allow-list is the union over every
profile and style (what the daemon can send at all).
"""

from __future__ import annotations

from typing import Any

MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_DO_REPOSITION = 192
MAV_CMD_DO_ORBIT = 34
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
MAV_DO_REPOSITION_FLAGS_CHANGE_MODE = 1
FORBIDDEN_TYPES = frozenset({"SET_MODE", "PARAM_SET", "PARAM_EXT_SET"})
FORBIDDEN_COMMANDS = frozenset({MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE})

PROFILES = ("ardupilot", "px4")
STYLES = ("rates", "waypoints", "path", "autopilot-loiter")
# Sent whatever the profile (daemon.py: heartbeat, stream requests, status).
COMMON_TYPES = frozenset({"HEARTBEAT", "COMMAND_LONG", "STATUSTEXT", "NAMED_VALUE_FLOAT"})
COMMAND_LONG_COMMANDS = frozenset({MAV_CMD_SET_MESSAGE_INTERVAL, MAV_CMD_REQUEST_MESSAGE})
# The setpoint messages of each (profile, style), as encode.SetpointEncoder writes them. Every
# style may HOLD (a LoiterSetpoint): ArduPlane DO_REPOSITION, PX4 a position target (path:
# the circle as a path; autopilot-loiter: DO_ORBIT). PX4's proof of life is its style's own.
_SETPOINT_TYPES: dict[tuple[str, str], frozenset[str]] = {
    ("ardupilot", "rates"): frozenset({"SET_ATTITUDE_TARGET", "COMMAND_INT"}),
    ("ardupilot", "waypoints"): frozenset({"COMMAND_INT", "MISSION_ITEM_INT"}),
    ("ardupilot", "path"): frozenset({"SET_POSITION_TARGET_GLOBAL_INT", "COMMAND_INT"}),
    ("ardupilot", "autopilot-loiter"): frozenset({"COMMAND_INT"}),
    ("px4", "rates"): frozenset({"SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_GLOBAL_INT"}),
    ("px4", "waypoints"): frozenset({"SET_POSITION_TARGET_GLOBAL_INT"}),
    ("px4", "path"): frozenset({"SET_POSITION_TARGET_GLOBAL_INT"}),
    ("px4", "autopilot-loiter"): frozenset({"COMMAND_INT"}),
}
# COMMAND_INT carries a setpoint only: ArduPlane's DO_REPOSITION, PX4's DO_ORBIT.
_COMMAND_INT_COMMANDS = {
    "ardupilot": frozenset({MAV_CMD_DO_REPOSITION}),
    "px4": frozenset({MAV_CMD_DO_ORBIT}),
}
MISSION_ITEM_CURRENT_GUIDED = 2


class ForbiddenMessage(RuntimeError):
    """An outgoing message would arm, change the mode, write a parameter, or is not allowed."""


def allowed_types(profile: str | None = None, style: str | None = None) -> frozenset[str]:
    """The message types the daemon may send with ``profile`` / ``style`` (None: any)."""
    if profile is not None and profile not in PROFILES:
        raise ValueError(f"profile must be one of {PROFILES}, got {profile!r}")
    if style is not None and style not in STYLES:
        raise ValueError(f"style must be one of {STYLES}, got {style!r}")
    out = set(COMMON_TYPES)
    for (p, s), types in _SETPOINT_TYPES.items():
        if profile in (None, p) and style in (None, s):
            out |= types
    return frozenset(out)


def _commands_int(profile: str | None) -> frozenset[int]:
    if profile is None:
        return frozenset().union(*_COMMAND_INT_COMMANDS.values())
    return _COMMAND_INT_COMMANDS[profile]


def forbidden_reason(msg: Any) -> str | None:
    """Why ``msg`` must never be sent (the forbid-list), or None."""
    mtype = msg.get_type()
    if mtype in FORBIDDEN_TYPES:
        return f"{mtype} is never sent"
    if mtype in ("COMMAND_LONG", "COMMAND_INT"):
        if msg.command in FORBIDDEN_COMMANDS:
            return f"{mtype} command {msg.command} (arm/disarm or set mode) is never sent"
        if msg.command == MAV_CMD_DO_REPOSITION and int(msg.param2) & (
            MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        ):
            return f"{mtype} DO_REPOSITION with the CHANGE_MODE flag (param2={msg.param2})"
    return None


def not_allowed_reason(
    msg: Any, profile: str | None = None, style: str | None = None
) -> str | None:
    """Why ``msg`` is outside the allow-list of ``profile`` / ``style``, or None."""
    mtype = msg.get_type()
    allowed = allowed_types(profile, style)
    where = f" (profile {profile or 'any'}, style {style or 'any'})"
    if mtype not in allowed:
        return f"{mtype} is not in the allow-list{where}: {sorted(allowed)}"
    if mtype == "COMMAND_LONG" and msg.command not in COMMAND_LONG_COMMANDS:
        return f"COMMAND_LONG command {msg.command} is not a stream request{where}"
    if mtype == "COMMAND_INT" and msg.command not in _commands_int(profile):
        return f"COMMAND_INT command {msg.command} is not a setpoint command{where}"
    if mtype == "MISSION_ITEM_INT" and msg.current != MISSION_ITEM_CURRENT_GUIDED:
        return f"MISSION_ITEM_INT with current={msg.current} (only 2, a guided target){where}"
    return None


def check_outgoing(msg: Any, profile: str | None = None, style: str | None = None) -> None:
    """Raise :class:`ForbiddenMessage` unless ``msg`` is one the daemon may send."""
    reason = forbidden_reason(msg) or not_allowed_reason(msg, profile, style)
    if reason is not None:
        raise ForbiddenMessage(reason)
