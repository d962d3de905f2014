"""Frames of types nothing here reads, dropped before pymavlink decodes them (issue 12 §4).

PX4 streams its link mode's own set whatever the daemon asks: on real PX4 SIH's onboard link
(UDP 14540, ``mavlink start -m onboard``) 12.8 messages per position report (HIGHRES_IMU and
ATTITUDE_QUATERNION twice, LOCAL_POSITION_NED, ODOMETRY, ...): 205 us per report to decode
in-process, 148 us with this filter (5.7 decoded). PX4's UDP datagrams carry whole
frames (``Mavlink::send_bytes`` buffers whole packets, ``send_finish`` sends the buffer); a
frame torn across datagrams is passed on whole, as below. Each MAVLink 2 frame of a dialect type
outside ``wanted`` whose checksum verifies, with no incompatibility flag but signing (so
exactly a frame pymavlink would decode as that type), is dropped here and handed to the caller
(the tlog keeps it). Anything else is passed on untouched, and so is the rest of the datagram
from the first thing that is not such a frame (MAVLink 1, an unknown id, a bad checksum, a torn
frame, bytes between frames): pymavlink judges it as it did before. A dropped frame is never
verified for its signature: it would be read by nothing either way.
"""

from __future__ import annotations

from collections.abc import Iterable

from pymavlink.dialects.v20 import ardupilotmega as mav2

_MAGIC_V2 = mav2.PROTOCOL_MARKER_V2
_IFLAG_SIGNED = mav2.MAVLINK_IFLAG_SIGNED
_HEADER = 10  # magic, len, incompat, compat, seq, sysid, compid, msgid (3)
_CRC = 2
_SIGNATURE = mav2.MAVLINK_SIGNATURE_BLOCK_LEN
_CRC_EXTRA: dict[int, int] = {mid: cls.crc_extra for mid, cls in mav2.mavlink_map.items()}


def message_ids(types: Iterable[str]) -> frozenset[int]:
    """The dialect's ids of the message ``types`` (names as ``get_type()`` gives them)."""
    out = set()
    for name in types:
        mid = getattr(mav2, f"MAVLINK_MSG_ID_{name}", None)
        if mid is None:
            raise ValueError(f"message type {name!r} is not in the ardupilotmega dialect")
        out.add(int(mid))
    return frozenset(out)


def split_frames(
    data: bytes, wanted_ids: frozenset[int] | None
) -> tuple[list[bytes], list[bytes], bytes]:
    """(the frames of ``wanted_ids`` (None: every dialect id), the unread frames, the rest of the
    datagram from the first thing that is neither), each in order. A wanted frame that ends the
    datagram is not checksummed here: its decoder checks it, whatever it holds."""
    n = len(data)
    i = 0
    kept: list[bytes] = []
    dropped: list[bytes] = []
    while i < n:
        if data[i] != _MAGIC_V2 or n - i < _HEADER + _CRC:
            break
        plen, flags = data[i + 1], data[i + 2]
        if flags & ~_IFLAG_SIGNED:
            break
        end = i + _HEADER + plen + _CRC + (_SIGNATURE if flags & _IFLAG_SIGNED else 0)
        if end > n:
            break
        msgid = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
        extra = _CRC_EXTRA.get(msgid)
        if extra is None:
            break
        wanted = wanted_ids is None or msgid in wanted_ids
        # The checksum decides a drop, or whether to read on past a kept frame.
        if not wanted or end < n:
            body = i + _HEADER + plen
            # pymavlink's own checksum (fastcrc when installed, its pure-Python one without)
            crc = mav2.x25crc(data[i + 1 : body])
            crc.accumulate(bytes((extra,)))
            if crc.crc != data[body] | (data[body + 1] << 8):
                break
        (kept if wanted else dropped).append(data[i:end])
        i = end
    return kept, dropped, data[i:]


def split_unread(data: bytes, wanted_ids: frozenset[int]) -> tuple[bytes, list[bytes]]:
    """(the datagram without its unread frames, the unread frames in order)."""
    kept, dropped, rest = split_frames(data, wanted_ids)
    if not dropped:
        return data, dropped
    kept.append(rest)
    return b"".join(kept), dropped
