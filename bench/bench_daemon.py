"""Daemon latency and CPU at 50 Hz (issue 6 "Speed"): prints figures, asserts nothing.

The bench is the autopilot: it runs `companion run` as a separate process talking udpout to a
loopback socket, streams GLOBAL_POSITION_INT at --rate-hz in real time, and ATTITUDE and VFR_HUD
at --rate-hz until the daemon's stream requests set their rates, as ArduPlane honours them
(a HALE airframe flown with the bank angle the daemon commands, in GUIDED) and a stationary
target at 5 Hz, and measures

- latency per control step: from GLOBAL_POSITION_INT leaving the bench's socket to the first
  SET_ATTITUDE_TARGET arriving after it (so it includes two loopback hops), p50 / p99 / max;
  the daemon's own figure (vehicle message decoded -> setpoint written) from its exit log line;
- CPU: the daemon process's user + system time over the measured window divided by the window,
  i.e. CPU seconds per second of flight, as a % of one core;
- then the link layer alone, in-process: a GLOBAL_POSITION_INT decode, a SET_ATTITUDE_TARGET
  encode, and ``recv_all`` of a step's two datagrams from a loopback socket.

    .venv/bin/python bench/bench_daemon.py [--seconds 20] [--rate-hz 50] [--law time-optimal]
                                           [--target-model imm|ekf|cv] [--link udp|pty]
                                           [--phases]

``--phases``: where the daemon's CPU goes, each part of its loop and of the core's step in
thread CPU time per step (``bench/phases/sitecustomize.py``; its wrappers add their own cost).

``--link pty``: a serial link (``link.autopilot: /dev/pts/N,921600``, a pseudo-terminal pair,
raw) instead of UDP, as a companion computer wired to the autopilot's UART meets it.
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import pty
import re
import select
import signal
import socket
import subprocess
import sys
import tempfile
import time
import tty
from pathlib import Path

import numpy as np
import yaml
from pymavlink.dialects.v20 import ardupilotmega as mav2

REPO = Path(__file__).resolve().parents[1]
ORIGIN = (-35.363262, 149.165237, 584.0)
G = 9.80665


def _cpu_s(pid: int) -> tuple[float, float]:
    """(utime, stime) of ``pid`` in seconds (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    return int(fields[11]) / ticks, int(fields[12]) / ticks


def _roll_of_q(q: list[float]) -> float:
    w, x, y, z = q
    return math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))


_STREAM_OF_GROUP = {10: "ATTITUDE", 11: "VFR_HUD"}  # REQUEST_DATA_STREAM EXTRA1, EXTRA2
_STREAM_OF_ID = {30: "ATTITUDE", 74: "VFR_HUD"}


def _take_stream_request(m: object, rates_hz: dict[str, float]) -> None:
    """Honour the daemon's stream requests as ArduPilot does: SET_MESSAGE_INTERVAL sets a
    message's period, REQUEST_DATA_STREAM resets its group's messages to the group's rate
    (GCS_MAVLINK::initialise_message_intervals_for_stream)."""
    kind = m.get_type()  # type: ignore[attr-defined]
    if kind == "COMMAND_LONG" and m.command == 511:  # type: ignore[attr-defined]
        name = _STREAM_OF_ID.get(int(m.param1))  # type: ignore[attr-defined]
        if name is not None and m.param2 > 0:  # type: ignore[attr-defined]
            rates_hz[name] = 1e6 / m.param2  # type: ignore[attr-defined]
    elif kind == "REQUEST_DATA_STREAM":
        name = _STREAM_OF_GROUP.get(m.req_stream_id)  # type: ignore[attr-defined]
        if name is not None and m.start_stop == 1 and m.req_message_rate > 0:  # type: ignore[attr-defined]
            rates_hz[name] = float(m.req_message_rate)  # type: ignore[attr-defined]


def _due(k: int, tick_hz: float, hz: float) -> bool:
    """A stream at ``hz`` sends on tick ``k`` of the ``tick_hz`` loop."""
    return k % max(1, round(tick_hz / hz)) == 0


def link_layer_cost_us(n: int = 2000) -> tuple[float, float]:
    """In-process: microseconds per GLOBAL_POSITION_INT decode and per rate-setpoint encode."""
    from companion.core_types import RateSetpoint, SupervisionState
    from companion.geometry.geodesy import LocalFrame
    from companion.link.decode import LinkDecoder
    from companion.link.encode import SetpointEncoder
    from companion.link.identity import AutopilotPin, TargetFilter

    frame = LocalFrame(*ORIGIN)
    dec = LinkDecoder(
        profile="ardupilot", style="rates", pin=AutopilotPin(1), target=TargetFilter(2),
        target_source="global_position_int", frame=frame, default_airspeed_m_s=20.0,
    )  # fmt: skip
    enc_ = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    parser = mav2.MAVLink(None)
    msgs: list[object] = []
    for i in range(n):
        raw = mav2.MAVLink_global_position_int_message(
            1000 + 20 * i, -353632620 + i, 1491652370, 684000, 100000, 0, 2000, 0, 9000
        ).pack(enc_)
        msgs.extend(parser.parse_buffer(raw) or [])
    t = time.perf_counter()
    for i, m in enumerate(msgs):
        dec.handle(m, 0.02 * i)
    decode_us = (time.perf_counter() - t) / len(msgs) * 1e6
    encoder = SetpointEncoder(
        profile="ardupilot", style="rates", frame=frame, target_system=1, target_component=1,
        airspeed_m_s=20.0,
    )  # fmt: skip
    sp = RateSetpoint(0.1)
    t = time.perf_counter()
    for i in range(n):
        (msg,) = encoder.encode(
            sp,
            state=SupervisionState.TRACKING,
            t_s=i * 0.02,
            time_boot_ms=i,
            vehicle=dec.last_vehicle,
        )
        msg.pack(enc_)
    encode_us = (time.perf_counter() - t) / n * 1e6
    return decode_us, encode_us


def receive_cost_us(n: int = 2000) -> float:
    """In-process: microseconds per ``MavConnection.recv_all`` of a step's two ArduPlane
    datagrams (ATTITUDE, GLOBAL_POSITION_INT) waiting on a loopback socket, reads included."""
    from companion.link.connection import MavConnection
    from companion.link.decode import READ_TYPES
    from companion.link.prefilter import message_ids

    conn = MavConnection("udpin:127.0.0.1:0", source_system=1, read_ids=message_ids(READ_TYPES))
    port = conn.conn.port
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    enc = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    att = mav2.MAVLink_attitude_message(1000, 0.1, 0.0, 0.2, 0, 0, 0).pack(enc)
    gpi = mav2.MAVLink_global_position_int_message(
        1000, -353632620, 1491652370, 684000, 100000, 0, 2000, 0, 9000
    ).pack(enc)
    total_s, got = 0.0, 0
    try:
        for _ in range(n):
            tx.sendto(att, port.getsockname())
            tx.sendto(gpi, port.getsockname())
            select.select([port], [], [], 0.1)
            time.sleep(0.0002)  # both queued
            t = time.perf_counter()
            got += len(conn.recv_all())
            total_s += time.perf_counter() - t
    finally:
        conn.close()
        tx.close()
    if got != 2 * n:
        raise RuntimeError(f"receive bench: {got} messages of {2 * n}")
    return total_s / n * 1e6


class _BenchLink:
    """The bench's end of the autopilot link: a loopback UDP socket the daemon sends to
    (``udpout``), or the master side of a raw pseudo-terminal whose slave the daemon opens
    as a serial device."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        if kind == "udp":
            self.sock: socket.socket | None = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.bind(("127.0.0.1", 0))
            self.sock.setblocking(False)
            self.fd = self.sock.fileno()
            self.connstr = f"udpout:127.0.0.1:{self.sock.getsockname()[1]}"
        else:
            self.sock = None
            self.fd, self._slave = pty.openpty()
            tty.setraw(self._slave)
            os.set_blocking(self.fd, False)
            self.connstr = f"{os.ttyname(self._slave)},921600"

    def recv(self) -> tuple[bytes, object]:
        """(bytes, the peer to answer: an address, or the pty)."""
        if self.sock is not None:
            return self.sock.recvfrom(65535)
        return os.read(self.fd, 65535), "pty"

    def send(self, buf: bytes, peer: object) -> None:
        if self.sock is not None:
            self.sock.sendto(buf, peer)
        else:
            os.write(self.fd, buf)

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
        else:
            os.close(self.fd)
            os.close(self._slave)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="measured flight time (s)")
    ap.add_argument("--warmup", type=float, default=5.0, help="unmeasured start (s)")
    ap.add_argument("--rate-hz", type=float, default=50.0, help="telemetry and control rate")
    ap.add_argument("--law", default="time-optimal", choices=["time-optimal", "lyapunov2d"])
    ap.add_argument(
        "--target-model",
        default=None,
        choices=["imm", "ekf", "cv"],
        help="target.model (default: the config's default; not written, so older trees run)",
    )
    ap.add_argument(
        "--repo",
        type=Path,
        default=REPO,
        help="run the daemon of another checkout (an A/B against an older tree)",
    )
    ap.add_argument(
        "--profile", default=None, help="run the daemon under cProfile, writing stats here"
    )
    ap.add_argument("--link", default="udp", choices=["udp", "pty"], help="the autopilot link")
    ap.add_argument("--phases", action="store_true", help="print the daemon's CPU per step by part")
    ap.add_argument(
        "--fifo",
        action="store_true",
        help="daemon and bench SCHED_FIFO 10 (as a unit with CPUSchedulingPolicy=fifo)",
    )
    args = ap.parse_args(argv)

    import pymap3d

    link = _BenchLink(args.link)
    tmp = Path(tempfile.mkdtemp(prefix="bench_daemon_"))
    cfg = {
        "link": {"autopilot": link.connstr, "autopilot_sysid": 1},
        # the bench's airframe banks at once, as commanded: no roll lag to lead
        "vehicle": {"profile": "ardupilot", "airspeed_m_s": 20.0, "r_min_m": 80.0,
                    "roll_limit_deg": 45.0, "turn_lag_s": 0.0},
        "target": {"sysid": 2, **({"model": args.target_model} if args.target_model else {})},
        "guidance": {"law": args.law, "radius": "min"},
        "output": {"style": "rates", "rate_hz": args.rate_hz},
        "origin": {"lat_deg": ORIGIN[0], "lon_deg": ORIGIN[1], "alt_m": ORIGIN[2]},
        "log": {"level": "INFO"},
    }  # fmt: skip
    (tmp / "bench.yaml").write_text(yaml.safe_dump(cfg))
    err_path = tmp / "daemon.stderr"
    with err_path.open("wb") as err:
        prof = ["-m", "cProfile", "-o", str(Path(args.profile).resolve())] if args.profile else []
        fifo = ["chrt", "-f", "10"] if args.fifo else []
        cmd = [*fifo, sys.executable, *prof, "-m", "companion.app.cli", "run", "--config"]
        env = dict(os.environ)
        phases_path = tmp / "phases.txt"
        if args.phases:
            paths = [str(REPO / "bench" / "phases"), env.get("PYTHONPATH", "")]
            env["PYTHONPATH"] = os.pathsep.join(p for p in paths if p)
            env["COMPANION_PHASES_OUT"] = str(phases_path)
        proc = subprocess.Popen(
            [*cmd, str(tmp / "bench.yaml")],
            cwd=args.repo, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True,
            env=env,
        )  # fmt: skip
    enc = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    tenc = mav2.MAVLink(None, srcSystem=2, srcComponent=1)
    parser = mav2.MAVLink(None)
    peer = None
    try:
        end = time.monotonic() + 15.0
        while peer is None and time.monotonic() < end:
            r, _, _ = select.select([link.fd], [], [], 0.1)
            if r:
                _, peer = link.recv()
        if peer is None:
            print("bench: the daemon never spoke", file=sys.stderr)
            return 1
        # A HALE airframe south-west of a target at (300, 250) m, flown with the daemon's bank.
        pos = np.array([0.0, 0.0, 100.0])
        heading = 0.0
        roll = 0.0
        tgt = pymap3d.enu2geodetic(300.0, 250.0, 0.0, *ORIGIN)
        period = 1.0 / args.rate_hz
        # as ArduPlane streams them until the daemon asks (then as it asks)
        rates_hz = {"ATTITUDE": args.rate_hz, "VFR_HUD": args.rate_hz}
        # The bench's own collector must not stall it mid-measurement either.
        gc.collect()
        gc.freeze()
        if args.fifo:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        t0 = time.monotonic()
        k = 0
        late: list[float] = []  # how late each tick was sent (the bench's own jitter)
        skipped = 0
        pending: float | None = None  # send time of the GPI awaiting its setpoint
        latencies: list[float] = []
        misses = 0
        cpu0 = wall0 = None
        total = args.warmup + args.seconds
        while True:
            now = time.monotonic()
            t = now - t0
            if t >= total:
                break
            if cpu0 is None and t >= args.warmup:
                cpu0, wall0 = _cpu_s(proc.pid), now
                latencies.clear()
                late.clear()
                misses = skipped = 0
            # An autopilot stream drops a late tick rather than sending two back to back.
            behind = int((t - k * period) / period)
            if behind >= 1:
                k += behind
                skipped += behind
            late.append(t - k * period)
            # integrate the airframe at the telemetry rate
            w = -G * math.tan(roll) / 20.0
            w = max(-0.25, min(0.25, w))
            heading += w * period
            pos[0] += 20.0 * math.cos(heading) * period
            pos[1] += 20.0 * math.sin(heading) * period
            boot_ms = 100_000 + int(t * 1000)
            lat, lon, alt = pymap3d.enu2geodetic(pos[0], pos[1], pos[2], *ORIGIN)
            yaw = math.pi / 2 - heading
            out = []
            if k % int(args.rate_hz) == 0:
                out.append(mav2.MAVLink_heartbeat_message(1, 3, 129, 15, 4, 3).pack(enc))
            if _due(k, args.rate_hz, rates_hz["ATTITUDE"]):
                out.append(
                    mav2.MAVLink_attitude_message(boot_ms, roll, 0.0, yaw, 0, 0, 0).pack(enc)
                )
            if _due(k, args.rate_hz, rates_hz["VFR_HUD"]):
                out.append(mav2.MAVLink_vfr_hud_message(20.0, 20.0, 0, 50, alt, 0.0).pack(enc))
            if k % max(1, int(args.rate_hz / 5)) == 0:
                out.append(
                    mav2.MAVLink_global_position_int_message(
                        boot_ms, round(tgt[0] * 1e7), round(tgt[1] * 1e7), round(tgt[2] * 1e3),
                        0, 0, 0, 0, 65535,
                    ).pack(tenc)
                )  # fmt: skip
            gpi = mav2.MAVLink_global_position_int_message(
                boot_ms, round(lat * 1e7), round(lon * 1e7), round(alt * 1e3), 100_000,
                round(20.0 * math.sin(heading) * 100), round(20.0 * math.cos(heading) * 100), 0,
                round(math.degrees(yaw) * 100) % 36000,
            ).pack(enc)  # fmt: skip
            for buf in out:
                link.send(buf, peer)
            if pending is not None:
                misses += 1
            link.send(gpi, peer)
            pending = time.monotonic()
            # wait for the setpoint (or the next tick)
            deadline = t0 + (k + 1) * period
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                r, _, _ = select.select([link.fd], [], [], left)
                if not r:
                    break
                data, _ = link.recv()
                arrived = time.monotonic()
                for m in parser.parse_buffer(data) or []:
                    _take_stream_request(m, rates_hz)
                    if m.get_type() == "SET_ATTITUDE_TARGET":
                        roll = _roll_of_q(list(m.q))
                        if pending is not None:
                            latencies.append(arrived - pending)
                            pending = None
            k += 1
        cpu1, wall1 = _cpu_s(proc.pid), time.monotonic()
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(5)
        link.close()
    assert cpu0 is not None and wall0 is not None
    lat_ms = np.array(latencies) * 1e3
    user_pct = 100.0 * (cpu1[0] - cpu0[0]) / (wall1 - wall0)
    sys_pct = 100.0 * (cpu1[1] - cpu0[1]) / (wall1 - wall0)
    late_ms = np.array(late) * 1e3
    log = err_path.read_text(errors="replace")
    own = re.search(
        r"latency p50 ([0-9.]+) ms p99 ([0-9.]+) ms \(CPU p50 ([0-9.]+) ms p99 ([0-9.]+) ms\)", log
    )
    print(
        f"bench_daemon: {args.repo}, law {args.law}, {args.rate_hz:g} Hz, {args.link} link, "
        f"{args.seconds:g} s measured" + (", daemon and bench SCHED_FIFO 10" if args.fifo else "")
    )
    if len(lat_ms):
        print(
            f"  latency GPI out -> SET_ATTITUDE_TARGET in (the round trip, 2 {args.link} hops): "
            f"p50 {np.percentile(lat_ms, 50):.3f} ms  p99 {np.percentile(lat_ms, 99):.3f} ms  "
            f"max {lat_ms.max():.3f} ms  ({len(lat_ms)} steps, {misses} vehicle messages "
            f"without a setpoint before the next)"
        )
    if own:
        print(
            f"  daemon's own (decoded -> written, whole run): wall p50 {own[1]} ms  p99 {own[2]} "
            f"ms; its CPU in between p50 {own[3]} ms  p99 {own[4]} ms"
        )
    print(
        f"  CPU: {user_pct + sys_pct:.1f} % of one core per second of flight "
        f"(user {user_pct:.1f} %, system {sys_pct:.1f} %)"
        + (", the --phases wrappers' cost included" if args.phases else "")
    )
    if len(late_ms):
        print(
            f"  bench's own send lateness: p50 {np.percentile(late_ms, 50):.3f} ms  p99 "
            f"{np.percentile(late_ms, 99):.3f} ms  max {late_ms.max():.3f} ms; {skipped} ticks "
            f"dropped for lateness"
        )
    if Path(args.repo).resolve() != REPO:
        sys.path.insert(0, str(Path(args.repo).resolve()))  # the link layer of the tree run
    decode_us, encode_us = link_layer_cost_us()
    print(
        f"  link layer alone (in-process): GLOBAL_POSITION_INT decode {decode_us:.1f} us, "
        f"SET_ATTITUDE_TARGET encode+pack {encode_us:.1f} us, the receive of a step's ATTITUDE "
        f"and GLOBAL_POSITION_INT datagrams {receive_cost_us():.1f} us"
    )
    print(
        f"  streamed as the daemon asked: GLOBAL_POSITION_INT {args.rate_hz:g} Hz, "
        + ", ".join(f"{n} {hz:g} Hz" for n, hz in rates_hz.items())
    )
    if args.phases:
        text = phases_path.read_text() if phases_path.exists() else "(not written)\n"
        print("  the daemon's CPU by part, whole run (--phases):")
        print("".join(f"    {line}\n" for line in text.splitlines()), end="")
    print(f"  load average during the run: {os.getloadavg()[0]:.2f} ({os.cpu_count()} CPUs)")
    print(f"  exit code {proc.returncode}; daemon log {err_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
