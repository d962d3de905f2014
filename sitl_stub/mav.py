"""MAVLink 2 endpoints of the simulator: UDP server, UDP clients, TCP server (no companion code).

Endpoint strings follow MAVProxy / ArduPilot SITL:

- ``udpin:HOST:PORT``  listen; reply to the address that last sent to us (ArduPilot SITL's
  default ``udp`` serial port behaves this way).
- ``udpout:HOST:PORT`` push to HOST:PORT from an ephemeral port and take commands coming back
  (MAVProxy's ``--out``, ArduPilot SITL's ``udpclient``).
- ``udp:HOST:PORT``    ``udpin`` as a master, ``udpout`` as an ``--out`` (the two tools' defaults).
- ``tcpin:HOST:PORT`` / ``tcp:HOST:PORT`` listen for TCP clients (ArduPilot SITL's port 5760).

Everything is non-blocking; :func:`wait_readable` is the only call that may sleep.
"""

from __future__ import annotations

import contextlib
import errno
import select
import socket
from dataclasses import dataclass, field
from typing import Any, Literal

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

MAV = mavlink2
"""The MAVLink 2 ardupilotmega dialect (it includes common): enums and message classes."""

_MAX_DATAGRAM = 65535
# Per poll and endpoint: a flood of input must not starve the simulation loop.
_MAX_READS_PER_POLL = 512
# A TCP client that falls this far behind is dropped, like a dead GCS link.
_MAX_TCP_BACKLOG = 1 << 20
# Byte-stream parsers kept per link (one per sender address / TCP client).
_MAX_PARSERS = 64
_Role = Literal["master", "out"]


def _split_host_port(spec: str, rest: str) -> tuple[str, int]:
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host:
        raise ValueError(f"endpoint {spec!r}: expected KIND:HOST:PORT")
    try:
        port = int(port_text)
    except ValueError as exc:
        raise ValueError(f"endpoint {spec!r}: port {port_text!r} is not an integer") from exc
    if not 0 <= port <= 65535:
        raise ValueError(f"endpoint {spec!r}: port {port} out of range 0..65535")
    return host, port


class Endpoint:
    """One transport. ``send`` never raises on a missing peer; ``recv`` returns what is queued."""

    def sockets(self) -> list[socket.socket]:
        raise NotImplementedError

    def send(self, data: bytes) -> None:
        raise NotImplementedError

    def recv(self) -> list[tuple[bytes, object]]:
        """Pending chunks as (bytes, stream key); the key separates TCP clients' byte streams."""
        raise NotImplementedError

    def describe(self) -> str:
        raise NotImplementedError

    def close(self) -> None:
        for sock in self.sockets():
            sock.close()


class UdpIn(Endpoint):
    """Listen on HOST:PORT (0 = any free port); reply to the last sender, like ArduPilot SITL."""

    def __init__(self, host: str, port: int) -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self._sock.bind((host, port))
        self.host, self.port = self._sock.getsockname()[:2]
        self.peer: tuple[str, int] | None = None

    def sockets(self) -> list[socket.socket]:
        return [self._sock]

    def send(self, data: bytes) -> None:
        if self.peer is None:
            return
        # Peer gone or buffer full: a radio link would lose the packet too.
        with contextlib.suppress(OSError):
            self._sock.sendto(data, self.peer)

    def recv(self) -> list[tuple[bytes, object]]:
        chunks: list[tuple[bytes, object]] = []
        for _ in range(_MAX_READS_PER_POLL):
            try:
                data, addr = self._sock.recvfrom(_MAX_DATAGRAM)
            except OSError:  # BlockingIOError: nothing more queued
                break
            self.peer = (addr[0], addr[1])
            chunks.append((data, addr))
        return chunks

    def describe(self) -> str:
        return f"udpin:{self.host}:{self.port}"


class UdpOut(Endpoint):
    """Push to HOST:PORT from an ephemeral local port; accept datagrams coming back."""

    def __init__(self, host: str, port: int) -> None:
        if port == 0:
            raise ValueError(f"endpoint udpout:{host}:{port}: a client needs a real port")
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self._sock.bind(("127.0.0.1" if host.startswith("127.") else "0.0.0.0", 0))
        self.target = (socket.gethostbyname(host), port)

    def sockets(self) -> list[socket.socket]:
        return [self._sock]

    def send(self, data: bytes) -> None:
        # Nobody listening yet: keep streaming, like a telemetry radio.
        with contextlib.suppress(OSError):
            self._sock.sendto(data, self.target)

    def recv(self) -> list[tuple[bytes, object]]:
        chunks: list[tuple[bytes, object]] = []
        for _ in range(_MAX_READS_PER_POLL):
            try:
                data, addr = self._sock.recvfrom(_MAX_DATAGRAM)
            except OSError:  # nothing queued, or ICMP port unreachable on some kernels
                break
            chunks.append((data, addr))
        return chunks

    def describe(self) -> str:
        return f"udpout:{self.target[0]}:{self.target[1]}"


class TcpIn(Endpoint):
    """TCP server; every connected client gets the stream and may send commands."""

    def __init__(self, host: str, port: int) -> None:
        self._server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._server.setblocking(False)
        self._server.bind((host, port))
        self._server.listen(4)
        self.host, self.port = self._server.getsockname()[:2]
        self._clients: list[socket.socket] = []
        self._backlog: dict[socket.socket, bytes] = {}
        # Stream key per client: a new client never inherits a dropped one's parser state (the
        # OS reuses file descriptors, so fileno() is not a key).
        self._keys: dict[socket.socket, int] = {}
        self._next_key = 0

    def sockets(self) -> list[socket.socket]:
        return [self._server, *self._clients]

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self._server.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._clients.append(conn)
            self._keys[conn] = self._next_key
            self._next_key += 1

    def send(self, data: bytes) -> None:
        self._accept()
        for conn in list(self._clients):
            # Keep frames whole: what the socket does not take now waits in a bounded backlog.
            buf = self._backlog.pop(conn, b"") + data
            try:
                sent = conn.send(buf)
            except (BlockingIOError, InterruptedError):
                sent = 0
            except OSError:
                self._drop(conn)
                continue
            if sent < len(buf):
                if len(buf) - sent > _MAX_TCP_BACKLOG:
                    self._drop(conn)
                    continue
                self._backlog[conn] = buf[sent:]

    def _drop(self, conn: socket.socket) -> None:
        self._clients.remove(conn)
        self._backlog.pop(conn, None)
        self._keys.pop(conn, None)
        conn.close()

    def recv(self) -> list[tuple[bytes, object]]:
        self._accept()
        chunks: list[tuple[bytes, object]] = []
        for conn in list(self._clients):
            for _ in range(_MAX_READS_PER_POLL):
                try:
                    data = conn.recv(_MAX_DATAGRAM)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    self._drop(conn)
                    break
                if not data:
                    self._drop(conn)
                    break
                chunks.append((data, ("tcp", self._keys[conn])))
        return chunks

    def describe(self) -> str:
        return f"tcpin:{self.host}:{self.port}"


def open_endpoint(spec: str, role: _Role = "master") -> Endpoint:
    """Open the endpoint named by ``spec`` (see the module docstring); ValueError names it."""
    kind, sep, rest = spec.partition(":")
    if not sep:
        raise ValueError(f"endpoint {spec!r}: expected KIND:HOST:PORT")
    host, port = _split_host_port(spec, rest)
    kind = kind.lower()
    if kind == "udp":
        kind = "udpin" if role == "master" else "udpout"
    elif kind == "tcp":
        kind = "tcpin"
    try:
        if kind == "udpin":
            return UdpIn(host, port)
        if kind == "udpout":
            return UdpOut(host, port)
        if kind == "tcpin":
            return TcpIn(host, port)
    except OSError as exc:
        raise ValueError(f"endpoint {spec!r}: {exc.strerror or exc}") from exc
    raise ValueError(f"endpoint {spec!r}: kind {kind!r} is not udpin, udpout, udp, tcpin or tcp")


@dataclass
class LinkCounters:
    """What the link saw that it could not use (issue 5, "Bad input")."""

    bad_frames: int = 0
    messages_in: int = 0
    packets_out: int = 0
    dropped_in: int = 0
    dropped_out: int = 0


@dataclass
class Link:
    """A set of endpoints sharing one MAVLink 2 encoder with the given source ids."""

    sysid: int
    compid: int = 1
    endpoints: list[Endpoint] = field(default_factory=list)
    counters: LinkCounters = field(default_factory=LinkCounters)

    def __post_init__(self) -> None:
        self._encoder = mavlink2.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        self._parsers: dict[tuple[int, object], Any] = {}

    def pack(self, msg: Any) -> bytes:
        """Encode ``msg`` as a MAVLink 2 frame with this link's ids and next sequence number."""
        enc = self._encoder
        data: bytes = msg.pack(enc)
        enc.seq = (enc.seq + 1) % 256  # pymavlink advances seq in send(), not in pack()
        return data

    def send_bytes(self, data: bytes) -> None:
        self.counters.packets_out += 1
        for ep in self.endpoints:
            ep.send(data)

    def _parser(self, key: tuple[int, object]) -> Any:
        parser = self._parsers.get(key)
        if parser is None:
            parser = mavlink2.MAVLink(None)
            parser.robust_parsing = True  # a bad frame is counted, not raised
            if len(self._parsers) >= _MAX_PARSERS:
                # Many senders (a port scan, a flood from random ports): forget the oldest.
                del self._parsers[next(iter(self._parsers))]
            self._parsers[key] = parser
        return parser

    def poll(self) -> list[Any]:
        """Decoded messages received on every endpoint since the last call."""
        out: list[Any] = []
        for index, ep in enumerate(self.endpoints):
            for data, stream in ep.recv():
                out.extend(self.decode(data, (index, stream)))
        return out

    def decode(self, data: bytes, key: tuple[int, object] = (-1, None)) -> list[Any]:
        """Decode a chunk; bad CRCs, bad lengths and unknown ids are counted in ``bad_frames``."""
        parser = self._parser(key)
        errors_before = parser.total_receive_errors
        good: list[Any] = []
        bad_data = 0
        chunk = data
        # pymavlink stops at the first bad frame; keep draining so a good frame after junk survives
        for _ in range(len(data) + 1):
            try:
                msgs = parser.parse_buffer(chunk) or []
            except Exception:  # pymavlink raises assorted errors on garbage; never crash on input
                bad_data += 1
                msgs = []
            chunk = b""
            if not msgs:
                break
            for msg in msgs:
                if msg.get_type() == "BAD_DATA":
                    bad_data += 1
                else:
                    good.append(msg)
        self.counters.bad_frames += max(bad_data, parser.total_receive_errors - errors_before)
        self.counters.messages_in += len(good)
        return good

    def sockets(self) -> list[socket.socket]:
        return [s for ep in self.endpoints for s in ep.sockets()]

    def close(self) -> None:
        for ep in self.endpoints:
            ep.close()


def wait_readable(socks: list[socket.socket], timeout_s: float) -> None:
    """Sleep up to ``timeout_s`` or until one of ``socks`` is readable (EINTR ends the wait)."""
    if timeout_s <= 0.0:
        return
    try:
        select.select(socks, [], [], timeout_s)
    except OSError as exc:
        if exc.errno not in (errno.EINTR, errno.EBADF):
            raise
