"""systemd's notify protocol (sd_notify(3)): a few datagrams on ``$NOTIFY_SOCKET``, no dependency.

``READY=1`` once the daemon is useful, ``WATCHDOG=1`` from the main loop at half of
``WatchdogSec`` (systemd restarts a unit whose pings stop), ``STOPPING=1`` on shutdown and
``STATUS=...`` for ``systemctl status``. A ``NOTIFY_SOCKET`` starting with ``@`` names a socket
in Linux's abstract namespace. Without ``NOTIFY_SOCKET`` (not run by systemd) every call is a no-op.
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Mapping

_log = logging.getLogger(__name__)


def _watchdog_interval_s(environ: Mapping[str, str], pid: int) -> float | None:
    """Half of ``WATCHDOG_USEC`` (s) if the watchdog is for ``pid`` (sd_watchdog_enabled(3))."""
    usec = environ.get("WATCHDOG_USEC")
    if not usec:
        return None
    watchdog_pid = environ.get("WATCHDOG_PID")
    if watchdog_pid:
        try:
            if int(watchdog_pid) != pid:
                return None
        except ValueError:
            _log.warning("ignoring WATCHDOG_PID=%r: not an integer", watchdog_pid)
            return None
    try:
        value = int(usec)
    except ValueError:
        _log.warning("ignoring WATCHDOG_USEC=%r: not an integer", usec)
        return None
    if value <= 0:
        return None
    return value / 2e6


class SystemdNotifier:
    """Send sd_notify messages; never raises on a failed send (logs the first failure once)."""

    def __init__(
        self, address: str | bytes | None, watchdog_interval_s: float | None = None
    ) -> None:
        self._address = address
        self.watchdog_interval_s = watchdog_interval_s
        self._sock: socket.socket | None = None
        self._failed_once = False

    @classmethod
    def from_environ(cls, environ: Mapping[str, str]) -> SystemdNotifier:
        """A notifier for ``environ`` (``os.environ``); a no-op one when NOTIFY_SOCKET is unset."""
        raw = environ.get("NOTIFY_SOCKET", "")
        address: str | bytes | None
        if not raw:
            address = None
        elif raw.startswith("@"):
            # Abstract namespace: the kernel wants a leading NUL byte instead of '@'.
            address = b"\0" + raw[1:].encode()
        else:
            address = raw
        interval = _watchdog_interval_s(environ, os.getpid()) if address is not None else None
        return cls(address, interval)

    @property
    def enabled(self) -> bool:
        """True when there is a socket to talk to."""
        return self._address is not None

    def ready(self, status: str = "") -> None:
        """``READY=1`` (with an optional ``STATUS=``): systemd considers the unit started."""
        self._send("READY=1" + (f"\nSTATUS={status}" if status else ""))

    def watchdog(self) -> None:
        """``WATCHDOG=1``: the main loop is alive."""
        self._send("WATCHDOG=1")

    def stopping(self) -> None:
        """``STOPPING=1``: shutting down on purpose."""
        self._send("STOPPING=1")

    def status(self, text: str) -> None:
        """``STATUS=text``: one line shown by ``systemctl status``."""
        self._send("STATUS=" + text.replace("\n", " "))

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def _send(self, message: str) -> None:
        if self._address is None:
            return
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._sock.sendto(message.encode(), self._address)
        except OSError as exc:
            if not self._failed_once:
                self._failed_once = True
                _log.warning(
                    "sd_notify to %r failed (%s); further failures not logged", self._address, exc
                )
