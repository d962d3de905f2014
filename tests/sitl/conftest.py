"""In-process harness for the autopilot/link tests: a Simulation driven step by step, no sockets.

Frames go through the real MAVLink 2 encoder and parser both ways, so a test sees exactly the
bytes a client would.
"""

from __future__ import annotations

import math
import os
import socket
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.runner import Simulation
from sitl_stub.scenario import parse_scenario

MAV = mavlink2


def hale_vehicle(profile: str, **over: Any) -> dict[str, Any]:
    """ArduPlane SITL's plane as measured (docs/design.md): 22 m/s, roll limit 65 deg, eff. 0.75."""
    v: dict[str, Any] = {
        "profile": profile,
        "model": "hale",
        "airspeed_m_s": 22.0,
        "roll_limit_deg": 65.0,
        "turn_efficiency": 0.75,
        "mode": "GUIDED" if profile == "ardupilot" else "HOLD",
    }
    v.update(over)
    return v


def scenario_dict(
    *vehicles: dict[str, Any], duration_s: float = 600.0, **top: Any
) -> dict[str, Any]:
    data: dict[str, Any] = {"name": "test", "duration_s": duration_s, "seed": 3}
    data["vehicles"] = list(vehicles)
    data.update(top)
    return data


class Harness:
    """A Simulation plus a GCS-like client (sysid 255, compid 190) that records what it gets."""

    def __init__(self, data: dict[str, Any], client_sys: int = 255, client_comp: int = 190) -> None:
        self.sim = Simulation(parse_scenario(data))
        self.enc = MAV.MAVLink(None, srcSystem=client_sys, srcComponent=client_comp)
        self.parser = MAV.MAVLink(None)
        self.parser.robust_parsing = True
        self.received: list[tuple[float, Any]] = []

    @property
    def t_s(self) -> float:
        return self.sim.t_s

    def send(self, msg: Any, sysid: int = 1) -> None:
        self.sim.deliver(sysid, msg.pack(self.enc))

    def send_raw(self, data: bytes, sysid: int = 1) -> None:
        self.sim.deliver(sysid, data)

    def run(self, seconds: float, sysid: int = 1, decode: bool = True) -> list[tuple[float, Any]]:
        out: list[tuple[float, Any]] = []
        for _ in range(round(seconds / self.sim.dt_s)):
            frames = self.sim.step()
            if decode:
                for frame in frames.get(sysid, ()):
                    for msg in self.parser.parse_buffer(frame) or []:
                        out.append((self.sim.t_s, msg))
        self.received.extend(out)
        return out

    def messages(self, kind: str, since_s: float = -1.0) -> list[Any]:
        return [m for t, m in self.received if m.get_type() == kind and t >= since_s]

    def acks(self, command: int) -> list[int]:
        return [m.result for m in self.messages("COMMAND_ACK") if m.command == command]

    def truth(self, sysid: int = 1) -> Any:
        return self.sim.vehicle(sysid).truth

    def autopilot(self, sysid: int = 1) -> Any:
        return self.sim.vehicle(sysid).autopilot

    def heartbeat(self) -> Any:
        return self.messages("HEARTBEAT")[-1]

    def command_long(self, command: int, *params: float, target: int = 1) -> Any:
        p = [*params, *([0.0] * (7 - len(params)))]
        return MAV.MAVLink_command_long_message(target, 1, command, 0, *p)

    def command_int(
        self,
        command: int,
        p: tuple[float, float, float, float],
        lat_deg: float,
        lon_deg: float,
        alt_m: float = 100.0,
        frame: int = MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        target: int = 1,
    ) -> Any:
        return MAV.MAVLink_command_int_message(
            target, 1, frame, command, 0, 0, *p, round(lat_deg * 1e7), round(lon_deg * 1e7), alt_m
        )

    def geodetic(self, e_m: float, n_m: float, u_m: float = 100.0) -> tuple[float, float, float]:
        return self.sim.frame.to_geodetic(e_m, n_m, u_m)


def radii_about(points_en: np.ndarray, centre_en: tuple[float, float]) -> np.ndarray:
    return np.hypot(points_en[:, 0] - centre_en[0], points_en[:, 1] - centre_en[1])


def track(h: Harness, seconds: float, every: int = 5, sysid: int = 1) -> np.ndarray:
    """Run ``seconds`` and return the true (e, n) every ``every`` steps (no decoding)."""
    pts = []
    for i in range(round(seconds / h.sim.dt_s)):
        h.sim.step()
        if i % every == 0:
            p = h.truth(sysid).pos_enu_m
            pts.append((float(p[0]), float(p[1])))
    return np.array(pts)


def angular_momentum_sign(points_en: np.ndarray, centre_en: tuple[float, float]) -> float:
    """> 0 when the path goes round the centre counter-clockwise."""
    d = points_en - np.array(centre_en)
    v = np.diff(points_en, axis=0)
    return float(np.sign(np.mean(d[:-1, 0] * v[:, 1] - d[:-1, 1] * v[:, 0])))


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def mavlink20_env() -> Iterator[None]:
    from pymavlink import mavutil

    old = os.environ.get("MAVLINK20")
    old_dialect = mavutil.current_dialect
    os.environ["MAVLINK20"] = "1"
    yield
    if old is None:
        os.environ.pop("MAVLINK20", None)
    else:
        os.environ["MAVLINK20"] = old
    mavutil.set_dialect(old_dialect)  # other tests in this worker get mavutil as they left it


def wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


__all__ = ["MAV", "Harness", "hale_vehicle", "math", "scenario_dict", "track", "wrap_deg"]
