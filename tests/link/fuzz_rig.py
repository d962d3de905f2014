"""The daemon's receive path as a fuzz target (issue 11 "Hostile input").

Bytes go where a UDP datagram goes in the daemon: into a pymavlink port configured as
``companion/link/connection.py`` configures it (MAVLink 2, ardupilotmega, ``robust_parsing``),
read by the real :class:`~companion.link.connection.MavConnection.recv_all`, decoded by the real
:class:`~companion.link.decode.LinkDecoder` and handed by the real
:class:`~companion.app.daemon.Daemon` to the real core; what the core decides goes through the
real encoder and :func:`~companion.link.guard.check_outgoing`. Only the transport is replaced (a
queue of datagrams, a list of written frames) and the clock (a number the rig advances).

The daemon boundary is :meth:`Daemon.iterate`: one loop iteration. The invariants per input:

- ``escapes``: no exception leaves ``iterate`` (the daemon would exit);
- ``parser_failures``: ``recv_all`` never catches one either (it would take a parser exception
  for a broken transport and reopen the link, losing a serial port for a second);
- ``nonfinite_estimator`` / ``nonfinite_vehicle``: every ``TargetEstimator.update`` argument
  and every vehicle sample handed to the core is finite;
- ``nonfinite_sent``: every float field of every message sent is finite (the one exception is
  DO_ORBIT's param2 / param3, whose NaN means "the autopilot's default" in MAVLink);
- ``disallowed_sent``: every message sent is in :func:`companion.link.guard.allowed_types`.

Hangs are bounded by construction (each input is a bounded number of datagrams and loop
iterations); ``bench/bench_fuzz.py`` also times each input.
"""

from __future__ import annotations

import errno
import gzip
import math
import os
import random
import struct
from collections import Counter, deque
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import yaml

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.app.daemon import Daemon
from companion.config import Config, parse_config
from companion.core import ENGAGED
from companion.link.connection import MavConnection
from companion.link.guard import allowed_types
from companion.link.modes import px4_custom_mode

REPO = Path(__file__).resolve().parents[2]
DATA = Path(__file__).parent / "data"
CORPUS_DIR = DATA / "fuzz_corpus"
TLOG = DATA / "px4_v1_16_sih_restart.tlog.gz"
ORIGIN = (47.0, 8.0, 500.0)
AUTOPILOT = (1, 1)
TARGET = (2, 1)
# Every shipped flying config: both profiles, every output style.
CONFIGS = (
    "ardupilot_hale_time_optimal_rates.yaml",
    "ardupilot_hale_waypoints.yaml",
    "ardupilot_hale_autopilot_loiter.yaml",
    "px4_hale_path.yaml",
    "px4_hale_autopilot_loiter.yaml",
    "px4_male_lyapunov3d.yaml",
)
# The float fields a message may carry as NaN on purpose (MAVLink "use the default").
_NAN_ALLOWED = {("COMMAND_INT", 34): ("param2", "param3")}
MAV_CMD_DO_ORBIT = 34
_HEADER_V2 = struct.Struct("<BBBBBBBHB")  # magic len incompat compat seq sys comp msgid(24 bit)


def fuzz_config(name: str) -> Config:
    """A shipped config with its link replaced (the rig is the transport) and no log dir."""
    data: dict[str, Any] = yaml.safe_load((REPO / "configs" / name).read_text())
    data["link"] = {"autopilot": "udpout:127.0.0.1:9", "autopilot_sysid": AUTOPILOT[0]}
    data.setdefault("log", {}).pop("dir", None)
    # The rig's aircraft circles whatever it is told (ReceiveRig._vehicle_datagrams): the
    # envelope monitor would trip on the clean stream and latch the daemon out of the engaged
    # paths the fuzz is for.
    data.setdefault("envelope", {})["enabled"] = False
    return parse_config(data, source=f"fuzz:{name}")


class _InboxPort:
    """A non-blocking UDP socket's ``recvfrom`` over the rig's inbox, one datagram a call."""

    def __init__(self, inbox: deque[bytes]) -> None:
        self.inbox = inbox

    def recvfrom(self, n: int) -> tuple[bytes, tuple[str, int]]:
        if not self.inbox:
            raise BlockingIOError(errno.EAGAIN, "Resource temporarily unavailable")
        return self.inbox.popleft(), ("127.0.0.1", 14550)

    def close(self) -> None:
        pass


class FeedFile(mavutil.mavudp):  # type: ignore[misc]
    """A pymavlink UDP port fed by hand: :class:`MavConnection` reads it as any UDP link, with
    its ``DatagramReader`` (``port.recvfrom``, one datagram a call); ``write`` keeps the
    frames. No socket is opened."""

    def __init__(self, source_system: int, source_component: int) -> None:
        self.inbox: deque[bytes] = deque()
        self.outbox: list[bytes] = []
        self.port = _InboxPort(self.inbox)
        self.udp_server = False
        self.broadcast = False
        self.last_address = None
        self.clients: set[Any] = set()
        self.clients_last_alive: dict[Any, float] = {}
        self.timeout = 0
        self.resolved_destination_addr = None
        mavutil.mavfile.__init__(
            self, None, "fuzz", source_system=source_system, source_component=source_component
        )

    def write(self, buf: bytes) -> None:
        self.outbox.append(bytes(buf))

    def close(self) -> None:
        pass


class FeedConnection(MavConnection):
    """:class:`MavConnection` over a :class:`FeedFile`; records every message it sends."""

    def __init__(self, **kwargs: Any) -> None:
        self.sent_msgs: list[Any] = []
        super().__init__("fuzz", **kwargs)

    def open(self) -> None:
        os.environ["MAVLINK20"] = "1"
        mavutil.set_dialect("ardupilotmega")
        conn = FeedFile(self.source_system, self.source_component)
        if float(conn.WIRE_PROTOCOL_VERSION) < 2.0:
            raise RuntimeError("pymavlink did not load the MAVLink 2 dialect")
        conn.mav.robust_parsing = True  # as MavConnection.open
        self.conn = conn
        self._broken = False

    def fileno(self) -> int | None:
        return None

    def send(self, msg: Any) -> bytes:
        buf = super().send(msg)
        self.sent_msgs.append(msg)
        return buf


class _FuzzDaemon(Daemon):
    def _wait(self, timeout_s: float) -> None:
        """No select, no sleep: the rig's clock advances only when the rig says so."""


def _finite_fields(msg: Any) -> list[str]:
    """Names of the float fields of ``msg`` that are not finite (allowed NaNs excepted)."""
    mtype = msg.get_type()
    allowed: tuple[str, ...] = ()
    if mtype == "COMMAND_INT":
        allowed = _NAN_ALLOWED.get((mtype, int(msg.command)), ())
    bad = []
    for name in msg.get_fieldnames():
        v = getattr(msg, name)
        values = v if isinstance(v, (list, tuple)) else [v]
        for x in values:
            if isinstance(x, float) and not math.isfinite(x) and name not in allowed:
                bad.append(name)
    return bad


class ReceiveRig:
    """One daemon (one config) engaged on a clean stream, into which fuzzed datagrams go."""

    def __init__(self, config_name: str = CONFIGS[0], *, warmup_s: float = 4.0) -> None:
        self.config_name = config_name
        self.config = fuzz_config(config_name)
        cfg = self.config
        self.mono_s = 10.0
        self.daemon = _FuzzDaemon(cfg, log_dir=None, monotonic=lambda: self.mono_s)
        self.conn = FeedConnection(
            source_system=AUTOPILOT[0],
            source_component=cfg.link.source_compid,
            on_packet=lambda raw, sent: None,
            name="autopilot",
        )
        self.daemon.autopilot = self.conn
        self.counts: Counter[str] = Counter()
        self._rng = random.Random(config_name)
        self.findings: list[str] = []
        self._spy()
        self.profile = cfg.vehicle.profile
        self.style = cfg.output.style
        self.allowed = allowed_types(self.profile, self.style)
        if self.profile == "ardupilot":
            self._hb_autopilot, self._hb_mode = 3, 15  # ArduPilotMega, GUIDED
        elif self.style == "autopilot-loiter":
            self._hb_autopilot, self._hb_mode = 12, px4_custom_mode(4, 3)  # PX4 AUTO.LOITER
        else:
            self._hb_autopilot, self._hb_mode = 12, px4_custom_mode(6)  # PX4 OFFBOARD
        self.enc = mav2.MAVLink(None, srcSystem=AUTOPILOT[0], srcComponent=AUTOPILOT[1])
        self.tenc = mav2.MAVLink(None, srcSystem=TARGET[0], srcComponent=TARGET[1])
        self._boot0_ms = 100_000
        self._next_stream_s = self.mono_s
        self._next_hb_s = self.mono_s
        self._next_target_s = self.mono_s
        self._next_home_s = self.mono_s
        self._heading = 0.0
        self._pos_en_m = [-200.0, 0.0]
        self.period_s = 0.1  # the clean vehicle stream: 10 Hz
        # Faster than an autopilot's 1 Hz: spoofed heartbeats from the pinned ids disengage the
        # daemon (they are believed: issue 11 "Spoofing" is signing's job), and a quick return
        # to the engaged state keeps the fuzz reaching the setpoint paths.
        self.heartbeat_period_s = 0.2
        self.run_clean(warmup_s)

    # -- spies ------------------------------------------------------------------------------
    def _spy(self) -> None:
        core: Any = self.daemon.core
        est = core.estimator
        update = est.update
        on_vehicle = core.on_vehicle

        def spied_update(t_s: float, pos: Any, vel: Any = None, *a: Any, **k: Any) -> Any:
            vals = [t_s, *np.ravel(pos)] + ([] if vel is None else list(np.ravel(vel)))
            if not all(math.isfinite(float(v)) for v in vals):
                self._find("nonfinite_estimator", f"estimator.update({t_s}, {pos}, {vel})")
            return update(t_s, pos, vel, *a, **k)

        def spied_vehicle(s: Any) -> None:
            arrays = [s.pos_enu_m, s.vel_enu_m_s]
            if s.body_to_enu is not None:
                arrays.append(s.body_to_enu)
            scalars = [s.t_s, s.heading_rad, s.airspeed_m_s]
            if not (
                all(math.isfinite(v) for v in scalars)
                and all(np.all(np.isfinite(a)) for a in arrays)
            ):
                self._find("nonfinite_vehicle", repr(s))
            on_vehicle(s)

        est.update = spied_update
        core.on_vehicle = spied_vehicle

    def _find(self, kind: str, detail: str) -> None:
        self.counts[kind] += 1
        if len(self.findings) < 20:
            self.findings.append(f"{kind}: {detail}")

    # -- the clean stream -------------------------------------------------------------------
    def _boot_ms(self) -> int:
        return self._boot0_ms + round((self.mono_s - 10.0) * 1000.0)

    def clean_datagrams(self) -> list[bytes]:
        """What a healthy autopilot and target have sent by now (each due message once)."""
        out: list[bytes] = []
        t = self.mono_s
        if t >= self._next_hb_s:
            hb = mav2.MAVLink_heartbeat_message(1, self._hb_autopilot, 128 | 1, self._hb_mode, 4, 3)
            out.append(hb.pack(self.enc))
            self._next_hb_s += self.heartbeat_period_s
        if t >= self._next_home_s:
            home = mav2.MAVLink_home_position_message(
                round(ORIGIN[0] * 1e7), round(ORIGIN[1] * 1e7), round(ORIGIN[2] * 1e3),
                0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
            )  # fmt: skip
            out.append(home.pack(self.enc))
            self._next_home_s += 2.0
        if t >= self._next_target_s:
            # a stationary target 300 m east, 250 m north of the origin
            lat = round((ORIGIN[0] + 250.0 / 111_320.0) * 1e7)
            lon = round((ORIGIN[1] + 300.0 / 75_900.0) * 1e7)
            if self.config.target.source == "follow_target":
                tgt = mav2.MAVLink_follow_target_message(
                    self._boot_ms(), 3, lat, lon, ORIGIN[2], [0.0] * 3, [0.0] * 3,
                    [1.0, 0, 0, 0], [0.0] * 3, [0.0] * 3, 0,
                )  # fmt: skip
            else:
                tgt = mav2.MAVLink_global_position_int_message(
                    self._boot_ms(), lat, lon, round(ORIGIN[2] * 1e3), 0, 0, 0, 0, 65535
                )
            out.append(tgt.pack(self.tenc))
            self._next_target_s += 0.5
        if t >= self._next_stream_s:
            out += self._vehicle_datagrams()
            self._next_stream_s += self.period_s
        return out

    def _vehicle_datagrams(self) -> list[bytes]:
        """ATTITUDE, VFR_HUD, GLOBAL_POSITION_INT of an aircraft circling at 20 m/s, 0.05 rad/s."""
        v = 20.0
        w = 0.05
        roll_frd = -math.atan(v * w / 9.80665)
        self._heading += w * self.period_s
        self._pos_en_m[0] += v * math.cos(self._heading) * self.period_s
        self._pos_en_m[1] += v * math.sin(self._heading) * self.period_s
        e_m, n_m = self._pos_en_m
        boot = self._boot_ms()
        yaw = math.pi / 2 - self._heading
        lat = ORIGIN[0] + n_m / 111_320.0
        lon = ORIGIN[1] + e_m / 75_900.0
        ve_cm_s, vn_cm_s = v * 100 * math.cos(self._heading), v * 100 * math.sin(self._heading)
        return [
            mav2.MAVLink_attitude_message(boot, roll_frd, 0.0, yaw, 0.0, 0.0, -w).pack(self.enc),
            mav2.MAVLink_vfr_hud_message(v, v, 0, 50, 600.0, 0.0).pack(self.enc),
            mav2.MAVLink_global_position_int_message(
                boot, round(lat * 1e7), round(lon * 1e7), 600_000, 100_000, round(vn_cm_s),
                round(ve_cm_s), 0, round(math.degrees(yaw) * 100) % 36000,
            ).pack(self.enc),
        ]  # fmt: skip

    def run_clean(self, seconds: float, dt_s: float = 0.01) -> None:
        end = self.mono_s + seconds
        while self.mono_s < end:
            self.mono_s += dt_s
            self.feed(self.clean_datagrams())

    # -- fuzzing ----------------------------------------------------------------------------
    def feed(self, datagrams: Iterable[bytes]) -> None:
        """Deliver ``datagrams`` and run one loop iteration per datagram (and one more)."""
        for d in datagrams:
            self._deliver(d)
            self._iterate()
        self._iterate()

    def _deliver(self, d: bytes) -> None:
        if self.conn.conn is None:  # a parser exception closed it: reopen, count it once
            self.conn.open()
        self.conn.conn.inbox.append(bytes(d))

    def _iterate(self) -> None:
        failures = self.conn.failures
        sent0 = len(self.conn.sent_msgs)
        try:
            self.daemon.iterate()
        except Exception as exc:  # the daemon boundary: anything here would end the run
            self._find("escapes", f"{type(exc).__name__}: {exc}")
        if self.conn.failures != failures:
            self._find("parser_failures", f"recv_all caught a failure (#{self.conn.failures})")
            self.conn.open()
        for m in self.conn.sent_msgs[sent0:]:
            self.counts["sent"] += 1
            if m.get_type() not in self.allowed:
                self._find("disallowed_sent", m.get_type())
            bad = _finite_fields(m)
            if bad:
                self._find("nonfinite_sent", f"{m.get_type()} {bad}: {m}")
        del self.conn.sent_msgs[:]
        if self.conn.conn is not None:
            del self.conn.conn.outbox[:]

    def fuzz(self, datagrams: Iterable[bytes], dt_s: float = 0.005, restamp_p: float = 0.0) -> None:
        """Interleave fuzzed ``datagrams`` with the clean stream, ``dt_s`` of clock apart; a
        fraction ``restamp_p`` of the clock-source frames carry the current stamp."""
        for d in datagrams:
            self.mono_s += dt_s
            if restamp_p > 0.0 and self._rng.random() < restamp_p:
                late_ms = self._rng.randrange(50) if d[5:7] == bytes(AUTOPILOT) else 0
                d = restamp(d, self._boot_ms() - late_ms)
            self.feed([*self.clean_datagrams(), d])
            self.counts["inputs"] += 1
            if self.daemon.state in ENGAGED:
                self.counts["inputs_engaged"] += 1

    def bad(self) -> dict[str, int]:
        """The invariant counters (all must be 0)."""
        keys = (
            "escapes",
            "parser_failures",
            "nonfinite_estimator",
            "nonfinite_vehicle",
            "nonfinite_sent",
            "disallowed_sent",
        )
        return {k: self.counts[k] for k in keys}

    @property
    def steps(self) -> int:
        return self.daemon.steps


# -- frames ----------------------------------------------------------------------------------


def tlog_frames(path: Path = TLOG, limit_per_type: int = 8) -> list[bytes]:
    """Real frames of a PX4 v1.16 SIH tlog (8-byte stamp + frame per record), a few per type."""
    with gzip.open(path) as f:
        raw = f.read()
    parser = mav2.MAVLink(None)
    parser.robust_parsing = True
    per_type: Counter[str] = Counter()
    out: list[bytes] = []
    for m in parser.parse_buffer(raw) or []:
        t = m.get_type()
        if t == "BAD_DATA" or per_type[t] >= limit_per_type:
            continue
        per_type[t] += 1
        out.append(bytes(m.get_msgbuf()))
    return out


def generated_frames() -> list[bytes]:
    """Valid frames of every type the decoder reads, from the autopilot and from the target."""
    ap = mav2.MAVLink(None, srcSystem=AUTOPILOT[0], srcComponent=AUTOPILOT[1])
    tg = mav2.MAVLink(None, srcSystem=TARGET[0], srcComponent=TARGET[1])
    lat, lon = round(ORIGIN[0] * 1e7), round(ORIGIN[1] * 1e7)
    msgs = [
        mav2.MAVLink_heartbeat_message(1, 3, 129, 15, 4, 3),
        mav2.MAVLink_heartbeat_message(1, 12, 129, px4_custom_mode(6), 4, 3),
        mav2.MAVLink_global_position_int_message(
            101_000, lat, lon, 600_000, 100_000, 2000, 0, 0, 9000
        ),
        mav2.MAVLink_attitude_message(101_000, 0.1, 0.02, 1.0, 0.0, 0.0, 0.1),
        mav2.MAVLink_attitude_quaternion_message(
            101_000, 0.9, 0.1, 0.0, 0.4, 0.0, 0.0, 0.1, [0.0] * 4
        ),
        mav2.MAVLink_vfr_hud_message(20.0, 20.0, 90, 50, 600.0, 0.0),
        mav2.MAVLink_home_position_message(
            lat, lon, 500_000, 0.0, 0.0, 0.0, [1.0, 0, 0, 0], 0.0, 0.0, 0.0
        ),
        mav2.MAVLink_system_time_message(1_700_000_000_000_000, 101_000),
        mav2.MAVLink_local_position_ned_message(101_000, 1.0, 2.0, -100.0, 20.0, 0.0, 0.0),
        mav2.MAVLink_scaled_imu_message(101_000, 0, 0, -1000, 0, 0, 0, 0, 0, 0),
        mav2.MAVLink_scaled_pressure_message(101_000, 1013.0, 0.0, 2000),
        mav2.MAVLink_attitude_target_message(101_000, 0x80, [1.0, 0, 0, 0], 0.0, 0.0, 0.0, 0.5),
    ]  # fmt: skip
    out = [bytes(m.pack(ap)) for m in msgs]
    target_msgs = [
        mav2.MAVLink_global_position_int_message(
            101_000, lat + 20_000, lon, 500_000, 0, 100, 0, 0, 65535
        ),
        mav2.MAVLink_follow_target_message(
            101_000, 3, lat + 20_000, lon, 500.0, [1.0, 0.0, 0.0], [0.0] * 3, [1.0, 0, 0, 0],
            [0.0] * 3, [0.0] * 3, 0,
        ),
        mav2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3),
    ]  # fmt: skip
    out += [bytes(m.pack(tg)) for m in target_msgs]
    # MAVLink 1 frames of the same (the parser takes both)
    v1 = mav2.MAVLink(None, srcSystem=AUTOPILOT[0], srcComponent=AUTOPILOT[1])
    out += [bytes(m.pack(v1, force_mavlink1=True)) for m in msgs[:6]]
    return out


def reframe(
    msgid: int,
    payload: bytes,
    *,
    sysid: int = AUTOPILOT[0],
    compid: int = AUTOPILOT[1],
    seq: int = 0,
    incompat: int = 0,
    compat: int = 0,
    length: int | None = None,
    crc_extra: int | None = None,
    signature: bytes = b"",
) -> bytes:
    """A MAVLink 2 frame around ``payload`` with a valid CRC (the CRC_EXTRA of ``msgid``, or of
    nothing for an id the dialect does not know), so that a mutation reaches the decoder."""
    n = len(payload) if length is None else length & 0xFF
    header = _HEADER_V2.pack(
        0xFD, n, incompat & 0xFF, compat & 0xFF, seq & 0xFF, sysid & 0xFF, compid & 0xFF,
        msgid & 0xFFFF, (msgid >> 16) & 0xFF,
    )  # fmt: skip
    if crc_extra is None:
        known = mav2.mavlink_map.get(msgid & 0xFFFFFF)
        crc_extra = known.crc_extra if known is not None else 0
    crc = mav2.x25crc(header[1:] + payload + bytes([crc_extra & 0xFF])).crc
    return header + payload + struct.pack("<H", crc) + signature


def split_v2(frame: bytes) -> tuple[int, bytes, int, int, int] | None:
    """(msgid, payload, sysid, compid, incompat) of a MAVLink 2 frame, or None."""
    if len(frame) < 12 or frame[0] != 0xFD:
        return None
    n, incompat = frame[1], frame[2]
    msgid = frame[7] | (frame[8] << 8) | (frame[9] << 16)
    return msgid, bytes(frame[10 : 10 + n]), frame[5], frame[6], incompat


# Where time_boot_ms sits in the payload of the decoder's clock sources (decode.CLOCK_SOURCES).
_STAMP_OFFSET = {2: 8, 26: 0, 29: 0, 30: 0, 31: 0, 32: 0, 33: 0, 116: 0, 129: 0, 137: 0, 143: 0}


def restamp(frame: bytes, time_boot_ms: int) -> bytes:
    """``frame`` stamped ``time_boot_ms`` (CRC re-computed) if it is a CRC-valid clock-source
    frame of the autopilot or a target report; otherwise unchanged. A stale stamp is refused at
    the clock (``unconfirmed_time_base``), a repeated target stamp as a duplicate, before any
    field is looked at: restamped, a mutation reaches the decoder's field checks and the core."""
    parts = split_v2(frame)
    if parts is None:
        return frame
    msgid, payload, sysid, compid, incompat = parts
    if (sysid, compid) == AUTOPILOT and msgid in _STAMP_OFFSET:
        off, fmt = _STAMP_OFFSET[msgid], "<I"
    elif (sysid, compid) == TARGET and msgid in (33, 144):
        # the target's own stamp: only duplicates and reordering are judged by it
        off, fmt = 0, "<I" if msgid == 33 else "<Q"
    else:
        return frame
    n = len(payload)
    size = struct.calcsize(fmt)
    if n < off + size or len(frame) < 12 + n:
        return frame
    head = dict(sysid=sysid, compid=compid, seq=frame[4], incompat=incompat, compat=frame[3])
    if reframe(msgid, payload, **head) != frame[: 12 + n]:
        return frame  # a CRC failure stays one
    p = bytearray(payload)
    p[off : off + size] = struct.pack(fmt, time_boot_ms & 0xFFFFFFFF)
    return reframe(msgid, bytes(p), **head) + frame[12 + n :]


# -- mutations -------------------------------------------------------------------------------

# 32-bit patterns that poison a float (NaN, +-inf, huge, denormal) or an int (0, extremes).
_WORDS32 = (
    0x7FC00000, 0xFFC00000, 0x7F800000, 0xFF800000, 0x7F7FFFFF, 0xFF7FFFFF, 0x00000001,
    0x00000000, 0xFFFFFFFF, 0x80000000, 0x7FFFFFFF, 0x3F800000, 0x4B189680,
)  # fmt: skip
_WORDS16 = (0x0000, 0xFFFF, 0x8000, 0x7FFF, 0x00FF)
_DECODED_IDS = (0, 24, 30, 31, 32, 33, 74, 137, 144, 242, 2, 26, 29, 83, 85)


def _mutate_payload(p: bytearray, rng: random.Random) -> None:
    for _ in range(rng.randint(1, 4)):
        if not p:
            p.extend(rng.randbytes(rng.randint(1, 8)))
            continue
        kind = rng.randrange(6)
        i = rng.randrange(len(p))
        if kind == 0:  # a float / int32 field poisoned
            i -= i % 4
            p[i : i + 4] = struct.pack("<I", rng.choice(_WORDS32))
        elif kind == 1:
            i -= i % 2
            p[i : i + 2] = struct.pack("<H", rng.choice(_WORDS16))
        elif kind == 2:
            p[i] ^= 1 << rng.randrange(8)
        elif kind == 3:
            p[i] = rng.randrange(256)
        elif kind == 4:  # MAVLink 2 trims trailing zeros: a shorter payload is legal
            del p[rng.randrange(len(p)) :]
        else:
            p.extend(rng.randbytes(rng.randint(1, 64)))
    del p[255:]


def mutate(frame: bytes, rng: random.Random, corpus: list[bytes]) -> list[bytes]:
    """One fuzz input (one or more datagrams) derived from ``frame``."""
    kind = rng.randrange(10)
    parts = split_v2(frame)
    if kind <= 4 and parts is not None:  # CRC-correct re-framing: reaches the decoder
        msgid, payload, sysid, compid, incompat = parts
        p = bytearray(payload)
        _mutate_payload(p, rng)
        r = rng.random()
        if r < 0.15:  # another type's fields from these bytes
            msgid = rng.choice(_DECODED_IDS)
        elif r < 0.2:
            msgid = rng.randrange(1 << 24)  # mostly out of the dialect's range
        if rng.random() < 0.3:  # speak as the autopilot or the target
            sysid, compid = rng.choice((AUTOPILOT, TARGET, (42, 1), (1, 2), (255, 190)))
        length = None
        if rng.random() < 0.1:
            length = rng.randrange(256)  # a length field that lies
        signature = b""
        flags = incompat & ~1
        if rng.random() < 0.1:
            flags |= 1  # signed, with no key here
            signature = rng.randbytes(rng.choice((13, 13, 6, 0)))
        if rng.random() < 0.03:
            flags |= rng.choice((2, 4, 0x80))  # an unknown incompat flag
        return [
            reframe(
                msgid, bytes(p), sysid=sysid, compid=compid, seq=rng.randrange(256),
                incompat=flags, length=length, signature=signature,
            )
        ]  # fmt: skip
    b = bytearray(frame)
    if kind == 5:  # raw bit flips: CRC failures, framing
        for _ in range(rng.randint(1, 4)):
            if b:
                b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        return [bytes(b)]
    if kind == 6:  # truncated, or split across datagrams
        cut = rng.randrange(len(b) + 1)
        return [bytes(b[:cut])] if rng.random() < 0.5 else [bytes(b[:cut]), bytes(b[cut:])]
    if kind == 7:  # several frames in one datagram, garbage between
        other = rng.choice(corpus)
        return [bytes(b) + rng.randbytes(rng.randrange(4)) + other]
    if kind == 8:  # random bytes, sometimes behind a MAVLink magic
        junk = rng.randbytes(rng.randint(1, 300))
        return [bytes([rng.choice((0xFD, 0xFE))]) + junk if rng.random() < 0.5 else junk]
    # a header that promises more than comes
    return [bytes(b[:10]) + rng.randbytes(rng.randrange(8))]


def sweep_frames() -> list[bytes]:
    """Every generated MAVLink 2 frame with one field poisoned at a time: each aligned 32-bit
    word set to each of the poison words, each 16-bit word to each 16-bit one (zero-padded to
    the full payload). Systematic where :func:`mutate` is random; the FOLLOW_TARGET crasher
    (a finite 3.4e38 m/s velocity) was found this way."""
    out = []
    for f in generated_frames():
        parts = split_v2(f)
        if parts is None:
            continue
        msgid, payload, sysid, compid, _ = parts
        full = bytes(payload) + bytes(max(0, mav2.mavlink_map[msgid].unpacker.size - len(payload)))
        for off in range(0, len(full) - 1, 2):
            words = [struct.pack("<H", w) for w in _WORDS16]
            if off % 4 == 0 and off + 4 <= len(full):
                words = [struct.pack("<I", w) for w in _WORDS32] + words
            for w in words:
                p = full[:off] + w + full[off + len(w) :]
                out.append(reframe(msgid, p, sysid=sysid, compid=compid))
    return out


def base_corpus() -> list[bytes]:
    return tlog_frames() + generated_frames()


def _by_type(corpus: list[bytes]) -> list[list[bytes]]:
    groups: dict[tuple[int, int], list[bytes]] = {}
    for f in corpus:
        key = (f[0], f[7] | (f[8] << 8) | (f[9] << 16)) if f[0] == 0xFD else (f[0], f[5])
        groups.setdefault(key, []).append(f)
    return list(groups.values())


def inputs(seed: int, corpus: list[bytes]) -> Iterator[list[bytes]]:
    """An endless, seeded stream of fuzz inputs: a message type, then one of its frames."""
    rng = random.Random(seed)
    groups = _by_type(corpus)
    while True:
        yield mutate(rng.choice(rng.choice(groups)), rng, corpus)


def regression_corpus() -> list[tuple[str, bytes]]:
    """The kept crashers and known-hostile frames (tests/link/data/fuzz_corpus/*.bin)."""
    return [(p.name, p.read_bytes()) for p in sorted(CORPUS_DIR.glob("*.bin"))]
