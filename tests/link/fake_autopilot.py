"""A tiny ArduPlane/PX4 stand-in over UDP loopback for the daemon-loop tests (no simulator)."""

from __future__ import annotations

import select
import socket
import time
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.geometry.geodesy import LocalFrame

ORIGIN = LocalFrame(47.0, 8.0, 500.0)


class FakeAutopilot:
    """Binds 127.0.0.1:0, answers whoever talks to it, streams what an autopilot streams."""

    def __init__(self, sysid: int = 1, custom_mode: int = 15, armed: bool = True) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.enc = mav2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.target_enc = mav2.MAVLink(None, srcSystem=2, srcComponent=1)
        self.parser = mav2.MAVLink(None)
        self.peer: tuple[str, int] | None = None
        self.custom_mode = custom_mode
        self.armed = armed
        self.t0 = time.monotonic()
        self.boot_offset_ms = 100_000
        self.received: list[Any] = []
        self.raw_first: bytes | None = None
        self.heartbeats_on = True

    def close(self) -> None:
        self.sock.close()

    def time_boot_ms(self) -> int:
        return self.boot_offset_ms + int((time.monotonic() - self.t0) * 1000)

    def pump_in(self) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except BlockingIOError:
                return
            self.peer = addr
            if self.raw_first is None:
                self.raw_first = data
            self.received.extend(self.parser.parse_buffer(data) or [])

    def send(self, msg: Any, enc: Any = None) -> None:
        if self.peer is not None:
            self.sock.sendto(msg.pack(enc or self.enc), self.peer)

    def fly(
        self,
        duration_s: float,
        rate_hz: float = 50.0,
        heartbeat_every: int = 25,
        *,
        steady: bool = False,
    ) -> None:
        """Stream position/attitude (and heartbeats, target) for ``duration_s`` of real time;
        a tick every 1 / ``rate_hz`` at most, sooner when the daemon sends, unless ``steady``
        (then at ``rate_hz``, as an autopilot's stream)."""
        end = time.monotonic() + duration_s
        k = 0
        while time.monotonic() < end:
            if steady:
                time.sleep(1.0 / rate_hz)
            else:
                select.select([self.sock], [], [], 1.0 / rate_hz)
            self.pump_in()
            t_ms = self.time_boot_ms()
            if self.heartbeats_on and k % heartbeat_every == 0:
                base = (128 if self.armed else 0) | 1
                self.send(mav2.MAVLink_heartbeat_message(1, 3, base, self.custom_mode, 4, 3))
            pos = np.array([20.0 * t_ms / 1000.0 % 500, 100.0, 150.0])
            lat, lon, alt = ORIGIN.to_geodetic(pos)
            self.send(mav2.MAVLink_attitude_message(t_ms, 0.0, 0.0, 1.5708, 0, 0, 0))
            self.send(mav2.MAVLink_vfr_hud_message(20.0, 20.0, 90, 50, 150.0, 0.0))
            self.send(
                mav2.MAVLink_global_position_int_message(
                    t_ms,
                    round(lat * 1e7),
                    round(lon * 1e7),
                    round(alt * 1e3),
                    150000,
                    0,
                    2000,
                    0,
                    9000,
                )
            )
            if k % 5 == 0:
                tlat, tlon, talt = ORIGIN.to_geodetic(np.array([300.0, 300.0, 0.0]))
                self.send(
                    mav2.MAVLink_global_position_int_message(
                        0,
                        round(tlat * 1e7),
                        round(tlon * 1e7),
                        round(talt * 1e3),
                        0,
                        0,
                        0,
                        0,
                        0,
                    ),
                    self.target_enc,
                )
            k += 1

    def wait_for_peer(self, timeout_s: float = 5.0) -> None:
        end = time.monotonic() + timeout_s
        while self.peer is None and time.monotonic() < end:
            select.select([self.sock], [], [], 0.05)
            self.pump_in()
        assert self.peer is not None, "the daemon never spoke"
