"""The pymavlink connection speaks MAVLink 2 from its first byte, with our ids (191)."""

from __future__ import annotations

import select
import socket
import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.link.connection import MAVLINK2_MAGIC, MavConnection
from companion.link.requests import heartbeat_message


def _recv(sock: socket.socket, timeout_s: float = 2.0) -> bytes:
    r, _, _ = select.select([sock], [], [], timeout_s)
    assert r, "nothing arrived"
    return sock.recvfrom(65535)[0]


def test_first_byte_is_mavlink2_and_ids_are_ours() -> None:
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    port = peer.getsockname()[1]
    packets: list[tuple[bytes, bool]] = []
    conn = MavConnection(
        f"udpout:127.0.0.1:{port}",
        source_system=42,
        on_packet=lambda raw, sent: packets.append((raw, sent)),
    )
    try:
        sent = conn.send(heartbeat_message())
        data = _recv(peer)
        assert data[0] == MAVLINK2_MAGIC
        assert data == sent and packets == [(sent, True)]
        msg = mav2.MAVLink(None).parse_buffer(data)[0]
        assert (msg.get_srcSystem(), msg.get_srcComponent()) == (42, 191)
        assert msg.type == 18 and msg.autopilot == 8  # onboard controller, not an autopilot
        # The vehicle's sysid, once latched, is used from then on.
        conn.set_source_system(7)
        conn.send(heartbeat_message())
        msg = mav2.MAVLink(None).parse_buffer(_recv(peer))[0]
        assert msg.get_srcSystem() == 7
        # Received packets reach the hook too, raw.
        addr = ("127.0.0.1", conn.conn.port.getsockname()[1])
        enc = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
        raw = mav2.MAVLink_heartbeat_message(1, 3, 128, 15, 4, 3).pack(enc)
        peer.sendto(raw, addr)
        select.select([conn.conn.port], [], [], 2.0)
        got = conn.recv_all()
        assert [m.get_type() for m in got] == ["HEARTBEAT"]
        assert packets[-1] == (raw, False)
        # mavutil's per-sysid bookkeeping is skipped (issue 12 §4): nothing is filed, however
        # many systems talk, and the messages come out whole.
        for sysid in range(100, 140):
            e = mav2.MAVLink(None, srcSystem=sysid, srcComponent=1)
            peer.sendto(mav2.MAVLink_attitude_message(5, 0.1, 0.2, 0.3, 0, 0, 0).pack(e), addr)
        seen: list[object] = []
        for _ in range(100):
            seen += conn.recv_all()
            if len(seen) >= 40:
                break
            select.select([conn.conn.port], [], [], 0.05)
        assert sorted(m.get_srcSystem() for m in seen) == list(range(100, 140))
        f32 = struct.unpack("<3f", struct.pack("<3f", 0.1, 0.2, 0.3))
        assert all((m.roll, m.pitch, m.yaw) == f32 for m in seen)
        assert set(conn.conn.sysid_state) == {0} and conn.conn.mav_count == 0
    finally:
        conn.close()
        peer.close()


def test_tcp_peer_absent_then_present_is_retried_without_raising(monkeypatch: object) -> None:
    import time

    import companion.link.connection as connection

    monkeypatch.setattr(connection, "RETRY_S", 0.05)  # type: ignore[attr-defined]
    probe = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    conn = MavConnection(f"tcp:127.0.0.1:{port}", source_system=1)
    try:
        assert conn.conn is None and conn.failures == 1  # refused: no exception, no sleep
        assert conn.recv_all() == [] and conn.send(heartbeat_message()) == b""
        server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        server.bind(("127.0.0.1", port))
        server.listen(1)
        try:
            end = time.monotonic() + 3.0
            while conn.conn is None and time.monotonic() < end:
                conn.recv_all()
                time.sleep(0.05)
            assert conn.conn is not None
            peer, _ = server.accept()
            assert conn.send(heartbeat_message())[0] == MAVLINK2_MAGIC
            assert peer.recv(1)[0] == MAVLINK2_MAGIC
            peer.close()
        finally:
            server.close()
    finally:
        conn.close()


def _udp_peer() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    return s


def _silent(sock: socket.socket, timeout_s: float = 0.3) -> bool:
    r, _, _ = select.select([sock], [], [], timeout_s)
    return not r


def _udpin() -> tuple[MavConnection, int]:
    """A udpin connection on a free loopback port, and the port."""
    probe = _udp_peer()
    port = probe.getsockname()[1]
    probe.close()
    return MavConnection(f"udpin:127.0.0.1:{port}", source_system=1), port


def test_udpin_sends_only_to_the_pinned_autopilots_address() -> None:
    """pymavlink's udpin answers every address it heard; pinned, only the autopilot's."""
    conn, port = _udpin()
    autopilot, spoofer = _udp_peer(), _udp_peer()
    try:
        ap_enc = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
        sp_enc = mav2.MAVLink(None, srcSystem=42, srcComponent=1)
        hb = mav2.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3)
        autopilot.sendto(hb.pack(ap_enc), ("127.0.0.1", port))
        spoofer.sendto(hb.pack(sp_enc), ("127.0.0.1", port))
        got: list[object] = []
        for _ in range(50):
            got += conn.recv_all()
            if len(got) >= 2:
                break
            select.select([], [], [], 0.02)
        assert len(got) == 2
        conn.send(heartbeat_message())  # before pinning: both hear us (pymavlink's rule)
        assert _recv(autopilot) and _recv(spoofer)
        conn.pin_peer(1, 1)
        conn.send(heartbeat_message())
        assert _recv(autopilot)[0] == MAVLINK2_MAGIC
        assert _silent(spoofer)
        # the spoofer keeps talking, even with the autopilot's ids from its own address: the
        # autopilot's address stays ours; a frame with its ids moves it (nothing tells them
        # apart without signing), a frame of another system never does.
        spoofer.sendto(hb.pack(sp_enc), ("127.0.0.1", port))
        for _ in range(20):
            if conn.recv_all():
                break
            select.select([], [], [], 0.02)
        conn.send(heartbeat_message())
        assert _recv(autopilot) and _silent(spoofer)
    finally:
        conn.close()
        autopilot.close()
        spoofer.close()


def test_udpin_learns_each_message_from_its_own_datagram() -> None:
    """A datagram of two frames from the autopilot, then one from another system: each message
    is learned with the address of the datagram it came in (pymavlink's ``recv_msg`` took the
    second frame out of its buffer after reading the next datagram, and filed it under that
    datagram's sender)."""
    conn, port = _udpin()
    autopilot, other = _udp_peer(), _udp_peer()
    try:
        ap_enc = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
        other_enc = mav2.MAVLink(None, srcSystem=42, srcComponent=1)
        att = mav2.MAVLink_attitude_message(5, 0.1, 0.0, 0.2, 0, 0, 0).pack(ap_enc)
        gpi = mav2.MAVLink_global_position_int_message(5, 1, 2, 3, 4, 5, 6, 7, 8).pack(ap_enc)
        hb = mav2.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3).pack(other_enc)
        autopilot.sendto(att + gpi, ("127.0.0.1", port))
        other.sendto(hb, ("127.0.0.1", port))
        got: list[str] = []
        for _ in range(50):
            select.select([], [], [], 0.02)
            got += [m.get_type() for m in conn.recv_all()]
            if len(got) >= 3:
                break
        assert got == ["ATTITUDE", "GLOBAL_POSITION_INT", "HEARTBEAT"]
        assert conn._last_addr[(1, 1)] == autopilot.getsockname()
        assert conn._last_addr[(42, 1)] == other.getsockname()
        conn.pin_peer(1, 1)
        conn.send(heartbeat_message())
        assert _recv(autopilot) and _silent(other)
    finally:
        conn.close()
        autopilot.close()
        other.close()


def test_a_udp_link_is_read_only_through_recv_all() -> None:
    """``mavudp.recv`` would make every udpin sender a destination and skip the filter."""
    conn = MavConnection("udpin:127.0.0.1:0", source_system=1)
    try:
        with pytest.raises(RuntimeError, match="recv_all"):
            conn.conn.recv_msg()
    finally:
        conn.close()
