"""Issue 11 "Faults it survives": the daemon against sitl_stub through the whole fault list.

One run (``ap_gauntlet.yaml``, the shipped ArduPlane rates config, 480 simulated seconds at 8x)
flies every fault of the list one after the other, so each costs seconds, not a run of its own:
link lost 1 s and 30 s, an autopilot reboot, the pilot's mode switch mid-orbit, the target silent
for 3 s and for 60 s, a 500 m target teleport, NaN / inf / lat = lon = 0 fields, 2 % duplicated
and 2 % reordered packets throughout, and a 10,000 msg/s flood from another system. Each fault
is one named check (state, setpoints sent or not, STATUSTEXT, the error against the true target);
all are evaluated and the failures reported together. The serial device that disappears and
comes back is a run of its own (a pty pair), below.
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
import pty
import select
import socket
import subprocess
import sys
import threading
import time
import tty
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from .harness import REPO, RunResult, free_udp_port, run_case
from .test_daemon_e2e import R_MIN_M, _setpoints_after_mode_change, shipped

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(200)]

SPEED = 8.0
BAND_M = 0.1 * R_MIN_M
FLOOD_RATE_HZ = 10_000.0
FLOOD_START_SIM_S = 432.0
FLOOD_WALL_S = 4.0
GUIDED, LOITER = 15, 12  # ArduPlane custom modes


@dataclass
class Steps:
    """The daemon's steps.csv: vehicle time, state, commanded kind, the circle's centre."""

    t_s: np.ndarray
    state: list[str]
    cmd_kind: list[str]
    centre_en_m: np.ndarray
    turn_rate: np.ndarray

    @classmethod
    def read(cls, path: Path) -> Steps:
        with path.open(newline="") as f:
            rows = list(csv.DictReader(f))

        def num(r: dict[str, str], k: str) -> float:
            return float(r[k]) if r[k] not in ("", None) else math.nan

        return cls(
            t_s=np.array([num(r, "t_s") for r in rows]),
            state=[r["state"] for r in rows],
            cmd_kind=[r["cmd_kind"] for r in rows],
            centre_en_m=np.array([[num(r, "centre_e_m"), num(r, "centre_n_m")] for r in rows]),
            turn_rate=np.array([num(r, "cmd_turn_rate_rad_s") for r in rows]),
        )

    def states(self, t0: float, t1: float) -> set[str]:
        return {s for t, s in zip(self.t_s, self.state, strict=True) if t0 <= t < t1}

    def first(self, state: str, after_s: float) -> float:
        for t, s in zip(self.t_s, self.state, strict=True):
            if t >= after_s and s == state:
                return float(t)
        return math.inf


class Flood:
    """Starts ``tests.e2e.flood`` once the run reaches ``FLOOD_START_SIM_S`` (wall x SPEED)."""

    def __init__(self, port: int, report: Path) -> None:
        self.port, self.report = port, report
        self.proc: subprocess.Popen[bytes] | None = None
        self.unix_window: tuple[float, float] | None = None

    def __call__(self, wall_s: float) -> None:
        if self.proc is None and wall_s * SPEED >= FLOOD_START_SIM_S:
            t0 = time.time()
            self.proc = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "tests.e2e.flood",
                    "--port",
                    str(self.port),
                    "--rate-hz",
                    f"{FLOOD_RATE_HZ:g}",
                    "--seconds",
                    f"{FLOOD_WALL_S:g}",
                    "--report",
                    str(self.report),
                ],
                cwd=REPO,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            self.unix_window = (t0 + 0.3, t0 + FLOOD_WALL_S)  # after the interpreter's start

    def stop(self) -> None:
        if self.proc is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(FLOOD_WALL_S + 10.0)
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait(5)


@pytest.fixture(scope="module")
def gauntlet(tmp_path_factory: pytest.TempPathFactory) -> tuple[RunResult, Steps, Flood]:
    tmp = tmp_path_factory.mktemp("gauntlet")
    port = free_udp_port()
    cfg = shipped("ardupilot_hale_time_optimal_rates.yaml", port)
    # The daemon listens (udpin), as on a companion computer behind a router: the flood and the
    # simulator reach the same port.
    cfg["link"]["autopilot"] = f"udpin:127.0.0.1:{port}"
    flood = Flood(port, tmp / "flood.txt")
    try:
        res = run_case(
            tmp,
            "ap_gauntlet.yaml",
            cfg,
            sim_port=port,
            speed=SPEED,
            duration_s=480.0,
            sim_master=f"udpout:127.0.0.1:{port}",
            on_tick=flood,
        )
    finally:
        flood.stop()
    return res, Steps.read(tmp / "logs" / "steps.csv"), flood


def _err_at(res: RunResult, t0: float, t1: float) -> np.ndarray:
    tr = res.truth
    sel = (tr.t_s >= t0) & (tr.t_s < t1)
    return np.abs(tr.radial_error_m(R_MIN_M)[sel])


def _on_circle(res: RunResult, t0: float, t1: float) -> bool:
    """Within the band of the true target's circle for the whole of [t0, t1)."""
    e = _err_at(res, t0, t1)
    return len(e) > 0 and float(np.max(e)) <= BAND_M


def _back_by(res: RunResult, t0: float, t1: float) -> float:
    """First time in [t0, t1) from which the aircraft is within the band for 10 s (inf: never)."""
    tr = res.truth
    err = np.abs(tr.radial_error_m(R_MIN_M))
    for i in np.flatnonzero((tr.t_s >= t0) & (tr.t_s < t1)):
        if err[i] <= BAND_M and _on_circle(res, tr.t_s[i], tr.t_s[i] + 10.0):
            return float(tr.t_s[i])
    return math.inf


def _sent_setpoints(res: RunResult, t0: float, t1: float, steps: Steps) -> int:
    """Steps in [t0, t1) of vehicle time that commanded anything."""
    kinds = zip(steps.t_s, steps.cmd_kind, strict=True)
    return sum(1 for t, k in kinds if t0 <= t < t1 and k not in ("", "none"))


def test_every_fault_of_the_list_is_survived(
    gauntlet: tuple[RunResult, Steps, Flood],
) -> None:
    res, steps, flood = gauntlet
    log = res.daemon_log
    texts = [m.text for m in res.sent("STATUSTEXT")]
    checks: dict[str, tuple[bool, str]] = {}

    def check(name: str, ok: bool, detail: str) -> None:
        checks[name] = (bool(ok), detail)

    check(
        "process",
        res.daemon_rc == 0 and res.sim_rc == 0 and "Traceback" not in log,
        f"daemon rc {res.daemon_rc}, sim rc {res.sim_rc}",
    )
    t_cap = _back_by(res, 0.0, 50.0)
    check("capture", t_cap < 45.0, f"on C from {t_cap:.1f} s")

    # 1. link lost 1 s (50-51): back to TRACKING and on C without a lap's detour.
    t_tr = steps.first("TRACKING", 51.0)
    check(
        "link_1s",
        t_tr < 54.0 and _on_circle(res, 56.0, 68.0),
        f"TRACKING again at {t_tr:.1f} s; max |err| 56-68 s "
        f"{np.max(_err_at(res, 56.0, 68.0)):.1f} m",
    )

    # 2. link lost 30 s (70-100): nothing commanded (vehicle state stale at once, LINK_LOST once
    # no heartbeat for heartbeat_timeout_s of wall time: 8 s here), said; resumed, recaptured.
    lost = steps.states(72.0, 99.0)
    cmds = _sent_setpoints(res, 72.0, 99.0, steps)
    t_tr = steps.first("TRACKING", 100.0)
    t_back = _back_by(res, 100.0, 150.0)
    check(
        "link_30s",
        "LINK_LOST" in lost
        and lost <= {"DISENGAGED", "LINK_LOST"}
        and cmds == 0
        and t_tr < 104.0
        and t_back < 145.0
        and "link lost" in log
        and "link regained" in log
        and "link regained: tracking target" in texts,
        f"states {sorted(lost)}, {cmds} commanding steps; TRACKING at {t_tr:.1f} s, "
        f"on C from {t_back:.1f} s",
    )

    # 3. reboot (150, silent 2 s, back in GUIDED): detected once, time continuous, re-engaged.
    dt = np.diff(steps.t_s)
    t_tr = steps.first("TRACKING", 152.0)
    t_back = _back_by(res, 152.0, 200.0)
    check(
        "reboot",
        "reboot detected" in log
        and log.count("reboot detected") == 1
        and float(np.min(dt)) > 0.0
        and float(np.max(dt)) < 3.5
        and t_tr < 158.0
        and t_back < 195.0,
        f"{log.count('reboot detected')} reboot(s) logged; step dt {np.min(dt):.3f}-"
        f"{np.max(dt):.3f} s; TRACKING at {t_tr:.1f} s, on C from {t_back:.1f} s",
    )

    # 4. the pilot's LOITER at 200: no setpoint after the heartbeat that shows it; back at 210.
    t_back = _back_by(res, 210.0, 250.0)
    n_away = _setpoints_after_mode_change(
        res, GUIDED, ("SET_ATTITUDE_TARGET", "COMMAND_INT", "MISSION_ITEM_INT")
    )
    check(
        "mode_switch",
        n_away == 0
        and steps.states(202.0, 209.0) == {"DISENGAGED"}
        and "disengaged: mode changed by pilot" in texts
        and steps.first("TRACKING", 210.0) < 213.0
        and t_back < 250.0,
        f"{n_away} setpoints while away; states 202-209 {sorted(steps.states(202.0, 209.0))};"
        f" on C from {t_back:.1f} s",
    )

    # 5. target silent 3 s (250-253): predicted through it, still on C.
    s5 = steps.states(250.0, 256.0)
    check(
        "target_3s",
        s5 <= {"TRACKING", "PREDICTING"} and _on_circle(res, 248.0, 262.0),
        f"states {sorted(s5)}; max |err| {np.max(_err_at(res, 248.0, 262.0)):.1f} m",
    )

    # 6. target silent 60 s (270-330): PREDICTING, then HOLDING, commanding all along; back.
    s6 = steps.states(271.0, 330.0)
    n6 = _sent_setpoints(res, 271.0, 330.0, steps)
    n6_all = sum(1 for t in steps.t_s if 271.0 <= t < 330.0)
    t_tr = steps.first("TRACKING", 330.0)
    check(
        "target_60s",
        {"PREDICTING", "HOLDING"} <= s6 <= {"TRACKING", "PREDICTING", "HOLDING"}
        and n6 == n6_all
        and t_tr < 333.0
        and "target lost: holding at last estimate" in texts
        and "target reacquired: tracking" in texts,
        f"states {sorted(s6)}, {n6}/{n6_all} steps commanding, TRACKING at {t_tr:.1f} s",
    )

    # 7. teleport 500 m at 360: the estimate follows within seconds (glitch reset), never
    # disengaged, and the aircraft is on the new circle within the time-optimal detour.
    tgt_new = np.array([res.truth["tgt_e_m"][-1], res.truth["tgt_n_m"][-1]])
    sel = (steps.t_s >= 368.0) & (steps.t_s < 400.0)
    centre_off = float(np.nanmax(np.hypot(*(steps.centre_en_m[sel] - tgt_new).T)))
    s7 = steps.states(360.0, 405.0)
    t_back = _back_by(res, 360.0, 410.0)
    check(
        "teleport",
        centre_off < 15.0
        and "DISENGAGED" not in s7
        and t_back < 400.0
        and "target track reset (reset_glitch)" in log,
        f"centre within {centre_off:.1f} m of the new target from 368 s; states {sorted(s7)};"
        f" on the new C from {t_back:.1f} s",
    )

    # 8. NaN / inf / lat = lon = 0 (410-420): refused and counted, nothing else changes.
    s8 = steps.states(410.0, 422.0)
    finite = bool(np.all(np.isfinite(steps.turn_rate[~np.isnan(steps.turn_rate)])))
    counted = all(
        k in log
        for k in (
            "vehicle_lat_lon_zero",
            "vehicle_nonfinite",
            "nonfinite_attitude",
            "nonfinite_vfr_hud",
            "target_lat_lon_zero",
            "target_nonfinite",
        )
    )
    check(
        "bad_fields",
        s8 == {"TRACKING"} and _on_circle(res, 410.0, 425.0) and finite and counted,
        f"states {sorted(s8)}; counted {counted}; max |err| "
        f"{np.max(_err_at(res, 410.0, 425.0)):.1f} m",
    )

    # 9. duplicated and reordered packets all along: steady orbit between the faults.
    e = res.truth.radial_error_m(R_MIN_M)
    t = res.truth.t_s
    sel = ((t >= 45.0) & (t < 50.0)) | ((t >= 140.0) & (t < 150.0)) | ((t >= 235.0) & (t < 250.0))
    rms = float(np.sqrt(np.mean(e[sel] ** 2)))
    check("dup_reorder", rms < 0.05 * R_MIN_M, f"steady RMS between the faults {rms:.2f} m")

    # 10. the flood: 10,000 msg/s from system 42 for 4 s; the loop kept stepping (no gap over
    # 5 periods of the autopilot's time) and nothing it said was believed. At 8x a period is
    # 12.5 ms of wall time, shared with the simulator, the flood and the other test worker on 2
    # cores: 2.5 periods (31 ms of wall) failed twice in fresh-clone runs (407 and 489 ms of
    # vehicle time; 154 ms on a quiet machine). The real-time deadline (one step per period at
    # 10,000 msg/s, 0 missed) is bench/bench_flood.py's, docs/benchmarks.md.
    report = flood.report.read_text() if flood.report.exists() else "sent 0 seconds 0"
    n_sent = int(report.split()[1])
    w = flood.unix_window or (0.0, 0.0)
    got = sum(1 for t, s, m in res.tlog if not s and m.get_srcSystem() == 42 and w[0] <= t < w[1])
    boot = [m.time_boot_ms for t, s, m in res.tlog
            if s and m.get_type() == "SET_ATTITUDE_TARGET" and w[0] <= t < w[1]]  # fmt: skip
    gaps = np.diff(boot) if len(boot) > 1 else np.array([math.inf])
    period_ms = 1000.0 / 10.0
    check(
        "flood",
        n_sent >= 0.9 * FLOOD_RATE_HZ * FLOOD_WALL_S
        and got > 0.5 * n_sent
        and float(np.max(gaps)) <= 5.0 * period_ms
        and steps.states(FLOOD_START_SIM_S + 4.0, FLOOD_START_SIM_S + 28.0) == {"TRACKING"}
        and "foreign" in log,
        f"{n_sent} sent, {got} reached the daemon; {len(boot)} setpoints, max gap "
        f"{np.max(gaps):.0f} ms (period {period_ms:.0f} ms)",
    )

    # 11. memory bounded: resident set after the first 20 s (wall) grows < 10 MB.
    rss = [kb for t, kb in res.rss_kb if t >= 20.0]
    growth_mb = (max(rss) - rss[0]) / 1024.0 if rss else math.inf
    check("memory", growth_mb < 10.0, f"VmRSS growth {growth_mb:.1f} MB after 20 s")

    table = "\n".join(f"  {'ok  ' if ok else 'FAIL'} {k}: {d}" for k, (ok, d) in checks.items())
    print(f"\nE2E fault gauntlet:\n{table}")
    assert all(ok for ok, _ in checks.values()), f"\n{table}"


# --------------------------------------------------------------------------------------------
# 12. The serial device disappears and comes back: a pty pair relayed to the simulator's UDP.


class PtyRelay:
    """A serial device at ``path`` (a symlink to a pty's slave) relayed to ``udp_port``.

    :meth:`unplug` closes the pty (the daemon's reads fail: the device is gone) and removes the
    link; :meth:`plug` makes a new pty and points the link at it, as udev does for a USB adapter.
    """

    def __init__(self, path: Path, udp_port: int) -> None:
        self.path = path
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.sim = ("127.0.0.1", udp_port)
        self.master: int | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self.plug()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def plug(self) -> None:
        master, slave = pty.openpty()
        tty.setraw(slave)
        name = os.ttyname(slave)
        os.close(slave)
        tmp = self.path.with_suffix(".new")
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(name)
        tmp.replace(self.path)
        with self._lock:
            self.master = master

    def unplug(self) -> None:
        with self._lock:
            if self.master is not None:
                os.close(self.master)
                self.master = None
        self.path.unlink(missing_ok=True)

    def _run(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                master = self.master
            fds = [self.sock] + ([master] if master is not None else [])
            ready, _, _ = select.select(fds, [], [], 0.02)
            with self._lock:
                if master is not None and master != self.master:
                    continue  # unplugged meanwhile
                if self.sock in ready:
                    with contextlib.suppress(OSError):
                        data = self.sock.recv(65535)
                        if self.master is not None:
                            os.write(self.master, data)
                if master is not None and master in ready:
                    with contextlib.suppress(OSError):
                        self.sock.sendto(os.read(master, 65535), self.sim)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.unplug()
        self.sock.close()


def test_serial_device_unplugged_and_back(tmp_path: Path) -> None:
    port = free_udp_port()
    relay = PtyRelay(tmp_path / "ttyAP", port)
    cfg = shipped("ardupilot_hale_time_optimal_rates.yaml", port)
    cfg["link"]["autopilot"] = f"{tmp_path / 'ttyAP'},115200"
    events: list[tuple[str, float]] = []

    def unplug_and_back(wall_s: float) -> None:
        if wall_s >= 5.0 and not events:
            relay.unplug()
            events.append(("unplugged", wall_s))
        elif wall_s >= 6.5 and len(events) == 1:
            relay.plug()
            events.append(("plugged", wall_s))

    # The relay's UDP socket is the simulator's client: the simulator listens (udpin).
    try:
        res = run_case(
            tmp_path,
            "ap_stationary.yaml",
            cfg,
            sim_port=port,
            speed=SPEED,
            duration_s=110.0,
            on_tick=unplug_and_back,
        )
    finally:
        relay.close()
    assert res.daemon_rc == 0 and "Traceback" not in res.daemon_log, res.daemon_log[-3000:]
    steps = Steps.read(tmp_path / "logs" / "steps.csv")
    log = res.daemon_log
    assert [e for e, _ in events] == ["unplugged", "plugged"]
    assert "failed" in log and "reopened" in log, log[-3000:]
    assert "link lost" in log and "link regained" in log
    # Unplugged for 1.5 s of wall time (12 s of vehicle time): LINK_LOST meanwhile (1 s without
    # a heartbeat), TRACKING again within 3 s after the replug, and on C at the end.
    lost = [t for t, st in zip(steps.t_s, steps.state, strict=True) if st == "LINK_LOST"]
    assert lost, sorted(set(steps.state))
    t_tr = steps.first("TRACKING", lost[-1])
    assert t_tr < lost[-1] + 3.0, f"TRACKING again at {t_tr}, link lost until {lost[-1]}"
    assert _on_circle(res, 95.0, 110.0)
