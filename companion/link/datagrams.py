"""A UDP link's datagrams read straight into messages (issue 12 §4).

pymavlink's ``mavudp.recv_msg`` reads one datagram per call and takes one message out of its
parser's buffer (``parse_char``); a datagram of several frames costs one call, and one
``recvfrom``, per frame. Here each waiting datagram is read once. Its whole MAVLink 2 frames of
the types read (``prefilter.split_frames``) go to ``MAVLink.decode``: the checksum, the
signature, the payload, which is all ``parse_char`` does with a whole frame at the start of an
empty buffer. A decode error becomes BAD_DATA, as ``parse_char`` makes it with
``robust_parsing``. Unread frames are dropped as before. pymavlink's parser still gets
everything else: MAVLink 1, unknown ids, a torn frame, bytes between frames, and every datagram
that arrives while it holds a torn frame. So the messages, their order and their bytes are what
``recv_msg`` gave (tests/link/test_datagrams.py); pymavlink's error counters may differ by one
where noise spans two datagrams. In-process, ArduPlane's two datagrams of a step (ATTITUDE,
GLOBAL_POSITION_INT, one frame each): 49-53 us through ``recv_msg``, 39-43 us here
(bench_daemon.py prints it).

A read stops at ``limit`` messages or ``limit`` datagrams, whichever comes first, so a flood of
empty datagrams, or of frames nothing reads, cannot hold the loop; ``drained`` says whether it
stopped because nothing was left.
"""

from __future__ import annotations

import errno
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.link.prefilter import split_frames

UDP_MAX_BYTES = 65535
_NOTHING_WAITING = (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED)  # as mavudp.recv

MessageSink = Callable[[Any, Any], None]  # (message, the source address of its datagram)


class DatagramReader:
    """Reads a pymavlink ``mavudp``'s socket; remembers the source of the last datagram."""

    def __init__(
        self, wanted_ids: frozenset[int] | None, on_unread: Callable[[bytes], None]
    ) -> None:
        self.wanted_ids = wanted_ids  # None: every dialect type is decoded
        self.on_unread = on_unread
        self.addr: Any = None
        self.failure: Exception | None = None  # what ended the last read, if not the socket
        self.drained = True  # the last read ended at an empty socket (or a failure)

    def read(self, conn: Any, limit: int, on_message: MessageSink) -> int:
        """Hand ``on_message`` each message in arrival order; return how many. At most
        ``limit`` messages (one more when a datagram is cut there: its rest waits in pymavlink's
        buffer for the next call) and ``limit`` datagrams. A socket error ends the read and is
        left in ``failure``; ``drained`` is True unless a budget ended it."""
        n = datagrams = 0
        self.failure = None
        self.drained = False
        mav = conn.mav
        while n < limit and mav.buf_len() > 0:  # what the parser holds comes first
            m = mav.parse_char(b"")
            if m is None:
                break  # a torn frame: its rest is in a datagram to come
            on_message(m, self.addr)
            n += 1
        while n < limit and datagrams < limit:
            try:
                data, addr = conn.port.recvfrom(UDP_MAX_BYTES)
            except OSError as exc:
                if exc.errno not in _NOTHING_WAITING:
                    self.failure = exc  # for the caller, after the messages read before it
                self.drained = True
                break
            datagrams += 1
            self.addr = addr
            if conn.broadcast:
                conn.last_address = addr  # mavudp.recv: a broadcast link answers its last peer
            if conn.first_byte:
                conn.auto_mavlink_version(data)
                mav = conn.mav
            frames, dropped, rest = split_frames(data, self.wanted_ids)
            for raw in dropped:
                self.on_unread(raw)
            if mav.buf_len() > 0:  # a torn frame's parser: the bytes go to it, in order
                frames, rest = [], b"".join([*frames, rest])
            for k, raw in enumerate(frames):
                if n >= limit:
                    rest = b"".join([*frames[k:], rest])
                    break
                on_message(_decode(mav, raw), addr)
                n += 1
            if rest:
                m = mav.parse_char(rest)
                while m is not None:
                    on_message(m, addr)
                    n += 1
                    if n >= limit:
                        break
                    m = mav.parse_char(b"")
        return n


def _decode(mav: Any, raw: bytes) -> Any:
    """``parse_char``'s outcome for one whole frame at the start of its empty buffer."""
    buf = bytearray(raw)
    mav.total_bytes_received += len(raw)
    mav.total_packets_received += 1
    try:
        return mav.decode(buf)
    except mav2.MAVError as exc:
        mav.total_receive_errors += 1
        return mav2.MAVLink_bad_data(buf, exc.message)
