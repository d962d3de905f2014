"""The real daemon against a fake NOTIFY_SOCKET and a tiny fake autopilot on 127.0.0.1.

READY=1 only after the autopilot's first HEARTBEAT; WATCHDOG=1 while the loop runs; no pings
while the loop is stalled (SIGSTOP of the process; a blocked control step in-process, where the
other threads keep running); STOPPING=1 on SIGTERM / stop.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav2

from companion.app.sdnotify import SystemdNotifier

pytestmark = pytest.mark.e2e
ORIGIN = (47.0, 8.0, 500.0)
DEADLINE_S = 30.0  # generous bound on every wait; the tests normally pass in a few seconds


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _port_bound(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return True
        return False


class FakeAutopilot(threading.Thread):
    """ArduPlane in LOITER, disarmed: HEARTBEAT at 2 Hz, position and attitude at 20 Hz."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        self.addr = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.enc = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
        self.halt = threading.Event()
        self.first_heartbeat_mono: float | None = None

    def run(self) -> None:
        t0 = time.monotonic()
        i = 0
        while not self.halt.is_set():
            t_ms = 100_000 + int((time.monotonic() - t0) * 1000)
            msgs = [
                self.enc.global_position_int_encode(
                    t_ms, 470000000, 80000000, 600000, 100000, 2000, 0, 0, 9000
                ),
                self.enc.attitude_encode(t_ms, 0.0, 0.0, 1.5708, 0.0, 0.0, 0.0),
            ]
            if i % 10 == 0:
                msgs.append(
                    self.enc.heartbeat_encode(
                        mav2.MAV_TYPE_FIXED_WING,
                        mav2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                        mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                        12,  # LOITER
                        mav2.MAV_STATE_ACTIVE,
                    )
                )
                if self.first_heartbeat_mono is None:
                    self.first_heartbeat_mono = time.monotonic()
            for m in msgs:
                self.sock.sendto(m.pack(self.enc), self.addr)
            i += 1
            self.halt.wait(0.05)
        self.sock.close()


class NotifySocket:
    """A bound AF_UNIX datagram socket standing in for systemd; messages stamped on arrival."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(path)
        self.received: list[tuple[float, str]] = []

    def pump(self, duration_s: float) -> list[tuple[float, str]]:
        """Collect for ``duration_s``; returns what arrived in that window."""
        end = time.monotonic() + duration_s
        new: list[tuple[float, str]] = []
        while (left := end - time.monotonic()) > 0:
            self.sock.settimeout(left)
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                break
            new.append((time.monotonic(), data.decode()))
        self.received.extend(new)
        return new

    def wait_for(self, text: str, timeout_s: float = DEADLINE_S) -> float:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for t, msg in self.pump(0.1):
                if text in msg.split("\n"):
                    return t
        raise AssertionError(f"no {text!r} within {timeout_s} s; got {self.received[-5:]!r}")

    def close(self) -> None:
        self.sock.close()


def _config_yaml(path: Path, port: int) -> Path:
    path.write_text(
        f"link:\n  autopilot: 'udpin:127.0.0.1:{port}'\n  autopilot_sysid: 1\n"
        f"origin:\n  lat_deg: {ORIGIN[0]}\n  lon_deg: {ORIGIN[1]}\n  alt_m: {ORIGIN[2]}\n"
        "output:\n  rate_hz: 10\n"
    )
    return path


@pytest.fixture
def notify(tmp_path: Path) -> Iterator[NotifySocket]:
    n = NotifySocket(str(tmp_path / "notify"))
    yield n
    n.close()


def _count(msgs: list[tuple[float, str]], text: str) -> int:
    return sum(text in m.split("\n") for _, m in msgs)


def test_subprocess_ready_after_heartbeat_watchdog_stall_and_stopping(
    tmp_path: Path, notify: NotifySocket
) -> None:
    port = _free_udp_port()
    cfg = _config_yaml(tmp_path / "companion.yaml", port)
    env = dict(os.environ, NOTIFY_SOCKET=notify.path, WATCHDOG_USEC="600000")
    env.pop("WATCHDOG_PID", None)
    code = "import sys; from companion.app.cli import main; sys.exit(main(sys.argv[1:]))"
    log = open(tmp_path / "daemon.log", "w")  # noqa: SIM115
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "run", "--config", str(cfg)],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    ap = FakeAutopilot(port)
    try:
        end = time.monotonic() + DEADLINE_S
        while not _port_bound(port):
            assert proc.poll() is None, (tmp_path / "daemon.log").read_text()
            assert time.monotonic() < end, "daemon never bound its port"
            time.sleep(0.05)
        # No autopilot yet: the daemon must not claim to be ready.
        assert _count(notify.pump(1.0), "READY=1") == 0
        ap.start()
        t_ready = notify.wait_for("READY=1")
        assert ap.first_heartbeat_mono is not None and t_ready >= ap.first_heartbeat_mono
        # The loop pings at WATCHDOG_USEC / 2 = 0.3 s.
        assert _count(notify.pump(1.5), "WATCHDOG=1") >= 2
        # Stall the whole process: the pings stop ...
        proc.send_signal(signal.SIGSTOP)
        notify.pump(0.2)  # anything already in flight
        assert _count(notify.pump(1.5), "WATCHDOG=1") == 0
        # ... and come back when it runs again.
        proc.send_signal(signal.SIGCONT)
        notify.wait_for("WATCHDOG=1", timeout_s=10.0)
        proc.send_signal(signal.SIGTERM)
        notify.wait_for("STOPPING=1")
        assert proc.wait(timeout=DEADLINE_S) == 0
    finally:
        ap.halt.set()
        if proc.poll() is None:
            proc.send_signal(signal.SIGCONT)
            proc.kill()
            proc.wait()
        log.close()


class _StallableCore:
    """Delegates to the real core; ``step`` blocks while ``stall`` is set (loop stuck in a step)."""

    def __init__(self, inner: Any, stall: threading.Event, release: threading.Event) -> None:
        self._inner = inner
        self.stall, self.release = stall, release
        self.blocked = threading.Event()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)

    def step(self, t_s: float, *, log_row: bool = True) -> Any:
        if self.stall.is_set():
            self.blocked.set()
            self.release.wait(DEADLINE_S)
        return self._inner.step(t_s, log_row=log_row)


def test_in_process_blocked_step_stops_watchdog_pings(tmp_path: Path, notify: NotifySocket) -> None:
    from companion.app.daemon import run
    from companion.config import load_config
    from companion.core import CompanionCore

    port = _free_udp_port()
    config = load_config(_config_yaml(tmp_path / "companion.yaml", port))
    stall, release, stop = threading.Event(), threading.Event(), threading.Event()
    cores: list[_StallableCore] = []

    def factory(cfg: Any) -> Any:
        cores.append(_StallableCore(CompanionCore(cfg), stall, release))
        return cores[-1]

    notifier = SystemdNotifier(notify.path, watchdog_interval_s=0.2)
    result: list[int] = []

    def runner() -> None:
        result.append(run(config, stop_event=stop, notifier=notifier, core_factory=factory))

    thread = threading.Thread(target=runner, daemon=True)
    thread.start()
    ap = FakeAutopilot(port)
    try:
        end = time.monotonic() + DEADLINE_S
        while not _port_bound(port):
            assert thread.is_alive() and time.monotonic() < end
            time.sleep(0.05)
        ap.start()
        notify.wait_for("READY=1")
        assert _count(notify.pump(1.0), "WATCHDOG=1") >= 2
        stall.set()
        assert cores[0].blocked.wait(DEADLINE_S), "the loop never took a step"
        notify.pump(0.1)
        # This process (the fake autopilot, this test) keeps running; only the loop is stuck.
        assert _count(notify.pump(1.2), "WATCHDOG=1") == 0
        assert thread.is_alive()
        stall.clear()
        release.set()
        notify.wait_for("WATCHDOG=1", timeout_s=10.0)
        stop.set()
        notify.wait_for("STOPPING=1")
        thread.join(DEADLINE_S)
        assert result == [0]
    finally:
        release.set()
        stop.set()
        ap.halt.set()
        notifier.close()
        thread.join(DEADLINE_S)
