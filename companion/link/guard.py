"""The last check before a packet leaves: the daemon never arms, changes modes or sets parameters.

Issue 6 "Supervision: never fight the pilot". The encoder cannot produce these messages; this
guard makes a future change that could fail loudly instead of commanding the vehicle.
"""

from __future__ import annotations

from typing import Any

MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_DO_REPOSITION = 192
MAV_DO_REPOSITION_FLAGS_CHANGE_MODE = 1
FORBIDDEN_TYPES = frozenset({"SET_MODE", "PARAM_SET", "PARAM_EXT_SET"})
FORBIDDEN_COMMANDS = frozenset({MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE})


class ForbiddenMessage(RuntimeError):
    """An outgoing message would arm, change the mode or write a parameter."""


def forbidden_reason(msg: Any) -> str | None:
    """Why ``msg`` must not be sent, or None if it may."""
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


def check_outgoing(msg: Any) -> None:
    """Raise :class:`ForbiddenMessage` if ``msg`` is one the daemon must never send."""
    reason = forbidden_reason(msg)
    if reason is not None:
        raise ForbiddenMessage(reason)
