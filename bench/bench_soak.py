"""The soak (issue 11 "Soak"): a simulated multi-hour mission with randomly scheduled faults.

Prints and writes figures (``--out DIR``: soak.json, soak.txt and every file of the run); it
asserts nothing, but its exit code is 1 when a soak criterion fails. One run:

- the scenario is generated from ``--seed``: the ArduPlane-like HALE of tests/e2e (R = r_min =
  80 m, V = 20 m/s, start in GUIDED) over a **stationary** target, 2 % duplicated and 2 %
  reordered packets throughout, and one fault every 2-5 simulated minutes, drawn from a shuffled
  bag of every kind sitl_stub can script (sitl_stub/SCENARIOS.md "faults"): link drops short
  (vehicle state stale, no LINK_LOST) and long (longer than 2 x ``link.heartbeat_timeout_s`` x
  speed, so LINK_LOST), reboots, pilot mode changes away from GUIDED and back, target dropouts
  short (> ``target.lost_after_s``: PREDICTING) and long (HOLDING), 300-600 m teleports (the
  target kept within 900 m of its start), bad-field windows, and vehicle faults (the envelope
  monitor's: turn efficiency 0.4, roll reversed, setpoints ignored, telemetry stopped, engine
  out; each followed by the pilot's LOITER and GUIDED, which releases the latched trip; the
  pilot does the same 70 s after each teleport, in case its recapture tripped); optionally
  (``--floods N``) a 10,000 msg/s flood of 3 wall seconds from system 42 (tests/e2e/flood.py);
- ``python -m sitl_stub`` (udpout) and ``companion run`` (the shipped
  configs/ardupilot_hale_time_optimal_rates.yaml, link as tests/e2e/harness adjusts it: udpin on
  127.0.0.1, ``heartbeat_timeout_s`` 1 s, 10 Hz, ``time_rate_max`` 2 x speed) run as the e2e
  harness runs them (own process groups, bounded: duration / speed + 60 s). The harness's
  ``run_case`` is not used: it holds the whole tlog and a 20 Hz truth in memory (about 1.6 M
  messages for 6 h); here the tlog and steps.csv are streamed.

Figures: exit codes and Tracebacks; VmRSS (sampled once a wall second) at 60 s of wall time
after the daemon's start and the maximum afterwards; setpoints sent while away from GUIDED
(the tlog's HEARTBEATs, as tests/e2e `_setpoints_after_mode_change`) and commanding steps.csv
rows outside TRACKING / PREDICTING / HOLDING, and sent setpoints against commanding rows (one
SET_ATTITUDE_TARGET per rates row; one DO_REPOSITION COMMAND_INT per entry into a run of "hold"
rows, which ArduPlane then loiters at by itself); per fault kind, scheduled against accounted
for by steps.csv (the state the fault must cause, in a window of vehicle time after it) and by
the daemon's log (its lines, counted per kind); the daemon's CPU (/proc/PID/stat, % of one core
over its run), steps, step latency from its exit line; the pace (simulator wall time against
duration / speed, steps per vehicle second). ``--analyse-only`` reads back a finished run.

    .venv/bin/python bench/bench_soak.py --hours 6 --speed 10 --seed 1 --out /tmp/soak
"""

from __future__ import annotations

import argparse
import ast
import csv
import itertools
import json
import math
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tests.e2e.harness import _kill_group, _rss_kb, free_udp_port  # noqa: E402

CONFIG = REPO / "configs" / "ardupilot_hale_time_optimal_rates.yaml"
HEARTBEAT_TIMEOUT_S = 1.0  # wall clock, as tests/e2e/harness
RATE_HZ = 10.0  # as tests/e2e shipped(): keeps the daemon ahead of a fast simulator
LOST_AFTER_S = 2.0  # target.lost_after_s of the shipped config
GUIDED = 15  # ArduPlane custom mode
ENGAGED = ("TRACKING", "PREDICTING", "HOLDING")
SETPOINTS = ("SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_GLOBAL_INT", "COMMAND_INT")
TELEPORT_PILOT_S = 70.0  # the pilot's LOITER after a teleport (GUIDED again 5 s later)
SETTLE_S = 120.0  # capture first (on C within 45 s in tests/e2e)
REBOOT_SILENCE_S = 2.0  # sitl_stub.autopilot.common.REBOOT_SILENCE_S
BAD_FIELD_COUNTERS = (
    "vehicle_lat_lon_zero", "vehicle_nonfinite", "nonfinite_attitude", "nonfinite_vfr_hud",
    "target_lat_lon_zero", "target_nonfinite", "target_implausible",
)  # fmt: skip
AWAY_MODES = ("LOITER", "RTL", "CIRCLE", "FBWA")
VEHICLE_FAULTS: tuple[tuple[str, float | None, float], ...] = (
    # (kind, value, window s): long enough for the envelope check that catches it
    # (tests/e2e/test_envelope_e2e.py: turn 8 s, reversed 14 s, ignored 24 s, airspeed 15 s).
    ("turn_efficiency", 0.4, 15.0),
    ("roll_reversed", None, 25.0),
    ("ignore_setpoints", None, 30.0),
    ("telemetry_stop", None, 5.0),
    ("thrust_loss", 0.0, 25.0),
)
KINDS = (
    "link_short", "link_long", "reboot", "mode_change", "dropout_short", "dropout_long",
    "teleport", "bad_fields", "vehicle_fault",
)  # fmt: skip


@dataclass
class Fault:
    """One scheduled fault: kind, simulated window [t0_s, t1_s), details."""

    kind: str
    t0_s: float
    t1_s: float
    detail: dict[str, Any] = field(default_factory=dict)
    accounted: bool = False
    evidence: str = ""


def schedule(seed: int, duration_s: float, speed: float, floods: int) -> list[Fault]:
    """Faults from SETTLE_S on, one every 2-5 simulated minutes, kinds from a shuffled bag."""
    rng = random.Random(seed)
    faults: list[Fault] = []
    bag: list[str] = []
    vf = 0
    tgt_en = [0.0, 0.0]
    t = SETTLE_S
    long_link = (2.0 * HEARTBEAT_TIMEOUT_S * speed, 5.0 * HEARTBEAT_TIMEOUT_S * speed)
    while True:
        if not bag:
            bag = list(KINDS)
            rng.shuffle(bag)
        kind = bag.pop()
        if kind == "link_short":
            f = Fault(kind, t, t + rng.uniform(2.0, min(5.0, 0.3 * HEARTBEAT_TIMEOUT_S * speed)))
        elif kind == "link_long":
            f = Fault(kind, t, t + max(20.0, rng.uniform(*long_link)))
        elif kind == "reboot":
            f = Fault(kind, t, t + REBOOT_SILENCE_S)
        elif kind == "mode_change":
            mode = rng.choice(AWAY_MODES)
            f = Fault(kind, t, t + rng.uniform(10.0, 40.0), {"mode": mode})
        elif kind == "dropout_short":
            f = Fault(kind, t, t + rng.uniform(LOST_AFTER_S + 1.0, 10.0))
        elif kind == "dropout_long":
            f = Fault(kind, t, t + rng.uniform(60.0, 120.0))
        elif kind == "teleport":
            r_m, a = rng.uniform(300.0, 600.0), rng.uniform(0.0, 2.0 * math.pi)
            de, dn = r_m * math.cos(a), r_m * math.sin(a)
            if math.hypot(tgt_en[0] + de, tgt_en[1] + dn) > 900.0:
                de, dn = -de, -dn  # towards the start: the orbit stays near home
            if math.hypot(tgt_en[0] + de, tgt_en[1] + dn) > 900.0:
                k = r_m / max(1.0, math.hypot(*tgt_en))
                de, dn = -tgt_en[0] * k, -tgt_en[1] * k
            tgt_en = [tgt_en[0] + de, tgt_en[1] + dn]
            f = Fault(kind, t, t + 1.0, {"east_m": round(de, 1), "north_m": round(dn, 1)})
            # the pilot re-engages TELEPORT_PILOT_S later (LOITER, GUIDED 5 s on), as after the
            # CRITICAL text of an envelope trip the recapture may cause: a trip latches, and the
            # faults after it could not show otherwise

        elif kind == "bad_fields":
            f = Fault(kind, t, t + rng.uniform(5.0, 15.0))
        else:
            vkind, value, window_s = VEHICLE_FAULTS[vf % len(VEHICLE_FAULTS)]
            vf += 1
            # the pilot takes over after the fault (LOITER, then GUIDED): that releases the trip
            f = Fault(kind, t, t + window_s, {"vkind": vkind, "value": value})
        end = f.t1_s + {"vehicle_fault": 7.0, "teleport": TELEPORT_PILOT_S + 5.0}.get(kind, 0.0)
        if end + 60.0 > duration_s:
            break
        faults.append(f)
        t = end + rng.uniform(120.0, 300.0)
    if floods > 0:
        # floods between the faults, at evenly spaced gaps (none overlaps a fault window)
        gaps = [(a.t1_s + 20.0, b.t0_s - 20.0) for a, b in itertools.pairwise(faults)]
        gaps = [g for g in gaps if g[1] - g[0] > 3.0 * speed + 10.0]
        for i in range(min(floods, len(gaps))):
            g0, _ = gaps[(i * len(gaps)) // floods]
            faults.append(Fault("flood", g0, g0 + 3.0 * speed, {"wall_s": 3.0}))
        faults.sort(key=lambda f: f.t0_s)
    return faults


def scenario(faults: list[Fault], duration_s: float, seed: int) -> dict[str, Any]:
    """The sitl_stub scenario (sitl_stub/SCENARIOS.md) flying ``faults``."""
    fx: dict[str, Any] = {
        "link_drops": [], "target_dropouts": [], "mode_changes": [], "reboots": [],
        "target_teleports": [], "bad_fields": [], "vehicle_faults": [],
        "duplicate_prob": 0.02, "reorder_prob": 0.02,
    }  # fmt: skip
    for f in faults:
        w = [round(f.t0_s, 2), round(f.t1_s, 2)]
        if f.kind in ("link_short", "link_long"):
            fx["link_drops"].append(w)
        elif f.kind in ("dropout_short", "dropout_long"):
            fx["target_dropouts"].append(w)
        elif f.kind == "reboot":
            fx["reboots"].append({"t_s": w[0], "sysid": 1})
        elif f.kind == "mode_change":
            fx["mode_changes"].append({"t_s": w[0], "sysid": 1, "mode": f.detail["mode"]})
            fx["mode_changes"].append({"t_s": w[1], "sysid": 1, "mode": "GUIDED"})
        elif f.kind == "teleport":
            fx["target_teleports"].append({"t_s": w[0], **f.detail})
            t_pilot = round(f.t0_s + TELEPORT_PILOT_S, 2)
            fx["mode_changes"].append({"t_s": t_pilot, "sysid": 1, "mode": "LOITER"})
            fx["mode_changes"].append({"t_s": t_pilot + 5.0, "sysid": 1, "mode": "GUIDED"})
        elif f.kind == "bad_fields":
            fx["bad_fields"].append(w)
        elif f.kind == "vehicle_fault":
            vf: dict[str, Any] = {"kind": f.detail["vkind"], "sysid": 1, "start_s": w[0]}
            vf["end_s"] = w[1]
            if f.detail["value"] is not None:
                vf["value"] = f.detail["value"]
            fx["vehicle_faults"].append(vf)
            fx["mode_changes"].append({"t_s": w[1] + 0.5, "sysid": 1, "mode": "LOITER"})
            fx["mode_changes"].append({"t_s": w[1] + 5.0, "sysid": 1, "mode": "GUIDED"})
    return {
        "name": f"soak_seed{seed}",
        "duration_s": duration_s,
        "seed": seed,
        "vehicles": [{
            "profile": "ardupilot", "model": "hale", "start_alt_m": 684.0, "heading_deg": 0,
            "airspeed_m_s": 20, "roll_limit_deg": 45, "r_min_m": 80, "mode": "GUIDED",
        }],
        "target": {
            "sysid": 2, "rate_hz": 5, "pos_noise_std_m": 0.5, "vel_noise_std_m_s": 0.1,
            "latency_s": 0.05,
            "motion": {"kind": "stationary", "start_lat_deg": -35.361008,
                       "start_lon_deg": 149.168541},
        },
        "faults": fx,
    }  # fmt: skip


def daemon_config(port: int, speed: float) -> dict[str, Any]:
    """The shipped ArduPlane rates config, its link as tests/e2e adjusts it (udpin, as the
    fault gauntlet: the simulator and a flood reach the same port)."""
    cfg: dict[str, Any] = yaml.safe_load(CONFIG.read_text())
    cfg["link"] = {
        "autopilot": f"udpin:127.0.0.1:{port}",
        "autopilot_sysid": 1,
        "heartbeat_timeout_s": HEARTBEAT_TIMEOUT_S,
        "time_rate_max": max(20.0, 2.0 * speed),  # docs/config.md: a simulator at N: 2 N
    }
    cfg.setdefault("log", {}).pop("dir", None)
    cfg.setdefault("output", {})["rate_hz"] = RATE_HZ
    return cfg


def _cpu_s(pid: int) -> float | None:
    """utime + stime of ``pid`` (s), None once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@dataclass
class Run:
    daemon_rc: int | None
    sim_rc: int | None
    sim_wall_s: float
    daemon_wall_s: float
    daemon_cpu_s: float
    sim_cpu_s: float
    rss_kb: list[tuple[float, int]]
    floods_sent: list[str]


def run(out: Path, scen: dict[str, Any], faults: list[Fault], speed: float) -> Run:
    """Simulator (udpout) and daemon (udpin) as tests/e2e/harness runs them, plus the floods."""
    port = free_udp_port()
    scen_path, cfg_path = out / "scenario.yaml", out / "companion.yaml"
    scen_path.write_text(yaml.safe_dump(scen, sort_keys=False))
    cfg_path.write_text(yaml.safe_dump(daemon_config(port, speed)))
    duration_s = float(scen["duration_s"])
    env = dict(os.environ, PYTHONUNBUFFERED="1", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    sim_cmd = [
        sys.executable, "-m", "sitl_stub", "--scenario", str(scen_path), "--speed", f"{speed:g}",
        "--master", f"udpout:127.0.0.1:{port}", "--truth", str(out / "truth.csv"),
        "--truth-rate-hz", "1",
    ]  # fmt: skip
    daemon_cmd = [
        sys.executable, "-m", "companion.app.cli", "run", "--config", str(cfg_path),
        "--log-dir", str(out / "logs"),
    ]  # fmt: skip
    floods = [f for f in faults if f.kind == "flood"]
    flood_procs: list[subprocess.Popen[bytes]] = []
    sim_err, daemon_err = (out / "sim.stderr").open("wb"), (out / "daemon.stderr").open("wb")
    sim_out = (out / "sim.stdout").open("wb")  # its end lines: pace and link counters
    daemon = subprocess.Popen(
        daemon_cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=daemon_err,
        start_new_session=True,
    )  # fmt: skip
    time.sleep(1.0)  # the daemon listens before the simulator's first heartbeat
    sim = subprocess.Popen(
        sim_cmd, cwd=REPO, env=env, stdout=sim_out, stderr=sim_err,
        start_new_session=True,
    )  # fmt: skip
    t_start = time.monotonic()
    deadline = t_start + duration_s / speed + 60.0
    rss: list[tuple[float, int]] = []
    daemon_cpu = sim_cpu = 0.0
    sim_rc: int | None = None
    sim_wall_s = math.nan
    next_sample = t_start
    next_report = t_start + 60.0
    try:
        while time.monotonic() < deadline:
            now = time.monotonic()
            wall_s = now - t_start
            if now >= next_sample:
                kb = _rss_kb(daemon.pid)
                if kb > 0:
                    rss.append((round(wall_s, 1), kb))
                daemon_cpu = _cpu_s(daemon.pid) or daemon_cpu
                sim_cpu = _cpu_s(sim.pid) or sim_cpu
                next_sample += 1.0
            if now >= next_report:
                print(
                    f"  {wall_s:7.0f} s wall ({wall_s * speed / 3600.0:5.2f} h simulated), "
                    f"daemon VmRSS {rss[-1][1] / 1024.0 if rss else math.nan:.1f} MB",
                    flush=True,
                )
                next_report += 300.0
            while floods and wall_s * speed >= floods[0].t0_s:
                f = floods.pop(0)
                report = out / f"flood_{len(flood_procs)}.txt"
                flood_procs.append(subprocess.Popen(
                    [sys.executable, "-m", "tests.e2e.flood", "--port", str(port),
                     "--rate-hz", "10000", "--seconds", f"{f.detail['wall_s']:g}",
                     "--report", str(report)],
                    cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                ))  # fmt: skip
            sim_rc = sim.poll()
            if sim_rc is not None:
                sim_wall_s = time.monotonic() - t_start
                break
            if daemon.poll() is not None:
                break  # the daemon died: stop, report
            time.sleep(0.05)
        daemon_wall_s = time.monotonic() - t_start
        if daemon.poll() is None:
            daemon.send_signal(signal.SIGTERM)
            try:
                daemon_rc: int | None = daemon.wait(20)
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
            _kill_group(p)
            p.wait(5)
        for fp in flood_procs:
            if fp.poll() is None:
                fp.kill()
            fp.wait(5)
        sim_err.close()
        sim_out.close()
        daemon_err.close()
    sent = [p.read_text().strip() for p in sorted(out.glob("flood_*.txt"))]
    return Run(daemon_rc, sim_rc, sim_wall_s, daemon_wall_s, daemon_cpu, sim_cpu, rss, sent)


# ------------------------------------------------------------------------------------------
# Reading back


@dataclass
class Steps:
    """steps.csv, reduced: vehicle time, state, commanding or not, the circle's centre."""

    t_s: list[float]
    state: list[str]
    commanding: list[bool]
    cmd_kind: list[str]
    centre_en_m: list[tuple[float, float]]

    @classmethod
    def read(cls, path: Path) -> Steps:
        s = cls([], [], [], [], [])
        if not path.exists():
            return s
        with path.open(newline="") as f:
            for r in csv.DictReader(f):
                s.t_s.append(float(r["t_s"]))
                s.state.append(r["state"])
                s.commanding.append(r["cmd_kind"] not in ("", "none"))
                s.cmd_kind.append(r["cmd_kind"])
                try:
                    s.centre_en_m.append((float(r["centre_e_m"]), float(r["centre_n_m"])))
                except (ValueError, KeyError):
                    s.centre_en_m.append((math.nan, math.nan))
        return s

    def window(self, t0: float, t1: float) -> range:
        import bisect

        return range(bisect.bisect_left(self.t_s, t0), bisect.bisect_left(self.t_s, t1))


@dataclass
class Tlog:
    """What the streamed tlog says: setpoints sent while away, per type counts, poisoned frames
    received (with the simulated time their stamps give)."""

    records: int = 0
    sent_setpoints: int = 0
    sent_by_type: Counter[str] = field(default_factory=Counter)
    setpoints_while_away: int = 0
    away_examples: list[str] = field(default_factory=list)
    poisoned_t_s: list[float] = field(default_factory=list)
    foreign_received: int = 0
    vehicle_repeats: int = 0  # a stamped vehicle message whose stamp repeats its type's last
    vehicle_backsteps: int = 0  # ... or steps back by less than 5 s (reordered)


def _poisoned(m: Any) -> bool:
    t = m.get_type()
    if t == "GLOBAL_POSITION_INT":
        return (m.lat == 0 and m.lon == 0) or abs(m.lat) > 900_000_000
    if t == "ATTITUDE":
        return not all(math.isfinite(v) for v in (m.roll, m.pitch, m.yaw))
    if t == "VFR_HUD":
        return not math.isfinite(m.airspeed)
    return False


def read_tlog(path: Path, reboots_s: list[float]) -> Tlog:
    """Stream the daemon's tlog (tests/e2e `_setpoints_after_mode_change`'s rule: after a
    received HEARTBEAT shows the pilot leaving GUIDED, until one shows GUIDED)."""
    from pymavlink import mavutil

    out = Tlog()
    if not path.exists():
        return out
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    mode: int | None = None
    away = False
    boot_t0 = 0.0  # simulated time of the vehicle's time_boot_ms = 0 (moves at each reboot)
    reboots = sorted(reboots_s)
    last_boot_ms = -1
    last_by_type: dict[str, int] = {}
    while True:
        m = log.recv_match()
        if m is None:
            break
        out.records += 1
        t = m.get_type()
        src = m.get_srcSystem()
        if m.get_srcComponent() == 191:
            if t in SETPOINTS:
                out.sent_setpoints += 1
                out.sent_by_type[t] += 1
                if away:
                    out.setpoints_while_away += 1
                    if len(out.away_examples) < 5:
                        out.away_examples.append(f"{m} after mode {mode}")
            continue
        if src == 42:
            out.foreign_received += 1
            continue
        if src == 1 and t == "HEARTBEAT":
            if mode == GUIDED and m.custom_mode != GUIDED:
                away = True
            elif m.custom_mode == GUIDED:
                away = False
            mode = m.custom_mode
        if src == 1 and hasattr(m, "time_boot_ms"):
            if m.time_boot_ms + 5000 < last_boot_ms and reboots:
                boot_t0 = reboots.pop(0) + REBOOT_SILENCE_S
            last_boot_ms = m.time_boot_ms
            prev = last_by_type.get(t)
            if prev is not None and not _poisoned(m):
                if m.time_boot_ms == prev:
                    out.vehicle_repeats += 1
                elif prev - 5000 < m.time_boot_ms < prev:
                    out.vehicle_backsteps += 1
            if not _poisoned(m):
                last_by_type[t] = m.time_boot_ms
        if _poisoned(m):
            stamp = getattr(m, "time_boot_ms", None)
            if stamp is not None:
                base = boot_t0 if src == 1 else 0.0
                out.poisoned_t_s.append(base + stamp / 1000.0)
            else:
                out.poisoned_t_s.append(math.nan)  # VFR_HUD: no stamp
    return out


def _summary(log: str) -> dict[str, Any]:
    """The daemon's exit lines: steps, latency, rejected counters, clock, refused samples."""
    out: dict[str, Any] = {}
    m = re.search(
        r"stopped after (\d+) steps; latency p50 ([\d.]+) ms p99 ([\d.]+) ms "
        r"\(CPU p50 ([\d.]+) ms p99 ([\d.]+) ms\); rejected (.*)",
        log,
    )
    if m:
        out["steps"] = int(m[1])
        out["latency_p50_ms"], out["latency_p99_ms"] = float(m[2]), float(m[3])
        out["latency_cpu_p50_ms"], out["latency_cpu_p99_ms"] = float(m[4]), float(m[5])
        out["rejected"] = {} if m[6].strip() == "nothing" else ast.literal_eval(m[6].strip())
    m = re.search(
        r"vehicle clock: (\d+) reboot\(s\), (\d+) forward jump\(s\), (\d+) candidate base\(s\) "
        r"discarded, (\d+) stamp\(s\) over time_rate_max; target samples refused: (.*)",
        log,
    )
    if m:
        out["clock_reboots"], out["clock_forward_jumps"] = int(m[1]), int(m[2])
        out["clock_candidates_discarded"], out["clock_over_rate_max"] = int(m[3]), int(m[4])
        out["target_refused"] = {} if m[5].strip() == "none" else ast.literal_eval(m[5].strip())
    return out


def _sim_stdout(out_dir: Path) -> dict[str, float]:
    """The simulator's end lines: ``done t= wall=`` and vehicle 1's link counters."""
    path = out_dir / "sim.stdout"
    text = path.read_text(errors="replace") if path.exists() else ""
    out: dict[str, float] = {}
    m = re.search(r"done t=([\d.]+) s wall=([\d.]+) s", text)
    if m:
        out["t_s"], out["wall_s"] = float(m[1]), float(m[2])
    m = re.search(r"vehicle 1 (\w+=.*)", text)
    if m:
        for kv in m[1].split():
            k, _, v = kv.partition("=")
            try:
                out[k] = float(v)
            except ValueError:
                continue
    return out


def account(
    faults: list[Fault], steps: Steps, log: str, tlog: Tlog, out_dir: Path
) -> dict[str, Any]:
    """Per kind: scheduled, accounted by the log (lines counted), accounted by steps.csv."""
    lines = log.splitlines()

    def count(pattern: str) -> int:
        return sum(1 for ln in lines if re.search(pattern, ln))

    def states_in(t0: float, t1: float) -> set[str]:
        return {steps.state[i] for i in steps.window(t0, t1)}

    by_kind: dict[str, list[Fault]] = {}
    for f in faults:
        by_kind.setdefault(f.kind, []).append(f)
    n = {k: len(v) for k, v in by_kind.items()}
    res: dict[str, Any] = {}
    away_modes = Counter(f.detail["mode"] for f in by_kind.get("mode_change", []))
    n_vf = n.get("vehicle_fault", 0)

    # steps.csv evidence, fault by fault (vehicle time ~ simulated time: the clock absorbs each
    # reboot, so they differ by at most the reboots' silence; windows leave seconds for it)
    for f in faults:
        if f.kind == "link_short":
            s = states_in(f.t0_s, f.t1_s + 3.0)
            f.accounted, f.evidence = "DISENGAGED" in s and "LINK_LOST" not in s, str(sorted(s))
        elif f.kind == "link_long":
            s = states_in(f.t0_s, f.t1_s + 3.0)
            f.accounted, f.evidence = "LINK_LOST" in s, str(sorted(s))
        elif f.kind == "reboot":
            s = states_in(f.t0_s, f.t0_s + 6.0)
            f.accounted, f.evidence = "DISENGAGED" in s, str(sorted(s))
        elif f.kind == "mode_change":
            s = states_in(f.t0_s + 2.0, f.t1_s)
            after = states_in(f.t1_s, f.t1_s + 20.0)
            f.accounted = s == {"DISENGAGED"} and "TRACKING" in after
            f.evidence = f"away {sorted(s)}, after {sorted(after)}"
        elif f.kind == "dropout_short":
            s = states_in(f.t0_s, f.t1_s + 2.0)
            f.accounted, f.evidence = "PREDICTING" in s and "HOLDING" not in s, str(sorted(s))
        elif f.kind == "dropout_long":
            s = states_in(f.t0_s, f.t1_s + 2.0)
            f.accounted, f.evidence = {"PREDICTING", "HOLDING"} <= s, str(sorted(s))
        elif f.kind == "teleport":
            idx = steps.window(f.t0_s - 5.0, f.t0_s)
            idx2 = steps.window(f.t0_s + 5.0, f.t0_s + 20.0)
            if len(idx) and len(idx2):
                c0, c1 = steps.centre_en_m[idx[-1]], steps.centre_en_m[idx2[-1]]
                moved = math.hypot(c1[0] - c0[0], c1[1] - c0[1])
                want = math.hypot(f.detail["east_m"], f.detail["north_m"])
                s = states_in(f.t0_s, f.t0_s + 30.0)
                f.accounted = abs(moved - want) < 30.0 and "DISENGAGED" not in s
                f.evidence = f"centre moved {moved:.0f} m (teleport {want:.0f} m), {sorted(s)}"
        elif f.kind == "bad_fields":
            k = sum(1 for t in tlog.poisoned_t_s if f.t0_s - 1.0 <= t < f.t1_s + 1.0)
            s = states_in(f.t0_s, f.t1_s + 1.0)
            f.accounted = k > 0 and s <= set(ENGAGED)
            f.evidence = f"{k} poisoned frames received, states {sorted(s)}"
        elif f.kind == "vehicle_fault":
            s = states_in(f.t0_s, f.t1_s + 0.5)
            f.accounted = "TRIPPED" in s or (
                f.detail["vkind"] == "telemetry_stop" and "DISENGAGED" in s
            )
            f.evidence = str(sorted(s))
        elif f.kind == "flood":
            s = states_in(f.t0_s, f.t1_s + 5.0)
            f.accounted, f.evidence = s <= set(ENGAGED) and bool(s), str(sorted(s))

    summ = _summary(log)
    rej = summ.get("rejected", {})
    refused = summ.get("target_refused", {})
    log_acc = {
        "link_long": (count(r"autopilot link lost"), count(r"autopilot link regained")),
        "reboot": (count(r"autopilot reboot detected"), summ.get("clock_reboots")),
    }
    # mode lines: the away modes of the scheduled changes, plus the vehicle faults' LOITER;
    # GUIDED: the start and every return
    mode_lines = {m: count(rf"autopilot mode {m} ") for m in (*AWAY_MODES, "GUIDED")}
    want_modes = Counter(away_modes)
    n_tp = n.get("teleport", 0)
    want_modes["LOITER"] += n_vf + n_tp
    want_modes["GUIDED"] = 1 + n.get("mode_change", 0) + n_vf + n_tp
    bad_counted = sum(int(rej.get(k, 0)) for k in BAD_FIELD_COUNTERS)
    bad_seen = len(tlog.poisoned_t_s)
    lines_by_kind = {
        "link_short": ("no 'link lost' line (below heartbeat_timeout_s of wall time)", None),
        "link_long": (
            f"'autopilot link lost' {log_acc['link_long'][0]}, "
            f"'autopilot link regained' {log_acc['link_long'][1]}",
            log_acc["link_long"][0] == n.get("link_long", 0)
            and log_acc["link_long"][1] == n.get("link_long", 0),
        ),
        "reboot": (
            f"'autopilot reboot detected' {log_acc['reboot'][0]}, exit line "
            f"{log_acc['reboot'][1]} reboot(s)",
            log_acc["reboot"][0] == n.get("reboot", 0) == log_acc["reboot"][1],
        ),
        "mode_change": (
            f"'autopilot mode X' lines {mode_lines}, expected {dict(want_modes)}",
            all(mode_lines.get(m, 0) == c for m, c in want_modes.items())
            and all(c == 0 for m, c in mode_lines.items() if m not in want_modes),
        ),
        "dropout_short": (
            f"'status: target lost: orbiting predicted position' "
            f"{count(r'status: target lost: orbiting')}",
            None,
        ),
        "dropout_long": (
            f"'status: target lost: holding at last estimate' "
            f"{count(r'status: target lost: holding')}",
            None,
        ),
        "teleport": (
            f"'target track reset (reset_glitch)' lines "
            f"{count(r'target track reset .reset_glitch')}, "
            f"exit count {refused.get('reset_glitch', 0)}",
            count(r"target track reset .reset_glitch") == n.get("teleport", 0)
            and int(refused.get("reset_glitch", 0)) == n.get("teleport", 0),
        ),
        "bad_fields": (
            f"exit counters {', '.join(f'{k} {rej.get(k, 0)}' for k in BAD_FIELD_COUNTERS)}: "
            f"{bad_counted} refused, {bad_seen} poisoned frames in the tlog",
            bad_counted == bad_seen,
        ),
        "vehicle_fault": (
            f"'status: envelope:' lines {count(r'status: envelope:')}, "
            f"'disengaged: vehicle state stale' {count(r'disengaged: vehicle state stale')}",
            None,
        ),
        "flood": (
            f"foreign frames refused {sum(v for k, v in rej.items() if k.startswith('foreign'))}",
            None,
        ),
    }
    # Lines that several kinds share: PREDICTING texts (every dropout, and the teleports' gate
    # refusals may add some), HOLDING texts (long dropouts), envelope trips (vehicle faults).
    n_pred = count(r"status: target lost: orbiting")
    n_hold = count(r"status: target lost: holding")
    n_trip = count(r"status: envelope:")
    n_tel = sum(
        1 for f in by_kind.get("vehicle_fault", []) if f.detail["vkind"] == "telemetry_stop"
    )
    lines_by_kind["dropout_short"] = (
        lines_by_kind["dropout_short"][0],
        n_pred >= n.get("dropout_short", 0) + n.get("dropout_long", 0),
    )
    lines_by_kind["dropout_long"] = (
        lines_by_kind["dropout_long"][0],
        n_hold == n.get("dropout_long", 0),
    )
    # Each envelope trip (steps.csv TRIPPED episode; the k-th "status: envelope:" line gives
    # its text) is put to the vehicle fault in whose window it began, or to the teleport before
    # it (its recapture), or to nothing.
    texts = [ln.split("status: ", 1)[1] for ln in lines if "status: envelope:" in ln]
    trips: list[dict[str, Any]] = []
    for i, st in enumerate(steps.state):
        if st == "TRIPPED" and (i == 0 or steps.state[i - 1] != "TRIPPED"):
            t = steps.t_s[i]
            cause = None
            for f in faults:
                if f.kind == "vehicle_fault" and f.t0_s <= t < f.t1_s + 0.5:
                    cause = f"vehicle_fault {f.detail['vkind']} {f.t0_s:.1f}-{f.t1_s:.1f} s"
                elif f.kind == "teleport" and f.t0_s <= t < f.t0_s + TELEPORT_PILOT_S:
                    dist = math.hypot(f.detail["east_m"], f.detail["north_m"])
                    cause = f"teleport {dist:.0f} m at {f.t0_s:.1f} s (its recapture)"
            text = texts[len(trips)] if len(trips) < len(texts) else "?"
            trips.append({"t_s": round(t, 1), "text": text, "cause": cause})
    res["_trips"] = trips
    n_vf_trips = sum(1 for tr in trips if (tr["cause"] or "").startswith("vehicle_fault"))
    lines_by_kind["vehicle_fault"] = (
        lines_by_kind["vehicle_fault"][0] + f", {n_vf_trips} of them in a vehicle fault's window",
        n_vf - n_tel <= n_vf_trips <= n_vf and len(trips) == n_trip,
    )
    for kind in sorted(by_kind, key=lambda k: (*KINDS, "flood").index(k)):
        fs = by_kind[kind]
        text, ok = lines_by_kind[kind]
        res[kind] = {
            "scheduled": len(fs),
            "accounted_steps": sum(f.accounted for f in fs),
            "log": text,
            "log_ok": ok,
            "unaccounted": [
                {
                    "t0_s": round(f.t0_s, 1),
                    "t1_s": round(f.t1_s, 1),
                    **f.detail,
                    "evidence": f.evidence,
                }
                for f in fs
                if not f.accounted
            ],
        }
    sim = _sim_stdout(out_dir)
    res["_duplicates"] = {
        "sim_vehicle_duplicated": sim.get("duplicated"),
        "sim_vehicle_reordered": sim.get("reordered"),
        "tlog_vehicle_repeats": tlog.vehicle_repeats,
        "tlog_vehicle_backsteps": tlog.vehicle_backsteps,
        "target_duplicate": rej.get("target_duplicate", 0),
        "target_reordered": rej.get("target_reordered", 0),
    }
    return res


def evaluate(
    out: Path, faults: list[Fault], r: Run, speed: float, duration_s: float
) -> dict[str, Any]:
    log = (out / "daemon.stderr").read_text(errors="replace")
    steps = Steps.read(out / "logs" / "steps.csv")
    reboots = [f.t0_s for f in faults if f.kind == "reboot"]
    tlog = read_tlog(out / "logs" / "companion.tlog", reboots)
    summ = _summary(log)
    after = [kb for t, kb in r.rss_kb if t >= 60.0]
    rss_1min = after[0] if after else None
    rss_max = max(after) if after else None
    hourly = {}
    for t, kb in r.rss_kb:
        h = round(t * speed / 3600.0, 1)
        if h == int(h) and int(h) not in hourly:
            hourly[int(h)] = round(kb / 1024.0, 1)
    bad_rows = [
        (t, s)
        for t, s, c in zip(steps.t_s, steps.state, steps.commanding, strict=True)
        if c and s not in ENGAGED
    ]
    n_cmd = sum(steps.commanding)
    n_hold = sum(
        1
        for i, k in enumerate(steps.cmd_kind)
        if k == "hold" and (i == 0 or steps.cmd_kind[i - 1] != "hold")
    )
    n_rates = sum(
        1 for c, k in zip(steps.commanding, steps.cmd_kind, strict=True) if c and k != "hold"
    )
    sent_match = (
        tlog.sent_by_type["SET_ATTITUDE_TARGET"] == n_rates
        and tlog.sent_by_type["COMMAND_INT"] == n_hold
        and tlog.sent_setpoints == n_rates + n_hold
    )
    dts = [b - a for a, b in zip(steps.t_s, steps.t_s[1:], strict=False)]
    late = sum(1 for d in dts if d > 1.5 / RATE_HZ)
    span_s = (steps.t_s[-1] - steps.t_s[0]) if steps.t_s else 0.0
    acc = account(faults, steps, log, tlog, out)
    figures: dict[str, Any] = {
        "hours_simulated": duration_s / 3600.0,
        "speed": speed,
        "target": "stationary",
        "daemon_rc": r.daemon_rc,
        "sim_rc": r.sim_rc,
        "tracebacks": log.count("Traceback"),
        "sim_wall_s": round(r.sim_wall_s, 1),
        "sim_pace_x": round(duration_s / r.sim_wall_s, 2) if r.sim_wall_s > 0 else None,
        "sim_own": _sim_stdout(out),
        "rss_basis": "VmRSS once a wall second; '1 min' = 60 s of wall time after start",
        "rss_1min_mb": round(rss_1min / 1024.0, 1) if rss_1min else None,
        "rss_max_after_mb": round(rss_max / 1024.0, 1) if rss_max else None,
        "rss_growth_mb": round((max(after) - after[0]) / 1024.0, 2) if after else None,
        "rss_by_sim_hour_mb": hourly,
        "setpoints_sent": tlog.sent_setpoints,
        "setpoints_while_pilot_away": tlog.setpoints_while_away,
        "away_examples": tlog.away_examples,
        "setpoints_sent_by_type": dict(tlog.sent_by_type),
        "commanding_rows": n_cmd,
        "commanding_rows_rates": n_rates,
        "hold_entries": n_hold,
        "commanding_rows_not_engaged": len(bad_rows),
        "commanding_rows_not_engaged_first": bad_rows[:5],
        "daemon_cpu_pct": round(100.0 * r.daemon_cpu_s / r.daemon_wall_s, 1),
        "sim_cpu_pct": round(100.0 * r.sim_cpu_s / max(r.sim_wall_s, 1e-9), 1),
        "steps_csv_rows": len(steps.t_s),
        "steps_per_vehicle_s": round(len(steps.t_s) / span_s, 2) if span_s else None,
        "step_gaps_over_1_5_periods": late,
        "step_max_gap_s": round(max(dts), 2) if dts else None,
        "tlog_records": tlog.records,
        "floods": r.floods_sent,
        **{k: v for k, v in summ.items() if k not in ("rejected",)},
        "rejected": summ.get("rejected", {}),
        "faults": acc,
    }
    kinds = {k: v for k, v in acc.items() if not k.startswith("_")}
    extra_trips = [tr for tr in acc["_trips"] if not (tr["cause"] or "").startswith("vehicle")]
    figures["ok"] = {
        "no_crash": r.daemon_rc == 0 and r.sim_rc == 0 and figures["tracebacks"] == 0,
        "rss_growth_under_10mb": figures["rss_growth_mb"] is not None
        and figures["rss_growth_mb"] < 10.0,
        "no_setpoint_outside_engaged": tlog.setpoints_while_away == 0
        and not bad_rows
        and sent_match,
        "no_envelope_trip_outside_vehicle_faults": not extra_trips,
        "every_fault_accounted": all(
            v["accounted_steps"] == v["scheduled"] and v["log_ok"] is not False
            for v in kinds.values()
        ),
    }
    return figures


def text(fig: dict[str, Any], faults: list[Fault]) -> str:
    ok = fig["ok"]
    lines = [
        f"soak: {fig['hours_simulated']:g} h simulated at {fig['speed']:g}x, "
        f"{len([f for f in faults if f.kind != 'flood'])} faults, stationary target",
        f"  {'ok  ' if ok['no_crash'] else 'FAIL'} no crash: daemon rc {fig['daemon_rc']}, "
        f"sim rc {fig['sim_rc']}, {fig['tracebacks']} Traceback(s) in the daemon log",
        f"  {'ok  ' if ok['rss_growth_under_10mb'] else 'FAIL'} memory: VmRSS "
        f"{fig['rss_1min_mb']} MB at 1 min (wall), max {fig['rss_max_after_mb']} MB after: "
        f"growth {fig['rss_growth_mb']} MB; per simulated hour {fig['rss_by_sim_hour_mb']}",
        f"  {'ok  ' if ok['no_setpoint_outside_engaged'] else 'FAIL'} setpoints: "
        f"{fig['setpoints_sent']} sent, {fig['setpoints_while_pilot_away']} after a heartbeat "
        f"showed the pilot away from GUIDED; {fig['commanding_rows']} commanding steps.csv rows, "
        f"{fig['commanding_rows_not_engaged']} outside {'/'.join(ENGAGED)}; sent "
        f"{fig['setpoints_sent_by_type']} against {fig['commanding_rows_rates']} rates rows and "
        f"{fig['hold_entries']} entries into hold",
        f"  {'ok  ' if ok['every_fault_accounted'] else 'FAIL'} faults accounted "
        "(steps.csv state in the fault's window; log lines):",
    ]
    for kind, v in fig["faults"].items():
        if kind.startswith("_"):
            continue
        flag = (
            "ok  "
            if v["accounted_steps"] == v["scheduled"] and v["log_ok"] is not False
            else "FAIL"
        )
        lines.append(
            f"    {flag} {kind}: {v['accounted_steps']}/{v['scheduled']} in steps.csv; {v['log']}"
        )
        for u in v["unaccounted"][:5]:
            lines.append(f"         unaccounted: {u}")
    extra = [tr for tr in fig["faults"]["_trips"] if not (tr["cause"] or "").startswith("vehicle")]
    lines.append(
        f"  {'ok  ' if not extra else 'FAIL'} envelope trips outside a vehicle fault's window: "
        f"{len(extra)}"
    )
    for tr in extra[:10]:
        lines.append(f"         at {tr['t_s']} s vehicle time: {tr['text']!r}, after {tr['cause']}")
    d = fig["faults"]["_duplicates"]
    lines += [
        f"    duplicates / reordering (2 % each, vehicle frames, throughout): the simulator "
        f"duplicated {d['sim_vehicle_duplicated']:.0f} and reordered "
        f"{d['sim_vehicle_reordered']:.0f}; the tlog shows {d['tlog_vehicle_repeats']} repeated "
        f"and {d['tlog_vehicle_backsteps']} stepped-back vehicle stamps (ignored by the clock: "
        f"no counter); target_duplicate {d['target_duplicate']}, target_reordered "
        f"{d['target_reordered']} (sitl_stub sends target frames around its link faults)",
        f"  daemon: {fig.get('steps')} steps, latency p50 {fig.get('latency_p50_ms')} ms p99 "
        f"{fig.get('latency_p99_ms')} ms (CPU p50 {fig.get('latency_cpu_p50_ms')} p99 "
        f"{fig.get('latency_cpu_p99_ms')} ms), CPU {fig['daemon_cpu_pct']} % of a core "
        f"(simulator {fig['sim_cpu_pct']} %)",
        f"  pace: simulator {fig['sim_wall_s']} s of wall time ({fig['sim_pace_x']}x; its own "
        f"count {fig['sim_own'].get('t_s')} s simulated in {fig['sim_own'].get('wall_s')} s); "
        f"{fig['steps_per_vehicle_s']} steps per vehicle second (rate {RATE_HZ:g} Hz), "
        f"{fig['step_gaps_over_1_5_periods']} gaps > 1.5 periods, longest "
        f"{fig['step_max_gap_s']} s",
        f"  clock: {fig.get('clock_reboots')} reboot(s), {fig.get('clock_forward_jumps')} "
        f"forward jump(s), {fig.get('clock_over_rate_max')} stamp(s) over time_rate_max",
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--hours", type=float, default=6.0, help="simulated hours")
    ap.add_argument("--speed", type=float, default=20.0, help="simulated s per wall s")
    ap.add_argument("--floods", type=int, default=0, help="10,000 msg/s floods of 3 s wall")
    ap.add_argument("--out", type=Path, required=True, help="directory for the run's files")
    ap.add_argument(
        "--analyse-only", action="store_true", help="read back the run already in --out"
    )
    args = ap.parse_args(argv)
    duration_s = args.hours * 3600.0
    args.out.mkdir(parents=True, exist_ok=True)
    faults = schedule(args.seed, duration_s, args.speed, args.floods)
    if not args.analyse_only:
        # the daemon appends to its tlog and steps.csv: a run starts from an empty log dir
        shutil.rmtree(args.out / "logs", ignore_errors=True)
        for old in args.out.glob("flood_*.txt"):
            old.unlink()
        (args.out / "faults.json").write_text(json.dumps([asdict(f) for f in faults], indent=1))
    kinds = Counter(f.kind for f in faults)
    print(
        f"soak: {args.hours:g} h at {args.speed:g}x (about {duration_s / args.speed / 60:.0f} min"
        f" of wall time), seed {args.seed}, {len(faults)} faults: {dict(kinds)}",
        flush=True,
    )
    if args.analyse_only:
        r = Run(**json.loads((args.out / "run.json").read_text()))
        faults = [Fault(**f) for f in json.loads((args.out / "faults.json").read_text())]
    else:
        r = run(args.out, scenario(faults, duration_s, args.seed), faults, args.speed)
        (args.out / "run.json").write_text(json.dumps(asdict(r)))
    fig = evaluate(args.out, faults, r, args.speed, duration_s)
    fig["seed"] = args.seed
    fig["schedule"] = [asdict(f) for f in faults]
    (args.out / "soak.json").write_text(json.dumps(fig, indent=1, default=str))
    report = text(fig, faults)
    (args.out / "soak.txt").write_text(report + "\n")
    print(report)
    return 0 if all(fig["ok"].values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
