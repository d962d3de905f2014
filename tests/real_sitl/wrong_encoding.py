"""Test-only: `companion run` with a deliberately wrong setpoint encoding (issue 13).

``python -m tests.real_sitl.wrong_encoding KIND run --config ...`` patches the link layer's
encoder, then runs the normal CLI entry point. The switch lives here, never in companion/:

- ``arduplane-0x47``: the old SET_ATTITUDE_TARGET, type_mask 0x47 with the current heading as
  the yaw in q. handle_set_attitude_target then forces roll, pitch AND yaw; the forced yaw is a
  rudder deflection (calc_nav_yaw_coordinated), so the plane banks and flies straight away
  (docs/design.md "How the autopilots take commands").
- ``px4-rates``: body rates (type_mask 0x80) with the encoder's fixed thrust instead of the path
  setpoint: PX4's rate controller flies them and TECS is bypassed, so it slows and sinks (the
  connection's allow-list is widened to the rates style's for it).
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np

from companion.app.cli import main
from companion.config import GRAVITY_M_S2
from companion.core_types import PathSetpoint, RateSetpoint, VehicleSample
from companion.geometry.frames import euler_ned_to_quat, heading_to_yaw_ned
from companion.link import encode

OLD_ARDUPLANE_MASK = 0x47  # ignore body rates and thrust only: attitude (roll, pitch, yaw) forced


def _arduplane_0x47(
    self: encode.SetpointEncoder, sp: RateSetpoint, time_boot_ms: int, vehicle: VehicleSample | None
) -> Any:
    v = vehicle.airspeed_m_s if vehicle else self.airspeed_m_s
    roll = -math.atan(v * sp.turn_rate_rad_s / (self.turn_efficiency * GRAVITY_M_S2))
    roll = max(-self.roll_limit_rad, min(self.roll_limit_rad, roll))
    yaw = heading_to_yaw_ned(vehicle.heading_rad) if vehicle else 0.0
    q = euler_ned_to_quat(roll, 0.0, yaw)
    return encode.mav2.MAVLink_set_attitude_target_message(
        time_boot_ms, self.target_system, self.target_component, OLD_ARDUPLANE_MASK,
        [float(c) for c in q], 0.0, 0.0, 0.0, 0.0,
    )  # fmt: skip


_rates = encode.SetpointEncoder._rates


def _px4_rates(self: encode.SetpointEncoder, sp: PathSetpoint, time_boot_ms: int) -> Any:
    """The path's turn (v x a / |v|^2, > 0 left) as body rates with the fixed thrust."""
    v, a = np.asarray(sp.vel_enu_m_s), np.asarray(sp.accel_enu_m_s2)
    speed2 = float(v[0] ** 2 + v[1] ** 2)
    w = float(v[0] * a[1] - v[1] * a[0]) / speed2 if speed2 > 1e-6 else 0.0
    return _rates(self, RateSetpoint(w), time_boot_ms, None)


PATCHES = {
    "arduplane-0x47": ("_rates", _arduplane_0x47),
    "px4-rates": ("_path", _px4_rates),
}


def _allow_px4_rates() -> None:
    """The connection's allow-list is the configured style's (path): the wrong encoding's
    SET_ATTITUDE_TARGET is the rates style's, let through here only."""
    from companion.link import connection, guard

    def check(msg: Any, profile: str | None = None, style: str | None = None) -> None:
        guard.check_outgoing(msg, profile, "rates" if style == "path" else style)

    connection.check_outgoing = check


if __name__ == "__main__":
    kind = sys.argv.pop(1)
    name, fn = PATCHES[kind]
    setattr(encode.SetpointEncoder, name, fn)
    if kind == "px4-rates":
        _allow_px4_rates()
    sys.exit(main())
