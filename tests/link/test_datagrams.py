"""A UDP link's datagrams read straight into messages (link/datagrams.py, issue 12 §4): the
messages, their order and their bytes are what pymavlink's ``recv_msg`` gave, datagram by
datagram, whatever the datagrams hold, and however the reads are cut by ``limit``."""

from __future__ import annotations

import errno
import itertools
from collections import deque
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.link.datagrams import DatagramReader
from companion.link.decode import READ_TYPES
from companion.link.prefilter import message_ids, split_unread

READ = message_ids(READ_TYPES)
KEY = bytes(range(32))
ADDR = ("127.0.0.1", 14550)


class _Port:
    """A non-blocking UDP socket's ``recvfrom`` over queued datagrams."""

    def __init__(self) -> None:
        self.queue: deque[bytes | OSError] = deque()

    def recvfrom(self, n: int) -> tuple[bytes, tuple[str, int]]:
        if not self.queue:
            raise BlockingIOError(errno.EAGAIN, "Resource temporarily unavailable")
        item = self.queue.popleft()
        if isinstance(item, OSError):
            raise item
        return item, ADDR


class _Conn:
    """What the reader touches of a pymavlink ``mavudp``."""

    def __init__(self, signed: bool) -> None:
        self.mav = _parser(signed)
        self.port = _Port()
        self.broadcast = False
        self.first_byte = False
        self.last_address: Any = None
        self.versions_seen: list[int] = []

    def auto_mavlink_version(self, data: bytes) -> None:
        self.versions_seen.append(data[0])
        self.first_byte = False


def _read(reader: DatagramReader, conn: _Conn, limit: int) -> list[tuple[Any, Any]]:
    out: list[tuple[Any, Any]] = []
    n = reader.read(conn, limit, lambda m, addr: out.append((m, addr)))
    assert n == len(out)
    return out


def _parser(signed: bool) -> Any:
    mav = mav2.MAVLink(None)
    mav.robust_parsing = True
    if signed:
        mav.signing.secret_key = KEY
        mav.signing.allow_unsigned_callback = lambda _mav, msgid: msgid == 0  # HEARTBEAT
    return mav


def _frames(seed: int) -> list[bytes]:
    """ArduPlane's and PX4's frames, read and unread types, signed and unsigned, MAVLink 1."""
    rng = np.random.default_rng(seed)
    plain = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    signer = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    signer.signing.secret_key = KEY
    signer.signing.link_id = 0
    signer.signing.timestamp = 1
    signer.signing.sign_outgoing = True
    wrong = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    wrong.signing.secret_key = bytes(32)
    wrong.signing.link_id = 0
    wrong.signing.timestamp = 1
    wrong.signing.sign_outgoing = True
    out = []
    for enc in (plain, signer, wrong):
        msgs = [
            mav2.MAVLink_heartbeat_message(1, 3, 129, 15, 4, 3),
            mav2.MAVLink_attitude_message(5, *rng.normal(size=3), 0, 0, 0),
            mav2.MAVLink_global_position_int_message(5, 1, 2, 3, 4, 5, 6, 7, 8),
            mav2.MAVLink_vfr_hud_message(14.0, 14.0, 90, 50, 100.0, 0.0),
            mav2.MAVLink_highres_imu_message(1, *rng.normal(size=13), 0, 0),
            mav2.MAVLink_timesync_message(0, 123),
        ]
        out += [m.pack(enc) for m in msgs]
    v1 = mav2.MAVLink_attitude_message(5, 0.1, 0, 0, 0, 0, 0)
    out.append(v1.pack(plain, force_mavlink1=True))
    return out


def _datagrams(rng: np.random.Generator, frames: list[bytes]) -> list[bytes]:
    """Datagrams of whole frames, some corrupted (a flipped, cut or inserted byte), some with
    noise between frames, some torn so that a frame continues in the next datagram."""
    stream = bytearray()
    cuts = [0]
    for _ in range(int(rng.integers(1, 9))):
        for _ in range(int(rng.integers(1, 5))):
            if rng.random() < 0.1:
                stream += bytes(rng.integers(0, 256, int(rng.integers(1, 12)), dtype=np.uint8))
            else:
                stream += frames[int(rng.integers(0, len(frames)))]
        cuts.append(len(stream))
    for _ in range(int(rng.integers(0, 3))):
        at = int(rng.integers(0, len(stream)))
        kind = rng.integers(0, 3)
        if kind == 0:
            stream[at] ^= 1 << int(rng.integers(0, 8))
        elif kind == 1:
            del stream[at]
        else:
            stream.insert(at, int(rng.integers(0, 256)))
    if rng.random() < 0.3:  # a datagram boundary inside a frame
        cuts.insert(-1, int(rng.integers(1, len(stream))))
    cuts = sorted(set(min(c, len(stream)) for c in cuts))
    return [bytes(stream[a:b]) for a, b in itertools.pairwise(cuts) if b > a]


def _reference(datagrams: list[bytes], signed: bool) -> tuple[list[tuple[str, bytes]], list]:
    """What the link gave before: each datagram less its unread frames (``split_unread``) into
    one pymavlink parser, every message it yields in order (``mavudp.recv_msg``)."""
    mav = _parser(signed)
    msgs: list[tuple[str, bytes]] = []
    dropped: list[bytes] = []
    for data in datagrams:
        kept, unread = split_unread(data, READ)
        dropped += unread
        m = mav.parse_char(kept)
        while m is not None:
            msgs.append((m.get_type(), bytes(m.get_msgbuf())))
            m = mav.parse_char(b"")
    return msgs, dropped


@pytest.mark.parametrize("signed", [False, True])
def test_the_messages_are_what_pymavlinks_receive_gave(signed: bool) -> None:
    rng = np.random.default_rng(21 if signed else 20)
    frames = _frames(3)
    for _ in range(600):
        datagrams = _datagrams(rng, frames)
        want, want_dropped = _reference(datagrams, signed)
        conn = _Conn(signed)
        dropped: list[bytes] = []
        reader = DatagramReader(READ, dropped.append)
        got: list[tuple[str, bytes]] = []
        limit = int(rng.integers(1, 6))
        conn.port.queue.extend(datagrams)
        for _ in range(200):  # reads cut by the limit until nothing is left
            out = _read(reader, conn, limit)
            assert len(out) <= limit + 1
            got += [(m.get_type(), bytes(m.get_msgbuf())) for m, _ in out]
            if reader.drained:
                assert not conn.port.queue
                break
        assert got == want
        assert dropped == want_dropped
        assert reader.failure is None


def test_the_most_common_datagram_skips_the_parser() -> None:
    """ArduPlane's datagram of one frame, and PX4's of several: decoded whole, the parser's
    buffer never touched, the source address with each message."""
    frames = _frames(1)
    conn = _Conn(signed=False)
    reader = DatagramReader(READ, lambda raw: None)
    conn.port.queue.extend([frames[2], frames[1] + frames[4] + frames[3]])
    conn.mav.parse_char = None  # any call would fail
    out = _read(reader, conn, 100)
    assert [m.get_type() for m, _ in out] == ["GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD"]
    assert all(addr == ADDR for _, addr in out)
    assert conn.mav.total_packets_received == 3


def test_a_socket_error_ends_the_read_after_what_came_before() -> None:
    frames = _frames(2)
    conn = _Conn(signed=False)
    reader = DatagramReader(READ, lambda raw: None)
    broken = OSError(errno.EBADF, "Bad file descriptor")
    conn.port.queue.extend([frames[1], broken, frames[2]])
    out = _read(reader, conn, 100)
    assert [m.get_type() for m, _ in out] == ["ATTITUDE"]
    assert reader.failure is broken
    assert reader.drained
    assert [m.get_type() for m, _ in _read(reader, conn, 100)] == ["GLOBAL_POSITION_INT"]
    assert reader.failure is None
    conn.port.queue.append(OSError(errno.ECONNREFUSED, "refused"))  # udpout, no peer yet
    assert _read(reader, conn, 100) == [] and reader.failure is None and reader.drained


def test_a_flood_of_datagrams_that_hold_nothing_read_cannot_hold_the_loop() -> None:
    """Empty datagrams, or ones of frames nothing reads, count against the budget too: a read
    takes at most ``limit`` datagrams, says it was cut (not drained), and the next goes on."""
    frames = _frames(5)
    imu = frames[4]  # HIGHRES_IMU: not read
    conn = _Conn(signed=False)
    dropped: list[bytes] = []
    reader = DatagramReader(READ, dropped.append)
    conn.port.queue.extend([b"", imu] * 5000 + [frames[2]])
    assert _read(reader, conn, 100) == [] and not reader.drained
    assert len(conn.port.queue) == 10001 - 100 and len(dropped) == 50
    reads = 1
    got: list[str] = []
    while not reader.drained:
        got += [m.get_type() for m, _ in _read(reader, conn, 100)]
        reads += 1
    assert got == ["GLOBAL_POSITION_INT"] and reads == 101 and len(dropped) == 5000


def test_a_broadcast_link_answers_its_last_peer_and_the_first_datagram_sets_the_version() -> None:
    """As ``mavudp.recv`` (``last_address``) and ``mavfile.recv_msg`` (``auto_mavlink_version``
    on the first bytes) do."""
    frames = _frames(6)
    conn = _Conn(signed=False)
    conn.broadcast = True
    conn.first_byte = True
    reader = DatagramReader(READ, lambda raw: None)
    conn.port.queue.extend([frames[1], frames[2]])
    assert len(_read(reader, conn, 100)) == 2
    assert conn.last_address == ADDR
    assert conn.versions_seen == [mav2.PROTOCOL_MARKER_V2]


def test_without_a_type_list_every_dialect_frame_is_decoded() -> None:
    frames = _frames(4)
    conn = _Conn(signed=False)
    reader = DatagramReader(None, lambda raw: pytest.fail("nothing is unread"))
    conn.port.queue.append(frames[4] + frames[5] + frames[0])
    out = _read(reader, conn, 100)
    assert [m.get_type() for m, _ in out] == ["HIGHRES_IMU", "TIMESYNC", "HEARTBEAT"]
