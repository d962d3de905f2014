"""SystemdNotifier against fake NOTIFY_SOCKETs (a path socket and an abstract '@' one)."""

from __future__ import annotations

import logging
import os
import socket
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from companion.app.sdnotify import SystemdNotifier


def _recv_all(sock: socket.socket) -> list[str]:
    out = []
    sock.setblocking(False)
    while True:
        try:
            out.append(sock.recv(4096).decode())
        except BlockingIOError:
            return out


@pytest.fixture
def path_socket(tmp_path: Path) -> Iterator[tuple[socket.socket, str]]:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    path = str(tmp_path / "notify")
    sock.bind(path)
    yield sock, path
    sock.close()


@pytest.fixture
def abstract_socket() -> Iterator[tuple[socket.socket, str]]:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    name = f"companion-test-{uuid.uuid4().hex}"
    sock.bind(b"\0" + name.encode())
    yield sock, "@" + name
    sock.close()


@pytest.mark.parametrize("which", ["path_socket", "abstract_socket"])
def test_messages_arrive_in_order(which: str, request: pytest.FixtureRequest) -> None:
    sock, address = request.getfixturevalue(which)
    n = SystemdNotifier.from_environ({"NOTIFY_SOCKET": address})
    assert n.enabled
    n.ready(status="tracking target 2")
    n.watchdog()
    n.status("holding\nat last estimate")
    n.stopping()
    n.close()
    assert _recv_all(sock) == [
        "READY=1\nSTATUS=tracking target 2",
        "WATCHDOG=1",
        "STATUS=holding at last estimate",
        "STOPPING=1",
    ]


def test_without_notify_socket_everything_is_a_noop() -> None:
    n = SystemdNotifier.from_environ({"WATCHDOG_USEC": "2000000"})
    assert not n.enabled
    assert n.watchdog_interval_s is None  # no socket: no one to ping
    n.ready()
    n.watchdog()
    n.stopping()
    n.status("x")


def test_watchdog_interval_is_half_of_watchdog_usec(path_socket: tuple[socket.socket, str]) -> None:
    _, address = path_socket
    env = {"NOTIFY_SOCKET": address, "WATCHDOG_USEC": "3000000"}
    assert SystemdNotifier.from_environ(env).watchdog_interval_s == pytest.approx(1.5)
    own = dict(env, WATCHDOG_PID=str(os.getpid()))
    assert SystemdNotifier.from_environ(own).watchdog_interval_s == pytest.approx(1.5)
    other = dict(env, WATCHDOG_PID=str(os.getpid() + 1))
    assert SystemdNotifier.from_environ(other).watchdog_interval_s is None
    assert SystemdNotifier.from_environ({"NOTIFY_SOCKET": address}).watchdog_interval_s is None
    bad = dict(env, WATCHDOG_USEC="soon")
    assert SystemdNotifier.from_environ(bad).watchdog_interval_s is None


def test_send_failure_never_raises_and_logs_once(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    n = SystemdNotifier.from_environ({"NOTIFY_SOCKET": str(tmp_path / "nobody-listens")})
    with caplog.at_level(logging.WARNING, logger="companion.app.sdnotify"):
        n.ready()
        n.watchdog()
        n.watchdog()
    failures = [r for r in caplog.records if "sd_notify" in r.getMessage()]
    assert len(failures) == 1
