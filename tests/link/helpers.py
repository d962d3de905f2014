"""Wire helpers for the link tests: pack a message as an autopilot would and parse it back."""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav2


def wire(msg: Any, sysid: int = 1, compid: int = 1) -> Any:
    """``msg`` as received from (sysid, compid): packed to bytes and parsed by a fresh parser."""
    enc = mav2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    buf = msg.pack(enc)
    parser = mav2.MAVLink(None)
    out = parser.parse_buffer(buf)
    assert out is not None and len(out) == 1
    return out[0]


def heartbeat(custom_mode: int, armed: bool = True, autopilot: int = 3) -> Any:
    base = 128 | 1 if armed else 1
    return mav2.MAVLink_heartbeat_message(1, autopilot, base, custom_mode, 4, 3)
