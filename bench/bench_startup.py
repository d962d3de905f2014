"""Start-up to systemd's READY=1 (issue 12 section 4: READY <= 0.5 s after the first heartbeat).

The daemon sends READY=1 on ``$NOTIFY_SOCKET`` in the same loop iteration that decodes the first
HEARTBEAT of the pinned autopilot (``Daemon._link_event``: after the stream requests and its
own heartbeat, before any vehicle state, mode, home or clock sync). So READY waits for the
imports, the config, the core's construction, the sockets, and then the autopilot's heartbeat.

Per run the bench binds an AF_UNIX datagram socket in a temp dir as NOTIFY_SOCKET, starts
``python -m sitl_stub`` (a shipped e2e scenario, 1x, udpin master on 127.0.0.1) and waits until
its port is bound, then starts ``companion run`` (a shipped config, link pointed udpout at the
stub, tlog in the temp dir) and stamps, in the bench:

- the daemon's start (just before Popen) and READY=1's arrival on the notify socket;
- the arrival of the daemon's log lines "connected ..." (imports, config, core, sockets done)
  and "first heartbeat from autopilot" (read from its stderr pipe);

and reads from the daemon's tlog (after a SIGTERM, which flushes it) the stamps of its first
sent packet and of the first HEARTBEAT received from the autopilot (sysid 1, compid 1). Those
stamps are ``time.time()`` taken in ``MavConnection.recv_all`` right after the packet is parsed,
so every event is also stamped with ``time.time()`` in the bench (CLOCK_REALTIME, one clock for
every process on the machine; intervals of a second are not affected by NTP's slew) and the
tlog intervals are computed in that clock; the others use ``time.monotonic()``.

Between the daemon's first packet and the autopilot's first heartbeat is the stub's heartbeat
phase: an udpin autopilot talks once it has heard us, and sends HEARTBEAT at 1 Hz, so that part
is up to 1 s of waiting that is not the daemon's ("less the stub's heartbeat phase" takes it out).
Between "connected" and the first packet are the daemon's gc.collect() + gc.freeze() and its
first loop wait (up to 50 ms in select before the first housekeeping sends the heartbeat).

    .venv/bin/python bench/bench_startup.py [--runs 5] [--repo PATH]

``--repo`` runs the daemon of another tree (``PYTHONPATH`` and cwd; e.g. a ``git archive`` of an
older commit); the stub, the scenario and the config always come from this tree.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import select
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import yaml

REPO = Path(__file__).resolve().parents[1]
OUR_COMPID = 191  # link.source_compid's default: what the daemon sends as
AP_SYSID, AP_COMPID = 1, 1


@dataclass
class Run:
    start_to_ready_s: float  # monotonic: Popen -> READY=1 arrives
    hb_to_ready_s: float  # wall: the tlog's first autopilot HEARTBEAT -> READY=1 arrives
    start_to_connected_s: float  # monotonic: Popen -> "connected" log line arrives
    connected_to_first_tx_s: float  # wall: log line -> the tlog's first packet sent
    first_tx_to_hb_s: float  # wall (tlog): our first packet -> the autopilot's first HEARTBEAT
    hb_line_to_ready_s: float  # monotonic: "first heartbeat" log line -> READY=1
    ready_message: str


def _udp_bound(port: int) -> bool:
    """Something has 127.0.0.1:port bound (Linux /proc/net/udp)."""
    key = f"0100007F:{port:04X}"
    try:
        lines = Path("/proc/net/udp").read_text().splitlines()[1:]
    except OSError:
        return False
    return any(line.split()[1] == key for line in lines if len(line.split()) > 1)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _kill_group(proc: subprocess.Popen[bytes] | None) -> None:
    if proc is None:
        return
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(5)


def _tlog_events(path: Path) -> tuple[float | None, float | None]:
    """(unix s of the first packet the daemon sent, of the first autopilot HEARTBEAT received)."""
    from pymavlink import mavutil

    if not path.exists():
        return None, None
    first_tx = first_hb = None
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    try:
        while first_tx is None or first_hb is None:
            m = log.recv_match()
            if m is None:
                break
            t = float(getattr(m, "_timestamp", 0.0))
            if m.get_srcComponent() == OUR_COMPID:
                first_tx = t if first_tx is None else first_tx
            elif (
                first_hb is None
                and m.get_type() == "HEARTBEAT"
                and (m.get_srcSystem(), m.get_srcComponent()) == (AP_SYSID, AP_COMPID)
            ):
                first_hb = t
    finally:
        log.close()
    return first_tx, first_hb


def _daemon_env(repo: Path, notify: Path | None) -> dict[str, str]:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.pop("NOTIFY_SOCKET", None)
    env.pop("WATCHDOG_USEC", None)
    if notify is not None:
        env["NOTIFY_SOCKET"] = str(notify)
    if repo != REPO:
        env["PYTHONPATH"] = str(repo) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def one_run(
    tmp: Path, repo: Path, scenario: Path, config: dict[str, Any], timeout_s: float
) -> Run | str:
    """One start; a Run, or why there is none."""
    notify_path = tmp / "notify.sock"
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(notify_path))
    port = _free_udp_port()
    cfg = yaml.safe_load(yaml.safe_dump(config))
    cfg.setdefault("link", {})["autopilot"] = f"udpout:127.0.0.1:{port}"
    cfg.setdefault("log", {})["dir"] = str(tmp / "logs")
    cfg_path = tmp / "companion.yaml"
    cfg_path.write_text(yaml.safe_dump(cfg))
    sim_env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    sim_env.pop("NOTIFY_SOCKET", None)
    sim_cmd = [
        sys.executable, "-m", "sitl_stub", "--scenario", str(scenario), "--speed", "1",
        "--master", f"udpin:127.0.0.1:{port}", "--duration", f"{timeout_s + 30:g}", "--quiet",
    ]  # fmt: skip
    daemon_cmd = [
        sys.executable, "-m", "companion.app.cli", "run", "--config", str(cfg_path),
        "--log-dir", str(tmp / "logs"), "--log-level", "INFO",
    ]  # fmt: skip
    sim: subprocess.Popen[bytes] | None = None
    daemon: subprocess.Popen[bytes] | None = None
    sim_err = (tmp / "sim.stderr").open("wb")
    lines: list[tuple[float, float, str]] = []  # (mono, wall, line) as they arrive
    ready: tuple[float, float, str] | None = None
    try:
        sim = subprocess.Popen(
            sim_cmd, cwd=REPO, env=sim_env, stdout=subprocess.DEVNULL, stderr=sim_err,
            start_new_session=True,
        )  # fmt: skip
        end = time.monotonic() + timeout_s
        while not _udp_bound(port):
            if sim.poll() is not None or time.monotonic() > end:
                return f"the stub did not bind 127.0.0.1:{port} (rc {sim.poll()})"
            time.sleep(0.02)
        t0_mono = time.monotonic()
        daemon = subprocess.Popen(
            daemon_cmd, cwd=repo, env=_daemon_env(repo, notify_path),
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True,
        )  # fmt: skip
        assert daemon.stderr is not None
        err: IO[bytes] = daemon.stderr
        os.set_blocking(err.fileno(), False)
        buf = b""
        end = t0_mono + timeout_s
        while ready is None and time.monotonic() < end and daemon.poll() is None:
            r, _, _ = select.select([notify.fileno(), err.fileno()], [], [], 0.05)
            now_mono, now_wall = time.monotonic(), time.time()
            if notify.fileno() in r:
                msg = notify.recv(4096).decode(errors="replace")
                if "READY=1" in msg.split("\n"):
                    ready = (now_mono, now_wall, msg)
            if err.fileno() in r:
                chunk = err.read() or b""
                buf += chunk
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    lines.append((now_mono, now_wall, line.decode(errors="replace")))
        if daemon.poll() is None:
            daemon.send_signal(signal.SIGTERM)  # a clean stop flushes the tlog
            with contextlib.suppress(subprocess.TimeoutExpired):
                daemon.wait(10)
        with contextlib.suppress(OSError, TypeError, ValueError):
            rest = err.read()
            (tmp / "daemon.stderr").write_bytes(
                b"\n".join(ln.encode() for _, _, ln in lines) + b"\n" + buf + (rest or b"")
            )
    finally:
        _kill_group(daemon)
        _kill_group(sim)
        sim_err.close()
        notify.close()
    if ready is None:
        return f"no READY=1 within {timeout_s:g} s (daemon rc {daemon.returncode}); see {tmp}"

    def line_at(text: str) -> tuple[float, float] | None:
        for mono, wall, ln in lines:
            if text in ln:
                return mono, wall
        return None

    connected = line_at("companion.daemon: connected ")
    hb_line = line_at("first heartbeat from autopilot")
    first_tx, first_hb = _tlog_events(tmp / "logs" / "companion.tlog")
    if connected is None or hb_line is None or first_tx is None or first_hb is None:
        return f"missing events (log lines {connected}, {hb_line}; tlog {first_tx}, {first_hb})"
    return Run(
        start_to_ready_s=ready[0] - t0_mono,
        hb_to_ready_s=ready[1] - first_hb,
        start_to_connected_s=connected[0] - t0_mono,
        connected_to_first_tx_s=first_tx - connected[1],
        first_tx_to_hb_s=first_hb - first_tx,
        hb_line_to_ready_s=ready[0] - hb_line[0],
        ready_message=ready[2].replace("\n", " | "),
    )


def import_time_s(repo: Path) -> tuple[float, float, str, int]:
    """A fresh interpreter: (seconds to import what `companion run` imports, seconds of one
    gc.collect() after that, companion's path, scipy and filterpy modules loaded)."""
    code = (
        "import gc, time, sys; t = time.perf_counter(); "
        "import companion.app.cli, companion.app.daemon, companion.config, companion.core; "
        "dt = time.perf_counter() - t; t = time.perf_counter(); gc.collect(); "
        "g = time.perf_counter() - t; "
        "print(dt, g, companion.__file__, sum(m.split('.')[0] in ('scipy', 'filterpy') "
        "for m in sys.modules))"
    )
    env = _daemon_env(repo, None)
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=repo, env=env, capture_output=True, text=True,
        timeout=60, check=True,
    ).stdout.split()  # fmt: skip
    return float(out[0]), float(out[1]), out[2], int(out[3])


def _stats(name: str, values: list[float]) -> str:
    ms = [v * 1e3 for v in values]
    return f"  {name:<44} median {statistics.median(ms):7.1f} ms  max {max(ms):7.1f} ms"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--repo", type=Path, default=REPO, help="the tree whose daemon is started")
    ap.add_argument("--scenario", default="ap_stationary.yaml", help="under tests/e2e/scenarios")
    ap.add_argument("--config", default="configs/ardupilot_hale_autopilot_loiter.yaml")
    ap.add_argument("--timeout", type=float, default=30.0, help="per run, to READY (s)")
    args = ap.parse_args(argv)
    repo = args.repo.resolve()
    scenario = REPO / "tests" / "e2e" / "scenarios" / args.scenario
    config = yaml.safe_load((REPO / args.config).read_text())
    load0 = os.getloadavg()
    print(f"bench_startup: daemon from {repo}; scenario {scenario.name}; config {args.config}")
    print(f"  load average before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} "
          f"({os.cpu_count()} CPUs)")  # fmt: skip
    runs: list[Run] = []
    for i in range(args.runs):
        tmp = Path(tempfile.mkdtemp(prefix="bench_startup_"))
        res = one_run(tmp, repo, scenario, config, args.timeout)
        if isinstance(res, str):
            print(f"  run {i + 1}: FAILED: {res}")
            continue
        runs.append(res)
        print(
            f"  run {i + 1}: start->READY {res.start_to_ready_s * 1e3:6.0f} ms | "
            f"start->connected {res.start_to_connected_s * 1e3:6.0f}, "
            f"connected->first tx {res.connected_to_first_tx_s * 1e3:5.1f}, "
            f"first tx->autopilot HB {res.first_tx_to_hb_s * 1e3:5.0f}, "
            f"HB (tlog)->READY {res.hb_to_ready_s * 1e3:5.1f} "
            f"(HB log line->READY {res.hb_line_to_ready_s * 1e3:4.1f}) ms"
        )
        shutil.rmtree(tmp, ignore_errors=True)
    imports = [import_time_s(repo) for _ in range(args.runs)]
    load1 = os.getloadavg()
    if not runs:
        print("  no run reached READY")
        return 1
    print(f"  READY datagram: {runs[0].ready_message!r}")
    print(f"summary over {len(runs)} of {args.runs} runs:")
    rows = [
        ("start (Popen) -> READY=1", [r.start_to_ready_s for r in runs]),
        (
            "  less the stub's heartbeat phase",
            [r.start_to_ready_s - r.first_tx_to_hb_s for r in runs],
        ),
        ("first autopilot HEARTBEAT (tlog) -> READY=1", [r.hb_to_ready_s for r in runs]),
        ("  same, from its log line", [r.hb_line_to_ready_s for r in runs]),
        ("start -> 'connected' (imports, config, open)", [r.start_to_connected_s for r in runs]),
        ("'connected' -> first packet sent", [r.connected_to_first_tx_s for r in runs]),
        ("first packet sent -> autopilot HB (stub)", [r.first_tx_to_hb_s for r in runs]),
        ("import alone (fresh interpreter)", [t for t, _, _, _ in imports]),
        ("then one gc.collect()", [g for _, g, _, _ in imports]),
    ]
    for name, values in rows:
        print(_stats(name, values))
    print(f"  companion imported from {imports[0][2]}; scipy/filterpy modules: {imports[0][3]}")
    print(f"  load average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
