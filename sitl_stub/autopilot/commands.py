"""COMMAND_LONG and COMMAND_INT in one shape, as both firmwares convert one into the other."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from sitl_stub.mav import MAV


def finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


@dataclass(frozen=True)
class Cmd:
    """COMMAND_LONG or COMMAND_INT in one shape; ``x``/``y`` are degE7 (INT) or degrees (LONG)."""

    command: int
    p1: float
    p2: float
    p3: float
    p4: float
    x: float
    y: float
    z: float
    frame: int
    is_int: bool
    src_sys: int
    src_comp: int

    def lat_lon_deg(self) -> tuple[float, float]:
        if self.is_int:
            return self.x * 1e-7, self.y * 1e-7
        return self.x, self.y

    def params(self) -> tuple[float, ...]:
        return (self.p1, self.p2, self.p3, self.p4, self.x, self.y, self.z)

    @classmethod
    def of_message(cls, msg: Any, is_int: bool, src_sys: int, src_comp: int) -> Cmd:
        """From a decoded COMMAND_INT (x/y degE7, its frame) or COMMAND_LONG (param5-7)."""
        if is_int:
            return cls(
                msg.command,
                msg.param1,
                msg.param2,
                msg.param3,
                msg.param4,
                float(msg.x),
                float(msg.y),
                msg.z,
                msg.frame,
                True,
                src_sys,
                src_comp,
            )
        return cls(
            msg.command,
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.param5,
            msg.param6,
            msg.param7,
            MAV.MAV_FRAME_GLOBAL,
            False,
            src_sys,
            src_comp,
        )
