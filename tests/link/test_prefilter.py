"""Unread frames dropped before pymavlink decodes them (link/prefilter.py, issue 12 §4): what is
dropped is exactly the verified frames of other types, and pymavlink reads the rest as before."""

from __future__ import annotations

import select
import socket

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.link.connection import MavConnection
from companion.link.decode import READ_TYPES
from companion.link.prefilter import message_ids, split_unread

READ = message_ids(READ_TYPES)


def _frames(seed: int = 0, signed: bool = False) -> list[tuple[bytes, bool]]:
    """A PX4-like burst: (frame bytes, read by the decoder)."""
    enc = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    if signed:
        enc.signing.secret_key = bytes(range(32))
        enc.signing.link_id = 0
        enc.signing.timestamp = 1
        enc.signing.sign_outgoing = True
    rng = np.random.default_rng(seed)
    msgs = [
        mav2.MAVLink_highres_imu_message(1, *rng.normal(size=13), 0, 0),
        mav2.MAVLink_attitude_message(5, 0.1, 0.2, 0.3, 0, 0, 0),
        mav2.MAVLink_attitude_quaternion_message(5, 1, 0, 0, 0, 0, 0, 0),
        mav2.MAVLink_odometry_message(
            1, 1, 8, 0.0, 0.0, 0.0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, [0] * 21, [0] * 21
        ),
        mav2.MAVLink_global_position_int_message(5, 1, 2, 3, 4, 5, 6, 7, 8),
        mav2.MAVLink_timesync_message(0, 123),
        mav2.MAVLink_vfr_hud_message(14.0, 14.0, 90, 50, 100.0, 0.0),
    ]
    return [(m.pack(enc), m.get_type() in READ_TYPES) for m in msgs]


def _parsed(data: bytes) -> list[bytes]:
    p = mav2.MAVLink(None)
    p.robust_parsing = True
    return [bytes(m.get_msgbuf()) for m in p.parse_buffer(data) or []]


@pytest.mark.parametrize("signed", [False, True])
def test_only_the_unread_frames_are_dropped_in_order(signed: bool) -> None:
    frames = _frames(signed=signed)
    kept, dropped = split_unread(b"".join(f for f, _ in frames), READ)
    assert dropped == [f for f, read in frames if not read]
    assert kept == b"".join(f for f, read in frames if read)
    assert [m[7] for m in _parsed(kept)] == [30, 31, 33, 74]


def test_anything_not_a_verified_frame_is_passed_on_with_the_rest() -> None:
    frames = [f for f, _ in _frames()]
    imu, att = frames[0], frames[1]
    bad_crc = imu[:-1] + bytes(((imu[-1] + 1) % 256,))
    v1 = mav2.MAVLink_highres_imu_message(1, *range(13), 0, 0).pack(
        mav2.MAVLink(None, srcSystem=1, srcComponent=1), force_mavlink1=True
    )
    unknown = bytearray(imu)
    unknown[7:10] = (0xFF, 0xFF, 0x00)  # an id outside the dialect
    odd_flags = bytearray(imu)
    odd_flags[2] = 0x02  # an incompatibility flag pymavlink refuses
    for head in (bad_crc, v1, bytes(unknown), bytes(odd_flags), b"\x00garbage", imu[:20]):
        data = imu + head + imu + att
        kept, dropped = split_unread(data, READ)
        assert dropped == [imu]  # the first, verified; from the odd thing on, untouched
        assert kept == data[len(imu) :]
    # nothing to drop: the very object comes back
    data = att + frames[4]
    kept, dropped = split_unread(data, READ)
    assert kept is data and dropped == []


def test_pymavlink_reads_the_kept_bytes_as_it_read_the_datagram() -> None:
    """Random bursts, some corrupted: decoding what is kept gives what decoding the whole
    datagram gave, less exactly the dropped frames."""
    rng = np.random.default_rng(5)
    base = [f for f, _ in _frames(seed=1)] + [f for f, _ in _frames(seed=2, signed=True)]
    for _ in range(400):
        order = rng.permutation(len(base))[: rng.integers(1, len(base) + 1)]
        data = bytearray(b"".join(base[k] for k in order))
        for _ in range(int(rng.integers(0, 3))):  # flip, cut or insert a byte
            at = int(rng.integers(0, len(data)))
            kind = rng.integers(0, 3)
            if kind == 0:
                data[at] ^= 1 << int(rng.integers(0, 8))
            elif kind == 1:
                del data[at]
            else:
                data.insert(at, int(rng.integers(0, 256)))
        kept, dropped = split_unread(bytes(data), READ)
        whole = _parsed(bytes(data))
        for raw in dropped:
            whole.remove(raw)  # each dropped frame is one pymavlink decoded
            alone = mav2.MAVLink(None)
            alone.robust_parsing = True
            (msg,) = alone.parse_buffer(raw) or [None]
            assert msg is not None and msg.get_type() != "BAD_DATA"  # whole, checksum good
            assert msg.get_type() not in READ_TYPES
        assert _parsed(kept) == whole


def test_the_connection_drops_unread_frames_into_the_tlog_and_reads_on() -> None:
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    packets: list[tuple[bytes, bool]] = []
    conn = MavConnection(
        f"udpout:127.0.0.1:{peer.getsockname()[1]}",
        source_system=1,
        on_packet=lambda raw, sent: packets.append((raw, sent)),
        read_ids=READ,
    )
    try:
        conn.send(mav2.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
        _, addr = peer.recvfrom(65535)
        frames = _frames()
        unread = b"".join(f for f, read in frames if not read)
        peer.sendto(unread, addr)  # a datagram with nothing read in it, then a burst
        peer.sendto(b"".join(f for f, _ in frames), addr)
        got: list[str] = []
        for _ in range(50):
            select.select([conn.conn.port], [], [], 0.05)
            got += [m.get_type() for m in conn.recv_all()]
            if len(got) >= 4:
                break
        assert got == ["ATTITUDE", "ATTITUDE_QUATERNION", "GLOBAL_POSITION_INT", "VFR_HUD"]
        assert conn.unread == 6
        logged = [raw for raw, sent in packets if not sent]
        assert sorted(logged) == sorted(
            [f for f, read in frames if not read] * 2 + [f for f, read in frames if read]
        )
    finally:
        conn.close()
        peer.close()


def test_unknown_type_names_are_refused() -> None:
    with pytest.raises(ValueError, match="NOT_A_MESSAGE"):
        message_ids(["HEARTBEAT", "NOT_A_MESSAGE"])


def test_random_bytes_never_raise_and_only_whole_frames_leave() -> None:
    """Hostile input (docs/design.md "Fuzzing"): any bytes, frame-like or not, come out as the
    input less some of its own whole frames, in order."""
    rng = np.random.default_rng(9)
    frames = [f for f, _ in _frames(seed=3)]
    for _ in range(3000):
        parts: list[bytes] = []
        for _ in range(int(rng.integers(0, 6))):
            if rng.random() < 0.5:
                parts.append(frames[int(rng.integers(0, len(frames)))])
            else:
                noise = bytearray(rng.integers(0, 256, int(rng.integers(0, 40)), dtype=np.uint8))
                if noise and rng.random() < 0.5:
                    noise[0] = 0xFD  # a frame start with nonsense behind it
                parts.append(bytes(noise))
        data = b"".join(parts)
        kept, dropped = split_unread(data, READ)
        rest, at = bytearray(), 0
        for raw in dropped:  # each dropped frame lies in the input, after the previous one
            i = data.index(raw, at)
            rest += data[at:i]
            at = i + len(raw)
        rest += data[at:]
        assert kept == bytes(rest)
        assert all(_parsed(raw) == [raw] for raw in dropped)


def test_without_fastcrc_it_checks_with_pymavlinks_own_crc() -> None:
    """fastcrc is optional to pymavlink (bench_flood blocks it): the filter must not need it."""
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['fastcrc'] = None\n"
        "from pymavlink.dialects.v20 import ardupilotmega as mav2\n"
        "assert mav2.mcrf4xx is None\n"
        "from companion.link.prefilter import split_unread\n"
        "e = mav2.MAVLink(None, srcSystem=1, srcComponent=1)\n"
        "imu = mav2.MAVLink_highres_imu_message(1, *range(13), 0, 0).pack(e)\n"
        "att = mav2.MAVLink_attitude_message(5, 0.1, 0.2, 0.3, 0, 0, 0).pack(e)\n"
        "assert split_unread(imu + att, frozenset({30})) == (att, [imu])\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
