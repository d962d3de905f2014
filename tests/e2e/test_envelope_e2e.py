"""End to end (issue 13): the envelope monitor against `sitl_stub` fault scenarios.

One daemon run per autopilot flies a sequence of faults (the scenario files list them): in
each block the monitor must trip by the check named, within its stated time after the fault,
and not one setpoint may leave between the trip and the pilot's fresh entry into the engage
mode. Outside the blocks (the recaptures in between) it must not trip at all. The figures
(time to trip, height and airspeed at the trip) are printed with ``-s`` and collected in
``E2E_FIGURES`` like the other e2e cases.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from .harness import REPO, RunResult, assert_never_fought_the_pilot, free_udp_port, run_case
from .test_daemon_e2e import report

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(120)]

SPEED = 8.0
RATE_HZ = 10.0
GUIDED, OFFBOARD = 15, 6 << 16
SETPOINTS = (
    "SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_GLOBAL_INT", "COMMAND_INT", "MISSION_ITEM_INT"
)  # fmt: skip


@dataclass(frozen=True)
class Block:
    """A fault from ``start_s``; the trip expected by ``check`` within ``within_s`` of it."""

    name: str
    start_s: float
    end_s: float  # the next block cannot begin before this
    check: str | tuple[str, ...]  # the STATUSTEXT's check word(s)
    within_s: float


# response: judged once the lagged command passes 0.3 u_max, then response_time_s (5 s) of net
# bad time, plus the lag (1 s) and the 0.6 s rate window. A reversed roll makes the closed loop
# flip its own command (the net bad time then grows slower, 12.4 s measured in an early
# version of this scenario), or, late in a capture, makes the plan miss C and jump a lap
# (progress: 1.7 s). ignore: GUIDED_TIMEOUT (3 s) first, then the loiter's opposite turn
# (response, ~9.7 s), or, where the plan turns the loiter's way, the arrival slipping past
# progress_margin_s (20 s; the block was 24.5 s and missed it in 2 of 3 runs).
# telemetry: stale_telemetry_s (1 s) and two heartbeats (1 Hz). airspeed: the energy decays
# ~0.5 m/s^2 from 20 to the 16 m/s floor, then airspeed_time_s (2 s).
AP_BLOCKS = (
    Block("turn efficiency 0.4", 72.0, 80.5, "turn", 8.0),
    Block("roll reversed", 100.0, 114.5, ("turn", "no progress"), 14.0),
    Block("ignores setpoints", 134.0, 172.5, ("turn", "no progress"), 38.0),
    Block("telemetry stops", 185.0, 189.5, "no vehicle state", 3.5),
    Block("thrust loss", 194.0, 210.0, "airspeed", 15.0),
)
PX4_BLOCKS = (Block("roll stuck level", 70.0, 88.0, "turn", 7.5),)
# The setpoint check: the next ATTITUDE_TARGET (10 Hz) once engaged (the HEARTBEAT's OFFBOARD,
# 1 Hz, then the engaging step).
PX4_NAN_BLOCKS = (
    Block("attitude setpoint NaN from OFFBOARD on", 30.0, 40.0, "autopilot attitude setpoint", 1.5),
)
# After capture: a reversed roll turns the aircraft out (response, 6.7 s measured; when the
# plan's command chatters, progress from leaving 0.5 R: 14 s). Eight runs of 2026-12-24: the
# response 9.8-13.6 s, progress 15.0-16.0 s (one over the 16 s this block allowed then).
# Turn efficiency 0.55: the radial error passes 0.5 R (40 m) ~8 s after the fault; the way
# back then slips 1 s per s (progress after 20 s more, 32 s measured; the time-optimal law's
# way back is judged by progress alone, the orbit check is the other laws',
# tests/core/test_envelope.py). height: a +-10 m band here (the stub's glide loses ~0.3 m/s;
# with the shipped 30 m the turn response, weaker as the airspeed decays, trips first).
AP_ORBIT_HEIGHT_BLOCKS = (
    Block("roll reversed after capture", 105.0, 125.0, ("turn", "no progress"), 18.0),
    Block("turn efficiency 0.55 after capture", 190.0, 232.0, "no progress", 42.0),
    Block("thrust loss, airspeed floor 8 m/s, band 10 m", 238.0, 265.0, "height", 26.0),
)


def _config(name: str, port: int, envelope: dict[str, Any] | None = None) -> dict[str, Any]:
    cfg: dict[str, Any] = yaml.safe_load((REPO / "configs" / name).read_text())
    if envelope:
        cfg.setdefault("envelope", {}).update(envelope)
    # heartbeat_timeout_s stays the shipped 3 s: stale vehicle state with heartbeats arriving
    # must be the envelope's (latched) before it is NO_VEHICLE's (unlatched).
    cfg["link"] = {"autopilot": f"udpout:127.0.0.1:{port}", "autopilot_sysid": 1,
                   "heartbeat_timeout_s": 3.0}  # fmt: skip
    cfg.setdefault("log", {}).pop("dir", None)
    cfg.setdefault("output", {})["rate_hz"] = RATE_HZ
    return cfg


def _steps(res: RunResult) -> list[dict[str, str]]:
    with (res.dir / "logs" / "steps.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def _setpoints_after_trips(res: RunResult, engage_mode: int) -> list[int]:
    """Per trip (its STATUSTEXT as sent): the setpoints sent after it until a received
    HEARTBEAT shows the engage mode entered again after another mode (tlog order is the
    daemon's processing order)."""
    counts: list[int] = []
    tripped = away = False
    for _, sent, m in res.tlog:
        kind = m.get_type()
        if sent and kind == "STATUSTEXT" and m.text.startswith("envelope:"):
            counts.append(0)
            tripped, away = True, False
        elif not sent and kind == "HEARTBEAT" and m.get_srcSystem() == 1 and tripped:
            if m.custom_mode != engage_mode:
                away = True
            elif away:
                tripped = False
        elif sent and tripped and kind in SETPOINTS:
            counts[-1] += 1
    return counts


def _fly_blocks(
    tmp_path: Path,
    scenario: str,
    config: str,
    blocks: tuple[Block, ...],
    engage_mode: int,
    envelope: dict[str, Any] | None = None,
) -> None:
    port = free_udp_port()
    duration = float(yaml.safe_load((REPO / "tests/e2e/scenarios" / scenario).read_text())[
        "duration_s"])  # fmt: skip
    res = run_case(tmp_path, scenario, _config(config, port, envelope), sim_port=port, speed=SPEED,
                   duration_s=duration)  # fmt: skip
    assert res.daemon_rc == 0, res.daemon_log[-3000:]
    assert "Traceback" not in res.daemon_log, res.daemon_log[-3000:]
    assert_never_fought_the_pilot(res)
    trips = [(float(r["t_s"]), r["envelope"]) for r in _steps(res) if r.get("envelope")]
    print("\n  trips:", trips)
    tr = res.truth
    for b in blocks:
        inside = [(t, text) for t, text in trips if b.start_s <= t < b.end_s]
        assert len(inside) == 1, f"{b.name}: trips {inside} (all: {trips})"
        t_trip, text = inside[0]
        delay = t_trip - b.start_s
        i = int(np.searchsorted(tr.t_s, t_trip))
        report(
            f"envelope {scenario.split('_')[0]} {b.name}", trip_after_s=delay,
            height_m=float(tr["u_m"][i]), airspeed_m_s=float(tr["airspeed_m_s"][i]),
            text=repr(text),
        )  # fmt: skip
        checks = (b.check,) if isinstance(b.check, str) else b.check
        assert text.startswith(tuple(f"envelope: {c}" for c in checks)), f"{b.name}: {text}"
        assert 0.0 < delay <= b.within_s, f"{b.name}: tripped {delay:.1f} s after the fault"
    # no false alarm in between: every trip is one of the blocks'
    assert len(trips) == len(blocks), trips
    # sent as CRITICAL STATUSTEXTs, and nothing steered the aircraft until the pilot's re-entry
    sent = [m for m in res.sent("STATUSTEXT") if m.text.startswith("envelope:")]
    assert [m.severity for m in sent] == [2] * len(blocks)
    assert _setpoints_after_trips(res, engage_mode) == [0] * len(blocks)


def test_ardupilot_envelope_trips_in_each_fault(tmp_path: Path) -> None:
    _fly_blocks(tmp_path, "ap_envelope_faults.yaml", "ardupilot_hale_time_optimal_rates.yaml",
                AP_BLOCKS, GUIDED)  # fmt: skip


def test_px4_envelope_trips_in_each_fault(tmp_path: Path) -> None:
    _fly_blocks(tmp_path, "px4_envelope_faults.yaml", "px4_hale_path.yaml", PX4_BLOCKS, OFFBOARD)


def test_px4_envelope_trips_on_a_nan_attitude_setpoint(tmp_path: Path) -> None:
    _fly_blocks(tmp_path, "px4_envelope_nan_setpoint.yaml", "px4_hale_path.yaml", PX4_NAN_BLOCKS,
                OFFBOARD)  # fmt: skip


def test_ardupilot_envelope_orbit_and_height_trip(tmp_path: Path) -> None:
    _fly_blocks(tmp_path, "ap_envelope_orbit_height.yaml",
                "ardupilot_hale_time_optimal_rates.yaml", AP_ORBIT_HEIGHT_BLOCKS, GUIDED,
                envelope={"airspeed_min_m_s": 8.0, "height_band_m": 10.0})  # fmt: skip
