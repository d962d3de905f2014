"""Run `companion run` against `python -m sitl_stub` on 127.0.0.1 and read back what happened.

Both run as separate processes in their own process groups (killed on exit, whatever happens);
every wait is bounded. Scoring uses only the simulator's ground truth (truth.csv) and the
daemon's tlog (what it really sent).
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

SCENARIOS = Path(__file__).parent / "scenarios"
REPO = Path(__file__).resolve().parents[2]


def free_udp_port() -> int:
    """A port the OS says is free on 127.0.0.1 (bound then released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _kill_group(proc: subprocess.Popen[bytes], sig: int = signal.SIGKILL) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, sig)


@dataclass
class Truth:
    """The simulator's ground truth, one numpy column per CSV column (vehicle rows only)."""

    cols: dict[str, np.ndarray]
    modes: list[str]
    commands: list[str]

    @classmethod
    def read(cls, path: Path, sysid: int = 1) -> Truth:
        with path.open(newline="") as f:
            rows = [r for r in csv.DictReader(f) if int(r["sysid"]) == sysid]
        if not rows:
            raise AssertionError(f"{path}: no truth rows for sysid {sysid}")
        cols: dict[str, np.ndarray] = {}
        for key in rows[0]:
            if key in ("mode", "last_command", "armed"):
                continue
            cols[key] = np.array(
                [float(r[key]) if r[key] not in ("", None) else math.nan for r in rows]
            )
        return cls(cols, [r["mode"] for r in rows], [r["last_command"] for r in rows])

    def __getitem__(self, key: str) -> np.ndarray:
        return self.cols[key]

    @property
    def t_s(self) -> np.ndarray:
        return self.cols["t_s"]

    def radial_error_m(self, radius_m: float) -> np.ndarray:
        """Horizontal distance to the true target minus the radius (m)."""
        d = np.hypot(self["e_m"] - self["tgt_e_m"], self["n_m"] - self["tgt_n_m"])
        return d - radius_m

    def first_command_index(self, prefix: str) -> int | None:
        for i, c in enumerate(self.commands):
            if c.startswith(prefix):
                return i
        return None


@dataclass
class RunResult:
    dir: Path
    daemon_rc: int | None
    sim_rc: int | None
    daemon_log: str
    truth: Truth
    tlog: list[tuple[float, bool, Any]] = field(default_factory=list)  # (t_unix_s, sent, msg)
    rss_kb: list[tuple[float, int]] = field(default_factory=list)  # (wall s, daemon VmRSS kB)

    def sent(self, mtype: str | None = None) -> list[Any]:
        return [m for _, s, m in self.tlog if s and (mtype is None or m.get_type() == mtype)]

    def received(self, mtype: str | None = None) -> list[Any]:
        return [m for _, s, m in self.tlog if not s and (mtype is None or m.get_type() == mtype)]


def believed_heading_error_rad(res: RunResult) -> np.ndarray:
    """The daemon's heading at each TRACKING step (steps.csv) minus the true one then (the
    truth's heading interpolated, unwrapped), in rad."""
    with (res.dir / "logs" / "steps.csv").open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["state"] == "TRACKING"]
    t = np.array([float(r["t_s"]) for r in rows])
    believed = np.array([float(r["veh_heading_rad"]) for r in rows])
    tr = res.truth
    inside = (t >= tr.t_s[0]) & (t <= tr.t_s[-1])
    true = np.interp(t[inside], tr.t_s, np.unwrap(tr["heading_rad"]))
    return np.remainder(believed[inside] - true + math.pi, 2.0 * math.pi) - math.pi


def largest_step_gap_s(res: RunResult, after_t_s: float = -math.inf) -> float:
    """The longest time of flight between two of the daemon's steps from ``after_t_s`` on
    (steps.csv): on a loaded machine a stall of the daemon's process is this much flight at the
    run's speed-up."""
    with (res.dir / "logs" / "steps.csv").open(newline="") as f:
        t = np.array([float(r["t_s"]) for r in csv.DictReader(f)])
    t = t[t >= after_t_s]
    return float(np.max(np.diff(t))) if t.size > 1 else 0.0


def read_tlog(path: Path, our_compid: int = 191) -> list[tuple[float, bool, Any]]:
    """Every record of the daemon's tlog: (unix time s, sent by the daemon, message)."""
    from pymavlink import mavutil

    out: list[tuple[float, bool, Any]] = []
    if not path.exists():
        return out
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    while True:
        m = log.recv_match()
        if m is None:
            break
        out.append((float(getattr(m, "_timestamp", 0.0)), m.get_srcComponent() == our_compid, m))
    return out


def base_config(port: int, profile: str, **sections: dict[str, Any]) -> dict[str, Any]:
    """A daemon config talking udpout to the simulator's udpin master on ``port``."""
    cfg: dict[str, Any] = {
        "link": {
            "autopilot": f"udpout:127.0.0.1:{port}",
            "autopilot_sysid": 1,
            "heartbeat_timeout_s": 1.0,
        },
        "vehicle": {
            "profile": profile,
            "model": "hale",
            "airspeed_m_s": 20.0,
            "r_min_m": 80.0,
            "roll_limit_deg": 45.0,
        },
        "target": {"source": "global_position_int", "sysid": 2},
        "guidance": {"law": "time-optimal", "radius": "min", "direction": "ccw"},
        "output": {"style": "rates", "rate_hz": 20.0},
        "log": {"named_value_rate_hz": 1.0},
    }
    for name, values in sections.items():
        cfg.setdefault(name, {}).update(values)
    return cfg


def run_case(
    tmp: Path,
    scenario: str,
    config: dict[str, Any],
    *,
    sim_port: int,
    speed: float,
    duration_s: float,
    sim_master: str | None = None,
    sim_outs: tuple[str, ...] = (),
    stop_daemon_early_s: float | None = None,
    on_tick: Callable[[float], None] | None = None,
) -> RunResult:
    """Start the simulator, then the daemon; wait for the simulator to finish; stop the daemon
    with SIGTERM; return what both left behind. Bounded: (duration / speed) + 30 s.

    ``on_tick(wall s since the daemon started)`` is called every 50 ms (a test's fault
    injector); the daemon's resident memory is sampled once a second into ``rss_kb``."""
    tmp.mkdir(parents=True, exist_ok=True)
    cfg_path = tmp / "companion.yaml"
    cfg_path.write_text(yaml.safe_dump(config))
    truth_path = tmp / "truth.csv"
    logdir = tmp / "logs"
    # One BLAS thread each: idle OpenBLAS workers spin and would eat the 2 cores the suite has.
    env = dict(os.environ, PYTHONUNBUFFERED="1", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    sim_cmd = [
        sys.executable, "-m", "sitl_stub",
        "--scenario", str(SCENARIOS / scenario),
        "--speed", f"{speed:g}",
        "--master", sim_master or f"udpin:127.0.0.1:{sim_port}",
        "--truth", str(truth_path),
        "--truth-rate-hz", "20",
        "--duration", f"{duration_s:g}",
        "--quiet",
    ]  # fmt: skip
    for out in sim_outs:
        sim_cmd += ["--out", out]
    daemon_cmd = [
        sys.executable, "-m", "companion.app.cli", "run",
        "--config", str(cfg_path), "--log-dir", str(logdir),
    ]  # fmt: skip
    budget_s = duration_s / speed + 30.0
    sim_err = (tmp / "sim.stderr").open("wb")
    daemon_err = (tmp / "daemon.stderr").open("wb")
    sim = subprocess.Popen(
        sim_cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=sim_err,
        start_new_session=True,
    )  # fmt: skip
    daemon: subprocess.Popen[bytes] | None = None
    rss_kb: list[tuple[float, int]] = []
    daemon_rc: int | None = None
    sim_rc: int | None = None
    try:
        daemon = subprocess.Popen(
            daemon_cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=daemon_err,
            start_new_session=True,
        )  # fmt: skip
        started = time.monotonic()
        deadline = started + budget_s
        early = None if stop_daemon_early_s is None else time.monotonic() + stop_daemon_early_s
        next_rss = started
        while time.monotonic() < deadline:
            now = time.monotonic()
            if on_tick is not None:
                on_tick(now - started)
            if now >= next_rss:
                rss_kb.append((now - started, _rss_kb(daemon.pid)))
                next_rss += 1.0
            sim_rc = sim.poll()
            if sim_rc is not None:
                break
            if daemon.poll() is not None and daemon_rc is None:
                daemon_rc = daemon.returncode
                break  # the daemon died: the case fails, do not wait for the sim
            if early is not None and time.monotonic() > early:
                daemon.send_signal(signal.SIGTERM)
                early = None
            time.sleep(0.05)
        if daemon.poll() is None:
            daemon.send_signal(signal.SIGTERM)
            try:
                daemon_rc = daemon.wait(10)
            except subprocess.TimeoutExpired:
                daemon_rc = None
        else:
            daemon_rc = daemon.returncode
        if sim.poll() is None:
            sim.send_signal(signal.SIGTERM)
            try:
                sim_rc = sim.wait(10)
            except subprocess.TimeoutExpired:
                sim_rc = None
        else:
            sim_rc = sim.returncode
    finally:
        for p in (sim, daemon):
            if p is not None:
                _kill_group(p)
                p.wait(5)
        sim_err.close()
        daemon_err.close()
    daemon_log = (tmp / "daemon.stderr").read_text(errors="replace")
    if not truth_path.exists():
        raise AssertionError(
            f"no truth CSV; sim rc {sim_rc}: {(tmp / 'sim.stderr').read_text(errors='replace')}"
        )
    return RunResult(
        dir=tmp,
        daemon_rc=daemon_rc,
        sim_rc=sim_rc,
        daemon_log=daemon_log,
        truth=Truth.read(truth_path),
        tlog=read_tlog(logdir / "companion.tlog"),
        rss_kb=[(t, kb) for t, kb in rss_kb if kb > 0],
    )


def _rss_kb(pid: int) -> int:
    """VmRSS of ``pid`` in kB (0 once it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_DO_REPOSITION = 192


def envelope_trips(res: RunResult) -> list[str]:
    """The envelope monitor's trips: its CRITICAL STATUSTEXTs as sent (issue 13)."""
    return [m.text for m in res.sent("STATUSTEXT") if m.text.startswith("envelope:")]


def assert_no_envelope_trip(res: RunResult) -> None:
    """A false-alarm check for runs in which the aircraft does what it is told."""
    trips = envelope_trips(res)
    steps = res.dir / "logs" / "steps.csv"
    tripped = steps.exists() and ",TRIPPED," in steps.read_text()
    assert not trips and not tripped, f"envelope tripped: {trips}"


def assert_never_fought_the_pilot(res: RunResult) -> None:
    """No arming, no mode change, no parameter write, no CHANGE_MODE flag: ever (issue 6)."""
    for m in res.sent():
        t = m.get_type()
        assert t not in ("SET_MODE", "PARAM_SET", "PARAM_EXT_SET"), f"sent {t}"
        if t in ("COMMAND_LONG", "COMMAND_INT"):
            assert m.command not in (MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE), m
            if m.command == MAV_CMD_DO_REPOSITION:
                assert int(m.param2) & 1 == 0, f"DO_REPOSITION with CHANGE_MODE: {m}"


def assert_sent_only_allowed(res: RunResult, config: dict[str, Any]) -> None:
    """Every message sent is in the allow-list of the config's profile and style (issue 11)."""
    from companion.link.guard import not_allowed_reason

    profile, style = config["vehicle"]["profile"], config["output"]["style"]
    bad = {r for m in res.sent() if (r := not_allowed_reason(m, profile, style)) is not None}
    assert not bad, sorted(bad)
