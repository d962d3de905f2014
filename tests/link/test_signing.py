"""MAVLink 2 signing (issue 11): signed output, verified input, replay and lock-out guards, the
timestamp store, the key file and its config keys. In process: pymavlink objects and loopback
UDP, no simulator."""

from __future__ import annotations

import hashlib
import logging
import select
import socket
import struct
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.app.daemon import Daemon
from companion.config import ConfigError, parse_config
from companion.link import signing
from companion.link.connection import MavConnection
from companion.link.requests import heartbeat_message
from companion.link.signing import (
    FOLLOW_AHEAD_MAX,
    RESTORE_MARGIN,
    SignatureGuard,
    SigningError,
    TimestampStore,
    clock_timestamp,
    load_key,
    start_timestamp,
    state_path,
)

from .fake_autopilot import ORIGIN, FakeAutopilot
from .test_daemon import ScriptedCore

KEY = bytes(range(0xA0, 0xC0))  # 32 distinctive bytes: easy to look for in logs
WALL_S = 1_800_000_000.0  # 2027-01-15: the tests' fixed wall clock
NOW_TS = clock_timestamp(WALL_S)
IFLAG_SIGNED = 0x01


def _signer(key: bytes, ts: int, sysid: int = 1, compid: int = 1, link_id: int = 3) -> Any:
    """A peer's MAVLink encoder that signs (pymavlink's own sign_packet)."""
    enc = mav2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    enc.signing.secret_key = key
    enc.signing.sign_outgoing = True
    enc.signing.link_id = link_id
    enc.signing.timestamp = ts
    return enc


def _parser(key: bytes, ts: int = NOW_TS) -> tuple[Any, SignatureGuard]:
    """A bare pymavlink parser with our guard bound to it, as MavConnection installs it."""
    guard = SignatureGuard(key, 1, ts, wall_clock=lambda: WALL_S)

    class _Conn:  # the part of mavutil's connection that install() uses
        def __init__(self) -> None:
            self.mav = mav2.MAVLink(None)
            self.mav.robust_parsing = True

        def setup_signing(self, secret_key: bytes, **kw: Any) -> None:
            s = self.mav.signing
            s.secret_key, s.sign_outgoing = secret_key, kw["sign_outgoing"]
            s.allow_unsigned_callback = kw["allow_unsigned_callback"]
            s.timestamp, s.link_id = kw["initial_timestamp"], kw["link_id"]

    conn = _Conn()
    guard.install(conn)
    return conn.mav, guard


def _accepted(mav: Any, raw: bytes) -> list[str]:
    return [m.get_type() for m in (mav.parse_buffer(raw) or []) if m.get_type() != "BAD_DATA"]


def _hb(custom_mode: int = 15) -> Any:
    return mav2.MAVLink_heartbeat_message(1, 3, 129, custom_mode, 4, 3)


def _verify(raw: bytes, key: bytes) -> tuple[int, int]:
    """(link id, timestamp) of a frame signed with ``key``; fails if it is not."""
    assert raw[0] == 0xFD and raw[2] & IFLAG_SIGNED
    assert hashlib.sha256(key + raw[:-6]).digest()[:6] == raw[-6:]
    tlow, thigh = struct.unpack("<IH", raw[-12:-6])
    return raw[-13], tlow + (thigh << 32)


def _recv(sock: socket.socket, timeout_s: float = 2.0) -> bytes:
    r, _, _ = select.select([sock], [], [], timeout_s)
    assert r, "nothing arrived"
    return sock.recvfrom(65535)[0]


# -- the wire ----------------------------------------------------------------------------------


def test_outgoing_frames_are_signed_and_incoming_ones_verified_over_udp() -> None:
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    guard = SignatureGuard(KEY, 7, NOW_TS, wall_clock=lambda: WALL_S)
    conn = MavConnection(
        f"udpout:127.0.0.1:{peer.getsockname()[1]}", source_system=1, signing=guard
    )
    try:
        stamps = []
        for _ in range(3):
            sent = conn.send(heartbeat_message())
            raw = _recv(peer)
            assert raw == sent
            link_id, ts = _verify(raw, KEY)
            assert link_id == 7 and ts >= NOW_TS
            stamps.append(ts)
        assert stamps == sorted(set(stamps))  # strictly increasing
        with pytest.raises(AssertionError):
            _verify(raw, bytes(32 - 1) + b"\x01")  # another key does not verify it
        # Incoming: a signed heartbeat passes, an unsigned and a wrongly signed one do not.
        addr = ("127.0.0.1", conn.conn.port.getsockname()[1])
        good = _signer(KEY, NOW_TS + 5)
        unsigned = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
        wrong = _signer(bytes(reversed(KEY)), NOW_TS + 9)
        for enc, mode in ((good, 15), (unsigned, 12), (wrong, 11)):
            peer.sendto(_hb(mode).pack(enc), addr)
        select.select([conn.conn.port], [], [], 2.0)
        got = []
        for _ in range(20):
            got += conn.recv_all()
            if guard.counts["unsigned"] and guard.counts["bad_signature"]:
                break
            select.select([conn.conn.port], [], [], 0.05)
        assert [(m.get_type(), m.custom_mode) for m in got] == [("HEARTBEAT", 15)]
        assert got[0].get_signed()
        assert guard.counts["accepted"] == 1
        assert guard.counts["unsigned"] == 1 and guard.counts["bad_signature"] == 1
        assert guard.rejected == 2
    finally:
        conn.close()
        peer.close()


def test_unsigned_and_badly_signed_frames_are_dropped_and_counted_radio_status_passes() -> None:
    mav, guard = _parser(KEY)
    unsigned = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    assert _accepted(mav, _hb().pack(unsigned)) == []
    raw = bytearray(_hb().pack(_signer(KEY, NOW_TS + 1)))
    raw[-1] ^= 0x01  # one bit of the signature
    assert _accepted(mav, bytes(raw)) == []
    raw = bytearray(_hb().pack(_signer(KEY, NOW_TS + 2)))
    raw[-8] ^= 0x01  # one bit of the timestamp: the signature no longer matches
    assert _accepted(mav, bytes(raw)) == []
    # MAVLink 1 carries no signature at all
    v1 = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    assert _accepted(mav, _hb().pack(v1, force_mavlink1=True)) == []
    assert guard.counts["unsigned"] == 2 and guard.counts["bad_signature"] == 2
    # RADIO_STATUS from a modem that cannot sign (the spec, ArduPilot's accept list)
    radio = mav2.MAVLink_radio_status_message(200, 190, 50, 40, 30, 0, 0)
    assert _accepted(mav, radio.pack(mav2.MAVLink(None, srcSystem=51, srcComponent=68))) == [
        "RADIO_STATUS"
    ]
    assert guard.counts["unsigned_radio"] == 1
    assert _accepted(mav, _hb().pack(_signer(KEY, NOW_TS + 3))) == ["HEARTBEAT"]
    assert guard.counts["accepted"] == 1 and guard.rejected == 4


def test_unknown_message_ids_are_dropped_when_signing() -> None:
    """pymavlink returns an id outside its dialect before checking any signature."""
    guard = SignatureGuard(KEY, 1, NOW_TS, wall_clock=lambda: WALL_S)
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    conn = MavConnection(
        f"udpout:127.0.0.1:{peer.getsockname()[1]}", source_system=1, signing=guard
    )
    try:
        conn.send(heartbeat_message())
        _recv(peer)
        # a MAVLink 2 frame with message id 0x7FFFFF (not in any dialect), unsigned
        body = bytes([0xFD, 1, 0, 0, 0, 1, 1, 0xFF, 0xFF, 0x7F, 0x00])
        peer.sendto(body + b"\x00\x00", ("127.0.0.1", conn.conn.port.getsockname()[1]))
        select.select([conn.conn.port], [], [], 2.0)
        assert conn.recv_all() == []
        assert guard.counts["unknown_unverified"] == 1
    finally:
        conn.close()
        peer.close()


def test_replayed_frames_are_rejected() -> None:
    mav, guard = _parser(KEY)
    enc = _signer(KEY, NOW_TS + 10)
    first = _hb().pack(enc)
    second = _hb().pack(enc)
    assert _accepted(mav, first) == ["HEARTBEAT"]
    assert _accepted(mav, first) == []  # the same frame again
    assert guard.counts["replay"] == 1
    assert _accepted(mav, second) == ["HEARTBEAT"]  # the next genuine one still passes
    assert _accepted(mav, first) == []  # older than the stream's last
    assert guard.counts["replay"] == 2
    # A new stream more than a minute behind our own timestamp: refused.
    old = _signer(KEY, NOW_TS - 61 * signing.TICKS_PER_S, sysid=5)
    assert _accepted(mav, _hb().pack(old)) == []
    assert guard.counts["old_stream"] == 1
    recent = _signer(KEY, NOW_TS - 59 * signing.TICKS_PER_S, sysid=6)
    assert _accepted(mav, _hb().pack(recent)) == ["HEARTBEAT"]


def _forged_huge(ts: int) -> bytes:
    """A frame from the autopilot's stream with a huge timestamp and a bad signature (the
    forger has no key: a random 6-byte tag)."""
    enc = _signer(b"\x55" * 32, ts)
    return _hb(11).pack(enc)


def test_a_forged_huge_timestamp_does_not_lock_out_the_genuine_stream() -> None:
    huge = 2**48 - 2
    genuine = _signer(KEY, NOW_TS + 100)
    # pymavlink alone: the forged frame's timestamp is stored before the signature is
    # compared, so every later genuine frame of the stream is "old" (the bug guarded against).
    plain = mav2.MAVLink(None)
    plain.robust_parsing = True
    plain.signing.secret_key = KEY
    plain.signing.timestamp = NOW_TS
    plain.signing.allow_unsigned_callback = lambda _mav, _id: False
    assert _accepted(plain, _hb().pack(genuine)) == ["HEARTBEAT"]
    assert _accepted(plain, _forged_huge(huge)) == []
    assert _accepted(plain, _hb().pack(genuine)) == []  # locked out
    # With the guard: refused as a bad signature, nothing moves, the stream carries on.
    genuine = _signer(KEY, NOW_TS + 100)
    mav, guard = _parser(KEY)
    assert _accepted(mav, _hb().pack(genuine)) == ["HEARTBEAT"]
    before = guard.timestamp
    assert _accepted(mav, _forged_huge(huge)) == []
    after_forgery = (guard.timestamp, mav.signing.timestamp, guard.streams[(3, 1, 1)])
    for _ in range(3):
        assert _accepted(mav, _hb().pack(genuine)) == ["HEARTBEAT"]
    assert guard.counts["bad_signature"] == 1
    assert after_forgery == (before, before, NOW_TS + 100)  # nothing moved
    # A forged frame opening a new stream does not create it either.
    assert _accepted(mav, _hb().pack(_signer(b"\x55" * 32, huge, sysid=9))) == []
    assert (3, 9, 1) not in guard.streams


def test_verified_timestamps_move_ours_up_to_a_bound() -> None:
    mav, guard = _parser(KEY)
    ahead = NOW_TS + 3600 * signing.TICKS_PER_S
    assert _accepted(mav, _hb().pack(_signer(KEY, ahead))) == ["HEARTBEAT"]
    assert guard.timestamp == ahead == mav.signing.timestamp  # the spec: follow the larger
    absurd = clock_timestamp(WALL_S) + FOLLOW_AHEAD_MAX + 1
    assert _accepted(mav, _hb().pack(_signer(KEY, absurd, sysid=4))) == ["HEARTBEAT"]
    assert guard.timestamp == ahead and guard.counts["follow_refused"] == 1
    # our own outgoing frames continue from the followed timestamp
    out = _hb().pack(mav)
    assert _verify(out, KEY)[1] == ahead


def test_the_guard_outlives_a_reopened_transport() -> None:
    """A serial device that comes back is a new pymavlink object: the stream table and the
    timestamp carry over, so a frame seen before the reopen is still a replay after it."""
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    guard = SignatureGuard(KEY, 1, NOW_TS, wall_clock=lambda: WALL_S)
    conn = MavConnection(
        f"udpout:127.0.0.1:{peer.getsockname()[1]}", source_system=1, signing=guard
    )
    try:
        raw = _hb().pack(_signer(KEY, NOW_TS + 50))
        for expect in (["HEARTBEAT"], []):
            conn.send(heartbeat_message())
            _recv(peer)
            peer.sendto(raw, ("127.0.0.1", conn.conn.port.getsockname()[1]))
            select.select([conn.conn.port], [], [], 2.0)
            assert [m.get_type() for m in conn.recv_all()] == expect
            ts_before = guard.timestamp
            conn.reopen()
            assert conn.conn.mav.signing.timestamp >= ts_before
            assert conn.conn.mav.check_signature == guard.check_signature
        assert guard.counts["replay"] == 1
    finally:
        conn.close()
        peer.close()


# -- the timestamp store ------------------------------------------------------------------------


def test_timestamp_store_round_trip_atomic_and_corrupt(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    store = TimestampStore(tmp_path / "state" / "ts")
    with caplog.at_level(logging.WARNING):
        assert store.load() is None  # missing: a warning, the clock is used
    assert "missing" in caplog.text
    assert store.save(123456789)
    assert store.load() == 123456789
    assert sorted(p.name for p in store.path.parent.iterdir()) == ["ts"]  # no tmp left
    assert store.path.read_text() == "123456789\n"
    store.path.write_text("12345\x00garbage")
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        assert store.load() is None
    assert "corrupt" in caplog.text
    store.path.write_text(str(2**48))  # beyond 48 bits
    assert store.load() is None
    # restart rule: max(stored + 1 min, clock)
    assert start_timestamp(None, NOW_TS) == NOW_TS
    assert start_timestamp(NOW_TS, NOW_TS) == NOW_TS + RESTORE_MARGIN
    assert start_timestamp(NOW_TS - 10 * RESTORE_MARGIN, NOW_TS) == NOW_TS


def test_a_crash_during_save_leaves_the_old_value(tmp_path: Path, monkeypatch: Any) -> None:
    store = TimestampStore(tmp_path / "ts")
    store.save(1000)

    def boom(*_a: Any) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(signing.os, "replace", boom)
    assert not store.save(2000)
    assert store.load() == 1000


def _signed_config(tmp_path: Path, port: int, **link: Any) -> Any:
    key_file = tmp_path / "key"
    if not key_file.exists():
        key_file.write_text(KEY.hex() + "\n")
        key_file.chmod(0o400)
    return parse_config(
        {
            "link": {
                "autopilot": f"udpout:127.0.0.1:{port}",
                "autopilot_sysid": 1,
                "signing_key_file": str(key_file),
                "signing_state_file": str(tmp_path / "state" / "signing-ts"),
                "signing_link_id": 4,
                **link,
            },
            "vehicle": {"profile": "ardupilot", "airspeed_m_s": 20.0, "r_min_m": 60.0},
            "target": {"sysid": 2},
            "output": {"style": "rates", "rate_hz": 20.0},
            "origin": {
                "lat_deg": ORIGIN.origin_lat_deg,
                "lon_deg": ORIGIN.origin_lon_deg,
                "alt_m": ORIGIN.origin_alt_m,
            },
        }
    )


def test_daemon_signs_drops_spoofed_frames_persists_and_never_logs_the_key(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """The daemon wired with signing, driven one iteration at a time: its frames are signed,
    a signed GUIDED heartbeat is believed, an unsigned and a wrongly signed LOITER one are not;
    the timestamp is saved at start and at exit and restored past both; the key's bytes and
    hex appear in no log line."""
    fake = FakeAutopilot(custom_mode=15)
    cfg = _signed_config(tmp_path, fake.port)
    wall = [WALL_S]
    caplog.set_level(logging.DEBUG)
    daemon = Daemon(cfg, core_factory=ScriptedCore, wall_clock=lambda: wall[0])
    core = daemon.core
    assert isinstance(core, ScriptedCore)
    daemon.open()
    try:
        store = daemon.signing_store
        assert store is not None and store.load() == NOW_TS  # saved at start
        daemon.iterate()  # our first heartbeat (the sysid is configured)
        fake.wait_for_peer()
        assert fake.raw_first is not None
        assert _verify(fake.raw_first, KEY)[0] == 4  # link.signing_link_id
        good = _signer(KEY, NOW_TS + 1000, link_id=0)
        fake.send(mav2.MAVLink_attitude_message(fake.time_boot_ms(), 0, 0, 1.57, 0, 0, 0), good)
        fake.send(_hb(15), good)
        for _ in range(3):
            daemon.iterate()
        assert core.status is not None and core.status.mode == "GUIDED"
        fake.send(_hb(12), mav2.MAVLink(None, srcSystem=1, srcComponent=1))  # unsigned
        fake.send(_hb(12), _signer(bytes(reversed(KEY)), NOW_TS + 2000))  # wrong key
        forged = _signer(b"\x00" * 31 + b"\x01", 2**48 - 5, link_id=0)  # the genuine stream's
        fake.send(_hb(12), forged)  # key (link 0, 1/1) with a huge stamp, no valid signature
        for _ in range(3):
            daemon.iterate()
        assert core.status.mode == "GUIDED"  # no LOITER heartbeat got through
        fake.send(_hb(12), good)  # the genuine stream is not locked out by the forgery
        for _ in range(3):
            daemon.iterate()
        assert core.status.mode == "LOITER"
        counts = daemon.signing_counts()
        assert counts["accepted"] == 3 and counts["unsigned"] == 1
        assert counts["bad_signature"] == 2
        fake.pump_in()
        assert fake.received and all(m.get_type() != "BAD_DATA" for m in fake.received)
        wall[0] = WALL_S - 3600.0  # the clock goes back an hour before the exit
    finally:
        daemon.close()
        daemon._log_summary()
        fake.close()
    saved = TimestampStore(tmp_path / "state" / "signing-ts").load()
    assert saved is not None and saved >= NOW_TS + 1000  # followed the verified stamp
    again = Daemon(cfg, core_factory=ScriptedCore, wall_clock=lambda: WALL_S - 3600.0)
    ap_guard, _ = again._setup_signing()
    assert ap_guard is not None and ap_guard.timestamp == saved + RESTORE_MARGIN
    text = caplog.text
    assert "signing: accepted 3, bad_signature 2, unsigned 1" in text
    for needle in (KEY.hex(), KEY.hex().upper(), repr(KEY), KEY.decode("latin-1")):
        assert needle not in text
    assert KEY.hex() not in repr(ap_guard)


def test_daemon_saves_the_timestamp_every_30_s_and_after_a_followed_jump(tmp_path: Path) -> None:
    mono, wall = [100.0], [WALL_S]
    daemon = Daemon(
        _signed_config(tmp_path, 9),
        core_factory=ScriptedCore,
        monotonic=lambda: mono[0],
        wall_clock=lambda: wall[0],
    )
    daemon.open()
    try:
        store = daemon.signing_store
        assert store is not None and store.saves == 1  # at start
        for dt_s, saves in ((10.0, 1), (19.0, 1), (1.5, 2), (29.0, 2), (1.5, 3)):
            mono[0] += dt_s
            wall[0] += dt_s
            daemon._signing_housekeeping(mono[0])
            assert store.saves == saves, (dt_s, saves)
        # saved at the clock (pymavlink alone would have added 1 per frame sent)
        assert store.load() == clock_timestamp(wall[0])
        # a verified peer's stamp followed far ahead: saved at once, not 30 s later
        guard = daemon.signing[0]
        jumped = guard.timestamp + RESTORE_MARGIN
        guard._set_timestamp(jumped)
        mono[0] += 0.1
        daemon._signing_housekeeping(mono[0])
        assert store.saves == 4 and store.load() == jumped
    finally:
        daemon.close()
    assert store.saves == 5


# -- the key file and the config keys -------------------------------------------------------


def test_key_file_formats(tmp_path: Path) -> None:
    raw = tmp_path / "raw"
    raw.write_bytes(KEY)
    raw.chmod(0o400)
    assert load_key(str(raw)) == KEY
    hexed = tmp_path / "hex"
    hexed.write_text("  " + KEY.hex().upper() + "\n")
    hexed.chmod(0o400)
    assert load_key(str(hexed)) == KEY
    # a raw key that happens to end in a newline byte is still 32 raw bytes
    nl = tmp_path / "nl"
    nl.write_bytes(KEY[:31] + b"\n")
    nl.chmod(0o400)
    assert load_key(str(nl)) == KEY[:31] + b"\n"


@pytest.mark.parametrize(
    ("content", "why"),
    [
        (KEY[:31], "exactly 32 raw bytes or 64 hex"),
        (KEY + b"\n", "exactly 32 raw bytes or 64 hex"),
        (KEY.hex()[:63].encode(), "exactly 32 raw bytes or 64 hex"),
        (("zz" + KEY.hex()[2:]).encode(), "exactly 32 raw bytes or 64 hex"),
        (b"correct horse battery staple", "exactly 32 raw bytes or 64 hex"),
        (bytes(32), "all-zero"),
    ],
    ids=["31 bytes", "32 bytes + newline", "63 hex", "non-hex", "a passphrase", "all zero"],
)
def test_bad_key_files_are_refused_without_their_content(
    tmp_path: Path, content: bytes, why: str
) -> None:
    path = tmp_path / "key"
    path.write_bytes(content)
    with pytest.raises(SigningError) as err:
        load_key(str(path))
    text = str(err.value)
    assert why in text and "link.signing_key_file" in text and str(path) in text
    for needle in (KEY.hex()[:16], KEY[:8].hex(), "horse", repr(content)[:20]):
        assert needle not in text


def test_missing_and_loose_key_files(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    with pytest.raises(SigningError, match=r"link.signing_key_file: cannot read the key file"):
        load_key(str(tmp_path / "absent"))
    with pytest.raises(SigningError, match=r"cannot read the key file .*: Is a directory"):
        load_key(str(tmp_path))
    with pytest.raises(SigningError, match=r"/dev/zero \(256 bytes\) must hold exactly 32"):
        load_key("/dev/zero")  # read bounded: no hang, no memory blow-up
    loose = tmp_path / "loose"
    loose.write_bytes(KEY)
    loose.chmod(0o644)
    with caplog.at_level(logging.WARNING):
        assert load_key(str(loose)) == KEY  # a warning, not a refusal (docs/operations.md)
    assert "mode 0644" in caplog.text and str(loose) in caplog.text


def test_systemd_credential_and_state_directory(tmp_path: Path) -> None:
    cred = tmp_path / "creds"
    cred.mkdir()
    (cred / "mavlink-signing-key").write_bytes(KEY)
    (cred / "mavlink-signing-key").chmod(0o400)
    env = {"CREDENTIALS_DIRECTORY": str(cred), "STATE_DIRECTORY": str(tmp_path / "state")}
    assert load_key("credential:mavlink-signing-key", env) == KEY
    assert load_key("$CREDENTIALS_DIRECTORY/mavlink-signing-key", env) == KEY
    assert load_key("${CREDENTIALS_DIRECTORY}/mavlink-signing-key", env) == KEY
    with pytest.raises(SigningError, match=r"needs \$CREDENTIALS_DIRECTORY.*LoadCredential"):
        load_key("credential:mavlink-signing-key", {})
    assert state_path(None, env) == tmp_path / "state" / "mavlink-signing-timestamp"
    assert state_path("$STATE_DIRECTORY/ts", env) == tmp_path / "state" / "ts"
    assert state_path("/x/ts", {}) == Path("/x/ts")
    with pytest.raises(SigningError, match=r"link.signing_state_file = null needs"):
        state_path(None, {})


@pytest.mark.parametrize(
    ("link", "target", "message"),
    [
        ({"signing_link_id": 3}, {}, "link.signing_link_id = 3 needs link.signing_key_file"),
        (
            {"signing_state_file": "/var/lib/x"},
            {},
            "link.signing_state_file = '/var/lib/x' needs link.signing_key_file",
        ),
        (
            {"signing_unsigned_target_link": True},
            {"link": "udpin:127.0.0.1:14600"},
            "link.signing_unsigned_target_link = True needs link.signing_key_file",
        ),
        (
            {"signing_key_file": "/k", "signing_unsigned_target_link": True},
            {},
            "needs a separate target.link",
        ),
        ({"signing_key_file": "/k", "signing_link_id": 0}, {}, "out of range"),
        ({"signing_key_file": "/k", "signing_link_id": 255}, {}, "out of range"),
    ],
)
def test_signing_config_errors(link: dict[str, Any], target: dict[str, Any], message: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_config({"link": link, "target": target})
    assert message in str(err.value)


def test_signing_config_is_accepted(tmp_path: Path) -> None:
    cfg = parse_config(
        {
            "link": {
                "signing_key_file": "credential:mavlink-signing-key",
                "signing_unsigned_target_link": True,
            },
            "target": {"link": "udpin:127.0.0.1:14600"},
        }
    )
    assert cfg.link.signing_key_file == "credential:mavlink-signing-key"
    assert cfg.link.signing_link_id is None and cfg.link.signing_state_file is None


def test_signing_with_px4_is_warned_about() -> None:
    from companion.config import config_warnings

    px4 = {"vehicle": {"profile": "px4"}, "output": {"style": "path"}}
    assert config_warnings(parse_config(px4)) == []
    signed = config_warnings(parse_config({**px4, "link": {"signing_key_file": "/k"}}))
    assert len(signed) == 1 and "drop every PX4 frame" in signed[0]


def test_daemon_refuses_a_bad_key_file_naming_the_key_not_its_content(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from companion.app.daemon import run

    bad = tmp_path / "key"
    bad.write_text(KEY.hex()[:40])
    cfg = _signed_config(tmp_path, 9, signing_key_file=str(bad))
    logs = tmp_path / "logs"
    with caplog.at_level(logging.DEBUG):
        assert run(cfg, log_dir=logs, core_factory=ScriptedCore) == 2  # refused, as a config
    assert not logs.exists()  # the key is read before any log file is made
    assert "link.signing_key_file" in caplog.text and str(bad) in caplog.text
    assert KEY.hex()[:40] not in caplog.text and KEY.hex()[:8] not in caplog.text


def test_daemon_refuses_a_state_file_that_is_a_directory(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Its timestamp could never be saved: a restart would reuse timestamps (replays)."""
    from companion.app.daemon import run

    (tmp_path / "state").mkdir()
    cfg = _signed_config(tmp_path, 9, signing_state_file=str(tmp_path / "state"))
    with caplog.at_level(logging.DEBUG):
        assert run(cfg, core_factory=ScriptedCore) == 2
    assert f"link.signing_state_file = {str(tmp_path / 'state')!r}" in caplog.text
    assert "is a directory" in caplog.text and not list((tmp_path / "state").iterdir())


def test_a_credential_without_its_directory_is_named_as_written() -> None:
    with pytest.raises(SigningError) as err:
        load_key("credential:signing-key", env={})
    assert "link.signing_key_file = 'credential:signing-key' needs $CREDENTIALS_DIRECTORY" in str(
        err.value
    )
