"""Fidelity: the real_sitl flights flown again on sitl_stub, figure by figure (docs/fidelity.md).

Each case is one flight of ``tests/real_sitl/`` (firmware in ``REAL``) rebuilt for the stub:
the scenario ``tests/e2e/scenarios/fidelity_*.yaml`` puts the aircraft in the real aircraft's
state at the engagement (position, height, heading, from the real flight's tlog) and drives the
same target path (``tests.real_sitl.flight``), started when the pilot engages; the daemon runs
the same shipped config with the same overrides (link, vehicle, radius). The stub's truth.csv
is scored with ``tests.real_sitl.flight.score``, the function that scored the real flight, and
each figure is held against ``REAL``:

    |stub - real| <= max(30 % of |real|, 2 m)       (times: 1 s; the flown radius: its offset
                                                     from the commanded radius)

A figure the stub is known not to reproduce is ``xfail(strict=True)`` (``KNOWN``) with the
stub's measured figure and the reason: it fails the day the stub gets it right. Everything else
fails the day the stub drifts from the firmware. Each case is flown once per session (shared
between xdist workers) at ``SPEED`` x real time; ``-s`` prints the table rows, and
``FIDELITY_TABLE=FILE`` appends them to FILE.
"""

from __future__ import annotations

import csv
import fcntl
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from tests.real_sitl import flight

from .harness import (
    REPO,
    SCENARIOS,
    Truth,
    assert_never_fought_the_pilot,
    assert_no_envelope_trip,
    free_udp_port,
    run_case,
)

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(240)]

# 8 x real time: the daemon keeps its 25 Hz path stream (200 Hz of wall time) on a loaded 2-core
# machine; the figures are the same at 4 x. At 12 x the PX4 path case degraded (RMS 0.30 ->
# 0.54 m): the daemon fell behind.
SPEED = 8.0
# The scenario time of the engagement: the pilot's switch is scripted 0.05 s before the stub's
# 1 Hz HEARTBEAT at this time, which is when the pilot (and the daemon) see it, as in the real
# flights (flight.fly engages on the HEARTBEAT it reads). 40 s leaves the daemon 5 s of wall
# time at SPEED to start, stream (PX4's proof of life) and estimate the target.
ENGAGE_S = 40.0
FLY_S = 200.0  # simulated seconds after the engagement, unless the case says (real: 240-300 s)

FIRMWARE = {
    "arduplane": "ArduPilot master fbb785859a36 (2024-05-12), --model plane, plane.parm",
    "px4": "PX4 release/1.16 b67c65bfe649 (2025-07-09), SIH airplane (airframe 10041)",
}
PX4_VEHICLE = {"airspeed_m_s": 14.0, "r_min_m": 30.0, "roll_limit_deg": 45.0}
AP_VEHICLE = {"airspeed_m_s": 23.5, "turn_efficiency": 0.70, "r_min_m": 85.0, "turn_lag_s": 0.5}


@dataclass(frozen=True)
class Case:
    firmware: str
    scenario: str
    config: str  # configs/NAME
    vehicle: dict[str, float]  # the daemon's vehicle overrides, as the real flight had them
    radius_m: float
    target: flight.Polyline  # the real flight's target, metres from home since it started
    band_fraction: float  # flight.score's arguments, as the real test scored it
    steady_after_s: float = 0.0
    # When the score's clock starts (the real Record.engaged_t_s): None = the daemon's first
    # TRACKING step (the pilot's mode switch seen in HEARTBEAT); else the scenario time at which
    # the target starts (the DO_ORBIT baseline engages in HOLD before the target moves).
    target_start_s: float | None = None
    # Simulated seconds flown after the engagement. A figure over "capture + steady_after_s to
    # the end" is compared like for like only over the real flight's length: the hold's roll
    # jitter is nearly all the target's U-turn (5.0 deg real, 5.6 deg stub in its 30 s, 0.2-0.5
    # elsewhere), so over 200 s it read 3.0 deg against the 300 s real flight's 1.4-1.8.
    fly_s: float = FLY_S


CASES: dict[str, Case] = {
    "px4_path_still": Case(
        "px4", "fidelity_px4_path_still.yaml", "px4_hale_path.yaml", PX4_VEHICLE, 60.0,
        flight.still(north_m=300.0), 0.05,
    ),
    "px4_path_u_turn": Case(
        "px4", "fidelity_px4_path_u_turn.yaml", "px4_hale_path.yaml", PX4_VEHICLE, 60.0,
        flight.u_turn_road(3.0, north_m=300.0), 0.05,
    ),
    "px4_orbit_u_turn": Case(
        "px4", "fidelity_px4_orbit_u_turn.yaml", "px4_hale_autopilot_loiter.yaml", PX4_VEHICLE,
        60.0, flight.u_turn_road(3.0, north_m=300.0), 0.05, target_start_s=ENGAGE_S + 6.82,
    ),
    "ap_rates_u_turn": Case(
        "arduplane", "fidelity_ap_rates_u_turn.yaml", "ardupilot_hale_time_optimal_rates.yaml",
        AP_VEHICLE, 200.0, flight.u_turn_road(6.0), 0.03, steady_after_s=30.0, fly_s=300.0,
    ),
    "ap_loiter_u_turn": Case(
        "arduplane", "fidelity_ap_loiter_u_turn.yaml", "ardupilot_hale_autopilot_loiter.yaml",
        AP_VEHICLE, 200.0, flight.u_turn_road(6.0), 0.05,
    ),
    "ap_waypoints_u_turn": Case(
        "arduplane", "fidelity_ap_waypoints_u_turn.yaml", "ardupilot_hale_waypoints.yaml",
        AP_VEHICLE, 200.0, flight.u_turn_road(6.0), 0.10,
    ),
}  # fmt: skip

# The real figures (flight.score on the firmware's own GLOBAL_POSITION_INT), per case, and the
# real aircraft's state at the engagement (ENU m from home, heading deg from East CCW), which
# the scenario reproduces. "source" says where each set comes from.
REAL: dict[str, dict[str, Any]] = {
    "px4_path_still": {
        "firmware": FIRMWARE["px4"],
        "source": "test_px4.py::test_path_still_target, 240 s",
        "capture_s": 4.5,
        "steady_rms_m": 0.64,
        "steady_max_m": 2.96,
        "flown_radius_m": 60.0,
        "height_range_m": 4.4,  # 92.4 .. 96.8 m
        "engaged": {"enu_m": (43.4, 281.6, 97.3), "heading_deg": -16.1, "ground_speed_m_s": 11.7},
    },
    "px4_path_u_turn": {
        "firmware": FIRMWARE["px4"],
        "source": "test_px4.py::test_path_beats_the_do_orbit_baseline..., path, 300 s",
        "capture_s": 28.0,
        "steady_rms_m": 0.69,
        "steady_max_m": 2.64,
        "flown_radius_m": 60.0,
        "height_range_m": 3.7,  # 93.7 .. 97.4 m
        "engaged": {"enu_m": (36.2, 286.6, 98.0), "heading_deg": -8.9, "ground_speed_m_s": 11.6},
    },
    "px4_orbit_u_turn": {
        "firmware": FIRMWARE["px4"],
        "source": "test_px4.py::test_path_beats_the_do_orbit_baseline..., DO_ORBIT, 300 s; "
        "RMS of the last 120 s as reported, the rest re-scored from the same flight's tlog with "
        "today's flight.score (the report's 59.0 m radius came from the earlier capture rule)",
        "rms_last_120s_m": 2.35,
        "capture_s": 39.0,
        "steady_rms_m": 2.38,
        "steady_max_m": 4.90,
        "flown_radius_m": 60.4,
        "height_range_m": 4.2,  # 95.7 .. 99.9 m
        # when the daemon engaged in HOLD, 6.82 s before the target started
        "engaged": {"enu_m": (-0.6, 232.2, 100.7), "heading_deg": 88.7, "ground_speed_m_s": 10.0},
    },
    "ap_rates_u_turn": {
        "firmware": FIRMWARE["arduplane"],
        "source": "test_arduplane.py::test_rates[u-turn road 6 m/s, R 200 m], 300 s, config "
        "airspeed 23.5 (true) / turn_efficiency 0.70 / r_min 85 / turn_lag_s 0.5, 2026-12-18 "
        "(the hold's course gain 1 /s with the lead; at 2 /s the roll jitter was 14 deg)",
        "capture_s": 20.7,
        "steady_rms_m": 0.59,
        "steady_max_m": 4.24,
        "flown_radius_m": 199.9,
        "height_range_m": 0.6,  # 98.7 .. 99.3 m
        "hold_roll_jitter_deg": 1.4,
        # the commanded bank's reversals before the circle hold (flight.approach_reversals):
        # 2026-12-25 on ArduPilot 90700977c5 at a7e6261 (the correction horizon); without it
        # the signing flight's approach had 23 in 20 s
        "approach_reversals": 2,
        "engaged": {"enu_m": (71.1, 301.9, 99.2), "heading_deg": -89.7, "ground_speed_m_s": 23.6},
    },
    "ap_loiter_u_turn": {
        "firmware": FIRMWARE["arduplane"],
        "source": "test_arduplane.py::test_rates_beat_the_autopilot_loiter_baseline, loiter, "
        "240 s, 2026-12-24 (record.json re-scored with flight.score: band 5 %)",
        "capture_s": math.inf,  # never inside 5 % of R for 20 s (the stub: never either)
        "steady_rms_m": 15.35,  # no capture: over the whole flight from the engagement
        "rms_last_120s_m": 14.80,
        "steady_max_m": 19.43,
        "flown_radius_m": 214.3,
        "height_range_m": 0.3,  # 98.9 .. 99.2 m
        "engaged": {"enu_m": (70.8, 300.2, 99.1), "heading_deg": -89.6, "ground_speed_m_s": 23.6},
    },
    "ap_waypoints_u_turn": {
        "firmware": FIRMWARE["arduplane"],
        "source": "test_arduplane.py::test_waypoints, 300 s, 2026-12-24 (record.json re-scored "
        "with flight.score as the test scores it: band 10 %, steady from capture)",
        "capture_s": 26.3,
        "steady_rms_m": 8.78,
        "steady_max_m": 25.84,
        "flown_radius_m": 192.6,
        "height_range_m": 0.7,  # 98.1 .. 98.8 m
        "engaged": {"enu_m": (70.8, 300.2, 99.1), "heading_deg": -89.5, "ground_speed_m_s": 23.6},
    },
}

ASSERTED = (
    "capture_s",
    "steady_rms_m",
    "flown_radius_m",
    "height_range_m",
    "rms_last_120s_m",
    "hold_roll_jitter_deg",
    "approach_reversals",
)
SHOWN = ("steady_max_m",)  # in the table, not asserted

# Figures the stub does not reproduce: the stub's figure at SPEED, and why (docs/fidelity.md).
KNOWN: dict[tuple[str, str], str] = {
    ("px4_path_still", "capture_s"): (
        "stub 6.4-6.6 s vs 4.5 s: the SIH airplane engages at 11.7 m/s (still accelerating "
        "after the climb, 14 m/s only ~60 s later); the stub flies its constant 14 m/s, so each "
        "turn is 43 % wider and the capture overshoots the circle by 11 m instead of 5.5 m"
    ),
    ("px4_path_still", "height_range_m"): (
        "stub 0.0 m vs 4.4 m: the stub's TECS holds the commanded height exactly; the SIH "
        "airplane sinks 5 m in the first banked turn and wanders 2-4 m per lap"
    ),
    ("px4_path_u_turn", "height_range_m"): (
        "stub 0.0 m vs 3.7 m: the stub's TECS holds the commanded height exactly; the SIH "
        "airplane wanders 3-4 m in the banked orbit"
    ),
    ("px4_orbit_u_turn", "capture_s"): (
        "stub 81.3 s vs 39.0 s: both orbits swing about +-3.5 m once per lap round the centre "
        "moving 3 m/s (the same NPFG loiter; steady RMS 2.35 vs 2.38 m), at the 5 % band's edge "
        "(3 m), so the capture is the first lap whose swing stays inside: a knife edge"
    ),
    ("px4_orbit_u_turn", "height_range_m"): (
        "stub 0.0 m vs 4.2 m: the stub holds the height exactly in HOLD"
    ),
}


class Mismatch(AssertionError):
    """A stub figure outside the bound of the real one (the only failure KNOWN expects)."""


class FlightError(RuntimeError):
    """The stub flight itself went wrong (not a fidelity finding)."""


# ---------------------------------------------------------------------------------------------
# Flying and scoring one case.


def daemon_config(case: Case, port: int) -> dict[str, Any]:
    """The shipped config as tests/real_sitl/flight.daemon_config builds it: the link (here the
    simulator on ``port``), the vehicle and the radius overridden, nothing else."""
    cfg: dict[str, Any] = yaml.safe_load((REPO / "configs" / case.config).read_text())
    cfg["link"]["autopilot"] = f"udpout:127.0.0.1:{port}"
    cfg.setdefault("log", {}).pop("dir", None)
    cfg["vehicle"].update(case.vehicle)
    cfg["guidance"]["radius"] = case.radius_m
    return cfg


def engagement_s(log_dir: Path, switch_s: float, within_s: float = 0.5) -> float:
    """The daemon's first TRACKING step (steps.csv), checked to be the engagement on the
    HEARTBEAT that carried the pilot's switch (the stub's 1 Hz HEARTBEAT at ceil(switch_s)):
    the daemon stepped before the switch (it had started), and it engaged before the next
    HEARTBEAT, or took no disengaged step more than ``within_s`` after the first. A stall of
    the loaded host delays the engagement without failing this: a stalled daemon takes no step
    at all; a stalled stub sends that HEARTBEAT late but before the next one, unless it stalls
    longer than a second of flight (125 ms of wall time at 8 x). A daemon that misses the
    switch keeps stepping disengaged up to the next HEARTBEAT or later, and fails."""
    with (log_dir / "steps.csv").open(newline="") as f:
        steps = [(float(r["t_s"]), r["state"]) for r in csv.DictReader(f)]
    tracking = next((t for t, state in steps if state == "TRACKING"), None)
    if tracking is None:
        raise FlightError("the daemon never engaged (no TRACKING step in steps.csv)")
    if tracking <= switch_s:
        raise FlightError(
            f"the daemon engaged at {tracking:.2f} s, before the pilot switched at {switch_s:g} s"
        )
    before = [t for t, _ in steps if t < tracking]
    if not before or before[0] >= switch_s:
        raise FlightError(
            f"the daemon's first step at {steps[0][0]:.2f} s, its first TRACKING step at "
            f"{tracking:.2f} s: not stepping before the pilot switched at {switch_s:g} s "
            "(still starting? SPEED too high for this machine?)"
        )
    heartbeat_s = float(math.ceil(switch_s))
    if tracking >= heartbeat_s + 1.0 and before[-1] > heartbeat_s + within_s:
        raise FlightError(
            f"the pilot switched at {switch_s:g} s (the HEARTBEAT at {heartbeat_s:g} s); the "
            f"daemon still stepped disengaged at {before[-1]:.2f} s and engaged at "
            f"{tracking:.2f} s: it missed the switch"
        )
    return tracking


def record_from_truth(tr: Truth, engaged_t_s: float) -> flight.Record:
    """The stub's truth as the flight.Record the real flight left (vehicle time, ENU from home:
    the scenario origin is the real home)."""
    sel = tr.t_s >= engaged_t_s
    rec = flight.Record()
    rec.engaged_t_s = engaged_t_s
    rec.t_s = [float(t) for t in tr.t_s[sel]]
    rec.pos = [(float(e), float(n), float(u)) for e, n, u in
               zip(tr["e_m"][sel], tr["n_m"][sel], tr["u_m"][sel], strict=True)]  # fmt: skip
    rec.tgt = [(float(e), float(n)) for e, n in
               zip(tr["tgt_e_m"][sel], tr["tgt_n_m"][sel], strict=True)]  # fmt: skip
    rec.airspeed_t_s = list(rec.t_s)
    rec.airspeed_m_s = [float(a) for a in tr["airspeed_m_s"][sel]]
    return rec


def check_the_scenario_is_the_real_flight(name: str, tr: Truth) -> None:
    """At the scenario's engagement the stub aircraft is where the real one was, and from then
    on the stub's target drives the real flight's path (tests.real_sitl.flight), else the
    scenario is stale."""
    case, real = CASES[name], REAL[name]["engaged"]
    # Both are checked at the scenario's own engagement (the stub's HEARTBEAT after the switch,
    # ENGAGE_S), not the daemon's: at 23.5 m/s a daemon 0.1 s late would read as 2.4 m.
    # The daemon's lateness has its own check in fly().
    i = int(np.searchsorted(tr.t_s, ENGAGE_S))
    e, n, u = real["enu_m"]
    off = math.hypot(tr["e_m"][i] - e, tr["n_m"][i] - n)
    turn = abs((math.degrees(tr["heading_rad"][i]) - real["heading_deg"] + 180.0) % 360.0 - 180.0)
    if off > 3.0 or turn > 3.0 or abs(tr["u_m"][i] - u) > 1.0:
        raise FlightError(
            f"{name}: at the engagement (t {tr.t_s[i]:.2f} s) the stub aircraft is {off:.1f} m, "
            f"{turn:.1f} deg, {tr['u_m'][i] - u:+.1f} m up from the real one: the scenario does "
            "not match REAL"
        )
    start = ENGAGE_S if case.target_start_s is None else case.target_start_s
    worst = 0.0
    for j in range(int(np.searchsorted(tr.t_s, start)), len(tr.t_s), 20):
        p, _ = case.target.at(float(tr.t_s[j]) - start)
        worst = max(worst, math.hypot(tr["tgt_e_m"][j] - p[0], tr["tgt_n_m"][j] - p[1]))
    if worst > 0.5:
        raise FlightError(
            f"{name}: the stub's target is up to {worst:.1f} m off the real flight's path "
            f"(tests.real_sitl.flight): regenerate {case.scenario} (docs/fidelity.md)"
        )


def fly(name: str, workdir: Path) -> dict[str, float]:
    """Fly one case on the stub and return its figures (the keys of REAL)."""
    case = CASES[name]
    scenario = yaml.safe_load((SCENARIOS / case.scenario).read_text())
    port = free_udp_port()
    res = run_case(
        workdir, case.scenario, daemon_config(case, port), sim_port=port, speed=SPEED,
        duration_s=ENGAGE_S + case.fly_s,
    )  # fmt: skip
    if res.daemon_rc != 0 or res.sim_rc != 0 or "Traceback" in res.daemon_log:
        raise FlightError(
            f"{name}: daemon exit {res.daemon_rc}, simulator exit {res.sim_rc}:\n"
            f"{res.daemon_log[-3000:]}"
        )
    assert_never_fought_the_pilot(res)
    assert_no_envelope_trip(res)  # issue 13: the real flights' cases raise no false alarm
    tr = res.truth
    switch = float(scenario["faults"]["mode_changes"][0]["t_s"])
    try:
        tracking = engagement_s(workdir / "logs", switch)
    except FlightError as exc:
        raise FlightError(f"{name}: {exc}") from exc
    check_the_scenario_is_the_real_flight(name, tr)
    engaged = tracking if case.target_start_s is None else case.target_start_s
    rec = record_from_truth(tr, engaged)
    s = flight.score(
        rec, case.radius_m, band_fraction=case.band_fraction, steady_after_s=case.steady_after_s
    )
    t, pos, tgt = rec.arrays()
    last = t >= t[-1] - 120.0
    d_last = np.hypot(pos[last, 0] - tgt[last, 0], pos[last, 1] - tgt[last, 1])
    jitter = flight.hold_roll_jitter_deg(
        workdir / "logs",
        engaged + s.capture_s + 30.0,
        float(case.vehicle["airspeed_m_s"]),
        float(case.vehicle.get("turn_efficiency", 1.0)),
    )
    v = float(case.vehicle["airspeed_m_s"])
    reversals, _ = flight.approach_reversals(workdir / "logs", v / float(case.vehicle["r_min_m"]))
    return {
        "approach_reversals": float(reversals),
        "hold_roll_jitter_deg": jitter,
        "capture_s": s.capture_s,
        "steady_rms_m": s.steady_rms_m,
        "steady_max_m": s.steady_max_m,
        "flown_radius_m": s.flown_radius_m,
        "height_range_m": s.height_max_m - s.height_min_m,
        "rms_last_120s_m": float(np.sqrt(np.mean((d_last - case.radius_m) ** 2))),
    }


@pytest.fixture(scope="session")
def fidelity_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One directory per session, shared by the xdist workers (each case flies once)."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent
    out = base / "fidelity"
    out.mkdir(exist_ok=True)
    return out


def flown(name: str, root: Path) -> dict[str, float]:
    """The case's figures: flown by the first test that asks (under a file lock), then read."""
    result = root / f"{name}.json"
    with (root / f"{name}.lock").open("w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not result.exists():
            try:
                figures: dict[str, Any] = fly(name, root / name)
            except (FlightError, AssertionError) as exc:
                figures = {"error": f"{type(exc).__name__}: {exc}"}
            result.write_text(json.dumps(figures))
    figures = json.loads(result.read_text())
    if "error" in figures:
        raise FlightError(figures["error"])
    return figures


# ---------------------------------------------------------------------------------------------
# The comparison.


def tolerance(metric: str, real: float) -> float:
    """max(30 % of the real figure, 2 m, 2 deg or 2 reversals); 1 s for times. The flown
    radius is compared as its offset from the commanded radius (30 % of 60 m would pass a stub
    flying a 42 m circle)."""
    return max(0.3 * abs(real), 1.0 if metric.endswith("_s") else 2.0)


def compared(name: str, metric: str, stub: float) -> tuple[float, float, float, bool]:
    """(stub, real, ratio, within the bound) for one figure."""
    real = float(REAL[name][metric])
    if metric == "flown_radius_m":
        r = CASES[name].radius_m
        ok = abs(stub - real) <= tolerance(metric, real - r)
    elif math.isinf(stub) or math.isinf(real):
        ok = stub == real
    else:
        ok = abs(stub - real) <= tolerance(metric, real)
    ratio = stub / real if real else math.inf
    return stub, real, ratio, ok


def table_row(name: str, metric: str, stub: float) -> str:
    stub, real, ratio, ok = compared(name, metric, stub)
    verdict = "info" if metric in SHOWN else ("match" if ok else "MISMATCH")
    if (name, metric) in KNOWN:
        verdict += " (known)"
    return (
        f"| {name} | {metric} | {stub:.2f} | {real:.2f} | {ratio:.2f} | {verdict} |"
        if math.isfinite(stub)
        else f"| {name} | {metric} | never | {real:.2f} | - | {verdict} |"
    )


def _report(line: str) -> None:
    print(f"\nFIDELITY {line}")
    out = os.environ.get("FIDELITY_TABLE")
    if out:
        with open(out, "a", encoding="utf-8") as f:
            f.write(line + "\n")


def _params() -> list[Any]:
    out = []
    for name in CASES:
        for metric in (*ASSERTED, *SHOWN):
            if metric not in REAL[name]:
                continue
            marks = []
            if (name, metric) in KNOWN:
                marks.append(
                    pytest.mark.xfail(strict=True, raises=Mismatch, reason=KNOWN[(name, metric)])
                )
            out.append(pytest.param(name, metric, marks=marks, id=f"{name}-{metric}"))
    return out


@pytest.mark.parametrize(("name", "metric"), _params())
def test_stub_matches_the_firmware(name: str, metric: str, fidelity_dir: Path) -> None:
    stub = flown(name, fidelity_dir)[metric]
    _report(table_row(name, metric, stub))
    if metric in SHOWN:
        return
    stub, real, _ratio, ok = compared(name, metric, stub)
    if not ok:
        raise Mismatch(
            f"{name} {metric}: stub {stub:.2f}, real {real:.2f} ({REAL[name]['firmware']}): "
            f"outside max(30 %, {'1 s' if metric.endswith('_s') else '2 (m, deg, reversals)'})"
        )


def test_every_case_has_its_real_figures_and_firmware() -> None:
    assert set(REAL) == set(CASES)
    for name, real in REAL.items():
        assert real["firmware"] in FIRMWARE.values(), name
        assert any(m in real for m in ASSERTED), name
        assert (SCENARIOS / CASES[name].scenario).is_file(), name
    for name, metric in KNOWN:
        assert metric in REAL[name], (name, metric)


def _steps_csv(tmp_path: Path, steps: list[tuple[float, str]]) -> Path:
    with (tmp_path / "steps.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s", "state"])
        w.writerows(steps)
    return tmp_path


def _stepping(t0_s: float, t1_s: float, state: str) -> list[tuple[float, str]]:
    return [(float(t), state) for t in np.arange(t0_s, t1_s, 0.04)]


def test_engagement_on_the_switch_heartbeat_passes_also_after_a_host_stall(
    tmp_path: Path,
) -> None:
    switch = ENGAGE_S - 0.05
    on_time = _stepping(30.0, ENGAGE_S, "DISENGAGED") + _stepping(ENGAGE_S + 0.02, 60.0, "TRACKING")
    assert engagement_s(_steps_csv(tmp_path, on_time), switch) == pytest.approx(ENGAGE_S + 0.02)
    # The CI failure's shape: no step at all from 39.96 to 40.68 s, then TRACKING.
    stalled = _stepping(30.0, ENGAGE_S, "DISENGAGED") + _stepping(ENGAGE_S + 0.68, 60.0, "TRACKING")
    assert engagement_s(_steps_csv(tmp_path, stalled), switch) == pytest.approx(ENGAGE_S + 0.68)
    # a stub stalled 0.7 s: the daemon steps on (disengaged) until the HEARTBEAT comes
    late_hb = _stepping(30.0, ENGAGE_S + 0.7, "DISENGAGED") + _stepping(40.72, 60.0, "TRACKING")
    assert engagement_s(_steps_csv(tmp_path, late_hb), switch) == pytest.approx(40.72)
    # a daemon stalled 1.5 s: no step at all, then the engagement
    long_stall = _stepping(30.0, ENGAGE_S, "DISENGAGED") + _stepping(41.5, 60.0, "TRACKING")
    assert engagement_s(_steps_csv(tmp_path, long_stall), switch) == pytest.approx(41.5)


def test_engagement_check_fails_a_missed_switch_and_a_late_start(tmp_path: Path) -> None:
    switch = ENGAGE_S - 0.05
    for late_s in (1.0, 1.2, 2.0):  # engaged on the next HEARTBEAT, after it, a later one
        missed = _stepping(30.0, ENGAGE_S + late_s - 0.01, "DISENGAGED") + _stepping(
            ENGAGE_S + late_s, 60, "TRACKING"
        )
        with pytest.raises(FlightError, match="missed the switch"):
            engagement_s(_steps_csv(tmp_path, missed), switch)
    early = _stepping(30.0, 39.0, "DISENGAGED") + _stepping(39.0, 60.0, "TRACKING")
    with pytest.raises(FlightError, match="before the pilot switched"):
        engagement_s(_steps_csv(tmp_path, early), switch)
    late_start = _stepping(ENGAGE_S + 0.3, 60.0, "TRACKING")
    with pytest.raises(FlightError, match="still starting"):
        engagement_s(_steps_csv(tmp_path, late_start), switch)
    with pytest.raises(FlightError, match="never engaged"):
        engagement_s(_steps_csv(tmp_path, _stepping(30.0, 60.0, "DISENGAGED")), switch)
