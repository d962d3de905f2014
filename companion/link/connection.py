"""One pymavlink connection, MAVLink 2 from the first byte (docs/design.md "Identity on the link").

pymavlink speaks MAVLink 1 until it hears MAVLink 2 unless ``MAVLINK20`` is in the environment
when the dialect is loaded, and its default source ids (255, 0) impersonate a ground station;
both are set here explicitly. Every packet sent or received is handed to ``on_packet`` (raw
bytes, sent flag) so the daemon can write the tlog. A connection that fails (a serial device
unplugged, a TCP peer gone) is reopened by :meth:`reopen`; UDP just keeps listening.

Listening on UDP (``udpin:``), pymavlink sends every frame to every address that ever sent it
one (``mavudp.write``): a flood or a spoofer on the port would get our setpoints too. Once the
autopilot is pinned (:meth:`pin_peer`) frames go only to the addresses its own frames came from.

With a :class:`~companion.link.signing.SignatureGuard` every frame sent is signed and only
verified frames (and RADIO_STATUS / RADIO) come out of :meth:`recv_all`; the guard is installed
again on every reopened pymavlink object, so its timestamp and stream table carry over.
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import contextlib
import logging
import time
from collections.abc import Callable
from typing import Any

from pymavlink import mavutil

from companion.link.datagrams import DatagramReader
from companion.link.guard import check_outgoing
from companion.link.signing import SignatureGuard

_log = logging.getLogger(__name__)

PacketHook = Callable[[bytes, bool], None]
MAVLINK2_MAGIC = 0xFD
RETRY_S = 1.0  # between reopen attempts of a failed transport
MAX_REMEMBERED_SOURCES = 64  # udpin: the (sysid, compid) -> address map before pinning


def _no_bookkeeping(msg: Any) -> None:
    """Instead of ``mavfile.post_message``, which files every message in per-sysid tables (the
    last of each type, sequence loss, parameters, flight mode) that nothing here reads: that
    took about 5 % of the daemon's CPU at 50 Hz, and a flood of forged ids grew its tables."""


def _read_through_recv_all(n: int | None = None) -> bytes:
    """In place of ``mavudp.recv``, which makes every sender of a udpin link a destination and
    skips the filter: a UDP link is read only through :meth:`MavConnection.recv_all`."""
    raise RuntimeError("a UDP link is read through MavConnection.recv_all")


class MavConnection:
    """A non-blocking pymavlink connection with our identity (sysid, compid 191)."""

    def __init__(
        self,
        connstr: str,
        *,
        source_system: int,
        source_component: int = 191,
        on_packet: PacketHook | None = None,
        name: str = "autopilot",
        signing: SignatureGuard | None = None,
        profile: str | None = None,
        style: str | None = None,
        read_ids: frozenset[int] | None = None,
    ) -> None:
        if not connstr:
            raise ValueError(f"connstr must be a pymavlink connection string, got {connstr!r}")
        self.connstr = connstr
        self.name = name
        # What the allow-list admits (``guard.allowed_types``); None: the union over profiles.
        self.profile, self.style = profile, style
        self.source_system = source_system
        self.source_component = source_component
        self.on_packet = on_packet
        self.signing = signing
        # UDP: the message ids decoded; other frames are dropped unparsed (link/prefilter.py)
        self.read_ids = read_ids
        self.unread = 0  # frames so dropped
        self._reader = DatagramReader(read_ids, self._dropped)  # for a UDP link
        self.drained = True  # the last recv_all left nothing waiting (a budget cut it: False)
        self.conn: Any = None
        self._broken = False
        self._last_open_mono = -float("inf")
        self.failures = 0
        self.sent = 0
        self.received = 0
        self.peer: tuple[int, int] | None = None  # (sysid, compid) whose addresses we send to
        self._last_addr: dict[tuple[int, int], Any] = {}  # udpin: (sysid, compid) -> address
        try:
            self.open()
        except Exception as exc:  # the peer or device is not there yet: keep trying
            self._failed(exc)

    def open(self) -> None:
        """Open (or reopen) the pymavlink connection in MAVLink 2; raises if it cannot."""
        os.environ["MAVLINK20"] = "1"
        kwargs: dict[str, Any] = {
            "source_system": self.source_system,
            "source_component": self.source_component,
            "dialect": "ardupilotmega",
            # One connection attempt, no sleeping inside pymavlink: the loop retries itself so
            # it stays responsive (heartbeat, watchdog, signals) while a peer is away.
            "autoreconnect": True,
            "retries": 0,
        }
        self._last_open_mono = time.monotonic()
        conn = mavutil.mavlink_connection(self.connstr, **kwargs)
        if float(conn.WIRE_PROTOCOL_VERSION) < 2.0:
            raise RuntimeError(f"{self.connstr}: pymavlink did not load the MAVLink 2 dialect")
        conn.mav.robust_parsing = True
        conn.post_message = _no_bookkeeping
        if isinstance(conn, mavutil.mavudp):
            conn.recv = _read_through_recv_all
        if self.signing is not None:
            self.signing.install(conn)
        self.conn = conn
        if self._broken:
            _log.warning("%s link %s reopened", self.name, self.connstr)
        self._broken = False

    def reopen(self) -> None:
        """Close and open again after a failure (serial unplugged, TCP reset)."""
        self.close()
        self.open()

    def _dropped(self, raw: bytes) -> None:
        self.unread += 1
        if self.on_packet is not None:
            self.on_packet(raw, False)

    def _learn_address(self, msg: Any, addr: Any) -> None:
        """udpin: a frame from the peer (from anyone before it is pinned) makes its datagram's
        source a destination."""
        conn = self.conn
        if addr is None or conn is None or not getattr(conn, "udp_server", False):
            return
        src = (int(msg.get_srcSystem()), int(msg.get_srcComponent()))
        if self.peer is not None and src != self.peer:
            return
        self._last_addr.pop(src, None)
        self._last_addr[src] = addr
        while len(self._last_addr) > MAX_REMEMBERED_SOURCES:  # a flood of forged ids
            del self._last_addr[next(iter(self._last_addr))]
        conn.clients.add(addr)
        conn.clients_last_alive[addr] = time.time()

    def pin_peer(self, sysid: int, compid: int) -> None:
        """From now on send only to the addresses frames of (sysid, compid) come from (udpin)."""
        self.peer = (sysid, compid)
        conn = self.conn
        if conn is not None and getattr(conn, "udp_server", False):
            addr = self._last_addr.get(self.peer)
            conn.clients = {addr} if addr is not None else set()

    def set_source_system(self, sysid: int) -> None:
        """Take the vehicle's system id once the autopilot is latched."""
        self.source_system = sysid
        if self.conn is not None:
            self.conn.mav.srcSystem = sysid
            self.conn.source_system = sysid

    def fileno(self) -> int | None:
        if self.conn is None:
            return None
        port = getattr(self.conn, "port", None)
        fd = getattr(self.conn, "fd", None)
        if port is None and hasattr(self.conn, "port"):
            return None  # a TCP connection between attempts
        return fd if isinstance(fd, int) and fd >= 0 else None

    def _retry_open(self) -> None:
        if time.monotonic() - self._last_open_mono < RETRY_S:
            return
        try:
            self.open()
        except Exception as exc:  # pymavlink raises OSError, ValueError, serial errors
            _log.debug("%s link %s: reopen failed: %s", self.name, self.connstr, exc)

    def recv_all(self, limit: int = 1000) -> list[Any]:
        """Every message waiting now, up to about ``limit`` (never blocks); BAD_DATA is
        dropped. UDP is read a datagram at a time (``DatagramReader``), the rest through
        pymavlink's ``recv_msg``. ``drained``: nothing was left to read."""
        out: list[Any] = []
        self.drained = True
        if self.conn is None:
            self._retry_open()
            if self.conn is None:
                return out
        if isinstance(self.conn, mavutil.mavudp):
            reader = self._reader
            try:
                reader.read(self.conn, limit, lambda msg, addr: self._take(msg, addr, out))
            except Exception as exc:  # a parser or tlog failure: as a transport failure
                reader.failure = exc
            self.drained = reader.drained or reader.failure is not None
            if reader.failure is not None:
                self._failed(reader.failure)
            return out
        self.drained = False
        for _ in range(limit):
            try:
                msg = self.conn.recv_msg()
            except Exception as exc:  # any transport failure: drop it and retry
                self._failed(exc)
                self.drained = True
                break
            if msg is None:
                self.drained = True
                break
            self._take(msg, None, out)
        return out

    def _take(self, msg: Any, addr: Any, out: list[Any]) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":  # a refused signature arrives as BAD_DATA too
            return
        if self.signing is not None and kind.startswith("UNKNOWN_"):
            # pymavlink returns an id outside the dialect before checking its signature.
            self.signing.counts["unknown_unverified"] += 1
            return
        self.received += 1
        self._learn_address(msg, addr)
        if self.on_packet is not None:
            buf = msg.get_msgbuf()
            if buf:
                self.on_packet(bytes(buf), False)
        out.append(msg)

    def send(self, msg: Any) -> bytes:
        """Pack with our ids, write, hand the bytes to ``on_packet``; return the bytes.

        Refuses (:class:`~companion.link.guard.ForbiddenMessage`) arming, mode and parameter
        messages.
        """
        check_outgoing(msg, self.profile, self.style)
        if self.conn is None:
            return b""
        try:
            self.conn.mav.send(msg)
        except Exception as exc:  # any transport failure: drop it and retry
            self._failed(exc)
            return b""
        buf = bytes(msg.get_msgbuf())
        self.sent += 1
        if self.on_packet is not None:
            self.on_packet(buf, True)
        return buf

    def _failed(self, exc: Exception) -> None:
        """The transport broke: close it; :meth:`recv_all` reopens it every ``RETRY_S``."""
        self.failures += 1
        if not self._broken:
            _log.warning("%s link %s failed: %s; retrying", self.name, self.connstr, exc)
        self._broken = True
        self.close()

    def close(self) -> None:
        if self.signing is not None:
            self.signing.detach()
        if self.conn is not None:
            with contextlib.suppress(Exception):  # pymavlink's close can raise on a dead port
                self.conn.close()
            self.conn = None
