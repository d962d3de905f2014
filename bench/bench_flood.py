"""The daemon under a flood from another system on its autopilot link (issue 11 "Load").

Prints figures, asserts nothing. Per flood rate (default 0, 10,000 and 50,000 messages/s):

- ``python -m sitl_stub`` (tests/e2e/scenarios/ap_stationary.yaml, real time) is the autopilot
  on udpin 127.0.0.1:P, streaming as it does (the daemon asks for 20 Hz);
- ``companion run`` (configs/ardupilot_hale_time_optimal_rates.yaml, 20 Hz, udpout to P, with a
  log dir: tlog and steps.csv as in production) is started as bench/bench_daemon.py starts it;
- a flooder, a separate process (this script with ``--flooder``), sends CRC-valid frames of
  system 42 with random message types and random payloads straight to the daemon's UDP socket
  (found through /proc), paced in 1 ms bursts, from the daemon's start to its stop.

Measured: the daemon's CPU over the flood (user + system, % of one core, /proc/PID/stat); its own
step latency (vehicle sample decoded -> setpoint written, p50 / p99, from its exit line); the
control deadline from steps.csv (one step per 1/20 s of vehicle time: periods missed = gaps of
more than 1.5 periods, in periods; the longest gap); kernel drops (the socket's drops column of
/proc/net/udp, and the host's Udp RcvbufErrors); the flooder's achieved rate, and how many of
its frames the daemon read (its tlog, system 42) against how many were sent. Then the parser
alone: pymavlink's frames/s with and without ``fastcrc`` (a subprocess in which its import is
blocked), on the flood's frames.

    .venv/bin/python bench/bench_flood.py [--rates 0,10000,50000] [--seconds 25]
"""

from __future__ import annotations

import argparse
import csv
import itertools
import os
import random
import re
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
FLOOD_SYSID = 42
RATE_HZ = 20.0


def _flood_frames(n: int, seed: int = 42) -> list[bytes]:
    """``n`` CRC-valid MAVLink 2 frames of system 42: random dialect types, random payloads."""
    os.environ["MAVLINK20"] = "1"
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    rng = random.Random(seed)
    ids = sorted(mav2.mavlink_map)
    out = []
    for i in range(n):
        mid = rng.choice(ids)
        cls = mav2.mavlink_map[mid]
        payload = rng.randbytes(cls.unpacker.size)
        header = struct.pack(
            "<BBBBBBBHB", 0xFD, len(payload), 0, 0, i & 0xFF, FLOOD_SYSID, 1, mid & 0xFFFF,
            mid >> 16,
        )  # fmt: skip
        crc = mav2.x25crc(header[1:] + payload + bytes([cls.crc_extra])).crc
        out.append(header + payload + struct.pack("<H", crc))
    return out


def flooder(port: int, rate_hz: float, seconds: float, report: Path) -> int:
    """Send ``rate_hz`` frames/s to 127.0.0.1:``port`` for ``seconds``, 1 ms bursts."""
    pool = _flood_frames(1024)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dest = ("127.0.0.1", port)
    sent = errors = 0
    burst_s = 0.001
    t0 = time.monotonic()
    k = 0
    while True:
        now = time.monotonic()
        if now - t0 >= seconds:
            break
        due = int((now - t0) * rate_hz)  # frames that should have left by now
        while sent < due:
            try:
                sock.sendto(pool[sent % len(pool)], dest)
            except OSError:
                errors += 1
            sent += 1
        k += 1
        time.sleep(max(0.0, t0 + k * burst_s - time.monotonic()))
    wall = time.monotonic() - t0
    report.write_text(f"{sent} {errors} {wall:.3f}\n")
    return 0


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _udp_socket(pid: int) -> tuple[int, int] | None:
    """(local port, drops) of ``pid``'s UDP socket, from /proc/PID/fd and /proc/net/udp."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            link = os.readlink(fd)
        except OSError:
            continue
        m = re.fullmatch(r"socket:\[(\d+)\]", link)
        if m:
            inodes.add(m[1])
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        f = line.split()
        if f[9] in inodes:
            return int(f[1].split(":")[1], 16), int(f[12])
    return None


def _rcvbuf_errors() -> int:
    lines = [ln.split() for ln in Path("/proc/net/snmp").read_text().splitlines()]
    for head, vals in itertools.pairwise(lines):
        if head[0] == "Udp:" and vals[0] == "Udp:" and head[1] != vals[1]:
            return int(vals[head.index("RcvbufErrors")])
    return -1


def _tlog_count(path: Path, sysid: int) -> int:
    """Records of ``sysid`` in a tlog (8-byte stamp + one frame), walked without parsing."""
    if not path.exists():
        return 0
    b = path.read_bytes()
    i = n = 0
    while i + 8 + 12 <= len(b):
        j = i + 8
        if b[j] == 0xFD:
            size = 12 + b[j + 1] + (13 if b[j + 2] & 1 else 0)
            src = b[j + 5]
        elif b[j] == 0xFE:
            size = 8 + b[j + 1]
            src = b[j + 3]
        else:  # not a frame start: resynchronise byte by byte
            i += 1
            continue
        n += src == sysid
        i = j + size
    return n


def _deadline(steps_csv: Path, seconds: float) -> tuple[int, int, float, float]:
    """(steps, missed periods, longest gap in periods, TRACKING share) over the last
    ``seconds`` of vehicle time (less 0.5 s at each end)."""
    with steps_csv.open(newline="") as f:
        rows = [(float(r["t_s"]), r["state"]) for r in csv.DictReader(f)]
    if len(rows) < 2:
        return len(rows), 0, 0.0, 0.0
    t_end = rows[-1][0] - 0.5
    sel = [(t, s) for t, s in rows if t_end - seconds + 1.0 <= t <= t_end]
    period = 1.0 / RATE_HZ
    missed = 0
    longest = 0.0
    for (a, _), (b, _) in itertools.pairwise(sel):
        gap = (b - a) / period
        longest = max(longest, gap)
        if gap > 1.5:
            missed += round(gap) - 1
    tracking = sum(s == "TRACKING" for _, s in sel) / max(1, len(sel))
    return len(sel), missed, longest, tracking


# The daemon with fastcrc's import blocked: pymavlink falls back to its pure-Python x25crc.
_NO_FASTCRC = (
    "import sys; sys.modules['fastcrc'] = None; from companion.app.cli import main; "
    "sys.argv[0] = 'companion'; sys.exit(main())"
)


def run_rate(
    rate_hz: float, seconds: float, tmp: Path, *, fastcrc: bool = True
) -> dict[str, object]:
    sim_port = _free_port()
    cfg = yaml.safe_load((REPO / "configs" / "ardupilot_hale_time_optimal_rates.yaml").read_text())
    cfg["link"] = {"autopilot": f"udpout:127.0.0.1:{sim_port}", "autopilot_sysid": 1}
    cfg["output"]["rate_hz"] = RATE_HZ
    cfg.setdefault("log", {})["level"] = "INFO"
    d = tmp / f"flood_{int(rate_hz)}{'' if fastcrc else '_nofastcrc'}"
    d.mkdir(parents=True, exist_ok=True)
    (d / "companion.yaml").write_text(yaml.safe_dump(cfg))
    env = dict(os.environ, PYTHONUNBUFFERED="1", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    total_s = seconds + 6.0
    sim_cmd = [
        sys.executable, "-m", "sitl_stub", "--scenario",
        str(REPO / "tests/e2e/scenarios/ap_stationary.yaml"), "--speed", "1",
        "--master", f"udpin:127.0.0.1:{sim_port}", "--duration", f"{total_s + 10:g}", "--quiet",
    ]  # fmt: skip
    entry = ["-m", "companion.app.cli"] if fastcrc else ["-c", _NO_FASTCRC]
    daemon_cmd = [
        sys.executable, *entry, "run", "--config", str(d / "companion.yaml"),
        "--log-dir", str(d / "logs"),
    ]  # fmt: skip
    procs: list[subprocess.Popen[bytes]] = []
    err = (d / "daemon.stderr").open("wb")
    try:
        sim = subprocess.Popen(
            sim_cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL,
            stderr=(d / "sim.stderr").open("wb"), start_new_session=True,
        )  # fmt: skip
        procs.append(sim)
        daemon = subprocess.Popen(
            daemon_cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=err,
            start_new_session=True,
        )  # fmt: skip
        procs.append(daemon)
        sock = None
        end = time.monotonic() + 20.0
        while sock is None and time.monotonic() < end:
            time.sleep(0.05)
            sock = _udp_socket(daemon.pid)
        if sock is None:
            raise RuntimeError("the daemon's UDP socket never appeared")
        port, drops0 = sock
        rcv0 = _rcvbuf_errors()
        report = d / "flooder.txt"
        if rate_hz > 0:
            fl = subprocess.Popen(
                [sys.executable, __file__, "--flooder", str(port), f"{rate_hz:g}",
                 f"{total_s:g}", str(report)],
                cwd=REPO, env=env, stdout=subprocess.DEVNULL, start_new_session=True,
            )  # fmt: skip
            procs.append(fl)
        time.sleep(total_s - seconds)  # the daemon engages (under the flood)
        cpu0, w0 = _cpu_s(daemon.pid), time.monotonic()
        time.sleep(seconds)
        cpu1, w1 = _cpu_s(daemon.pid), time.monotonic()
        sock = _udp_socket(daemon.pid)
        drops = (sock[1] - drops0) if sock else -1
        rcv = _rcvbuf_errors() - rcv0
        if rate_hz > 0:
            procs[-1].wait(30)
        daemon.send_signal(signal.SIGTERM)
        daemon.wait(20)
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(5)
        err.close()
    log = (d / "daemon.stderr").read_text(errors="replace")
    own = re.search(r"latency p50 ([0-9.na]+) ms p99 ([0-9.na]+) ms", log)
    sent = errors = 0
    fl_wall = 1.0
    if report.exists():
        s, e, w = report.read_text().split()
        sent, errors, fl_wall = int(s), int(e), float(w)
    steps, missed, longest, tracking = _deadline(d / "logs" / "steps.csv", seconds)
    return {
        "rate": rate_hz,
        "achieved": sent / fl_wall,
        "sent": sent,
        "send_errors": errors,
        "read": _tlog_count(d / "logs" / "companion.tlog", FLOOD_SYSID),
        "autopilot_read": _tlog_count(d / "logs" / "companion.tlog", 1),
        "cpu_pct": 100.0 * (cpu1 - cpu0) / (w1 - w0),
        "lat_p50": own[1] if own else "?",
        "lat_p99": own[2] if own else "?",
        "steps": steps,
        "missed": missed,
        "longest": longest,
        "tracking": tracking,
        "drops": drops,
        "rcvbuf": rcv,
        "rc": daemon.returncode,
        "traceback": "Traceback" in log,
    }


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


_PARSE = """
import sys, time, os
os.environ["MAVLINK20"] = "1"
if {block}:
    sys.modules["fastcrc"] = None  # import fastcrc -> ImportError: the pure-Python x25crc
sys.path.insert(0, {bench!r})
from bench_flood import _flood_frames
from pymavlink.dialects.v20 import ardupilotmega as mav2
buf = b"".join(_flood_frames(4096)) * 5
p = mav2.MAVLink(None)
p.robust_parsing = True
t = time.perf_counter()
n = len(p.parse_buffer(buf) or [])
dt = time.perf_counter() - t
print(n / dt, mav2.x25crc.__name__)
"""


def parser_rate(block_fastcrc: bool) -> tuple[float, str]:
    code = _PARSE.format(block=block_fastcrc, bench=str(REPO / "bench"))
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout.split()
    return float(out[0]), out[1]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--flooder":
        return flooder(int(argv[1]), float(argv[2]), float(argv[3]), Path(argv[4]))
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rates", default="0,10000,50000", help="flood rates, messages/s")
    ap.add_argument("--seconds", type=float, default=25.0, help="measured seconds per rate")
    ap.add_argument(
        "--no-fastcrc-rates", default="10000", help="rates run again with fastcrc blocked ('' none)"
    )
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="bench_flood_"))
    print(
        f"bench_flood: daemon (ArduPlane rates, time-optimal, {RATE_HZ:g} Hz) vs sitl_stub "
        f"(real time), flood of system {FLOOD_SYSID} (random types, CRC-valid), "
        f"{args.seconds:g} s measured per rate; logs in {tmp}"
    )
    runs = [(float(r), True) for r in args.rates.split(",")]
    runs += [(float(r), False) for r in args.no_fastcrc_rates.split(",") if r]
    for rate, fast in runs:
        r = run_rate(rate, args.seconds, tmp, fastcrc=fast)
        print(
            f"  flood {rate:>6.0f}/s{'' if fast else ' (fastcrc blocked)'}: achieved "
            f"{r['achieved']:.0f}/s ({r['send_errors']} send "
            f"errors); daemon read {r['read']} of {r['sent']} flood frames and "
            f"{r['autopilot_read']} autopilot frames; kernel drops "
            f"{r['drops']} (socket), {r['rcvbuf']} (host RcvbufErrors)"
        )
        print(
            f"      daemon CPU {r['cpu_pct']:.1f} % of a core; step latency (decoded -> written) "
            f"p50 {r['lat_p50']} ms p99 {r['lat_p99']} ms; {r['steps']} steps, {r['missed']} "
            f"periods missed, longest gap {r['longest']:.1f} periods; TRACKING "
            f"{100 * r['tracking']:.0f} %; exit {r['rc']}"
            + (", TRACEBACK" if r["traceback"] else "")
        )
    fast, fast_name = parser_rate(False)
    slow, slow_name = parser_rate(True)
    print(
        f"  parser alone (pymavlink parse_buffer, robust, the flood's frames): {fast:.0f} "
        f"frames/s with fastcrc ({fast_name}), {slow:.0f} without ({slow_name}): x{fast / slow:.2f}"
    )
    print(f"  load average: {os.getloadavg()[0]:.2f} ({os.cpu_count()} CPUs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
