"""Every shipped PX4 config flown on real PX4 SITL, SIH airplane (docs/real_sitl.md).

PX4 takes off by itself (NAV_TAKEOFF) and holds in HOLD; the daemon streams (its proof of life
first), the pilot switches to OFFBOARD, a scripted target drives on its own link, and the
score comes from the autopilot's own telemetry. One PX4 at a time (fixed ports 14540/14550).
"""

from __future__ import annotations

import csv
import os
import re
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from companion.guidance.smoothed_synthesis import DELTA_DEFAULT, descent_rate_bound
from tests.e2e.harness import free_udp_port
from tests.real_sitl import flight
from tests.real_sitl.firmware import (
    PX4_MAIN_AUTO,
    PX4_MAIN_OFFBOARD,
    PX4_SUB_LOITER,
    px4,
    takeoff_px4,
)

AIRSPEED_M_S = 14.0  # the SIH airplane flies 12-14 m/s at its 15 m/s trim
R_M = 60.0
OFFBOARD = PX4_MAIN_OFFBOARD << 16
HOLD = (PX4_MAIN_AUTO << 16) | (PX4_SUB_LOITER << 24)
VEHICLE = {"airspeed_m_s": AIRSPEED_M_S, "r_min_m": 30.0, "roll_limit_deg": 45.0}
pytestmark = pytest.mark.timeout(2400)


def _fly(
    tmp_path: Path,
    config: str,
    target: flight.Polyline,
    duration_s: float,
    *,
    offboard: bool = True,
    **over: dict[str, Any],
) -> tuple[flight.Record, Path]:
    tport = free_udp_port()
    over.setdefault("vehicle", {})
    over["vehicle"] = {**VEHICLE, **over["vehicle"]}
    over.setdefault("guidance", {"radius": R_M})
    cfg = flight.daemon_config(config, "udpin:127.0.0.1:14540", tport, **over)
    with px4(tmp_path / "sitl") as (_proc, pilot):
        takeoff_px4(pilot)
        with flight.daemon(tmp_path, cfg) as d:
            engage = (lambda: pilot.set_mode_px4(PX4_MAIN_OFFBOARD)) if offboard else (lambda: None)
            rec = flight.fly(
                pilot,
                target,
                tport,
                engage=engage,
                engage_mode=OFFBOARD if offboard else HOLD,
                duration_s=duration_s,
                daemon_proc=d,
            )
    rec.save(tmp_path / "record.json")
    return rec, tmp_path / "log"


def _engaged_height(rec: flight.Record) -> float:
    return rec.pos[0][2]


def _last_rms(rec: flight.Record, radius_m: float, window_s: float = 120.0) -> float:
    t, pos, tgt = rec.arrays()
    sel = t >= t[-1] - window_s
    d = np.hypot(pos[sel, 0] - tgt[sel, 0], pos[sel, 1] - tgt[sel, 1])
    return float(np.sqrt(np.mean((d - radius_m) ** 2)))


TARGET_3 = flight.u_turn_road(3.0, north_m=300.0)


def test_path_beats_the_do_orbit_baseline_around_a_3_m_s_target(tmp_path: Path) -> None:
    base, _ = _fly(
        tmp_path / "orbit", "px4_hale_autopilot_loiter.yaml", TARGET_3, 300.0, offboard=False
    )
    rec, _log = _fly(tmp_path / "path", "px4_hale_path.yaml", TARGET_3, 300.0)
    s = flight.score(rec, R_M, band_fraction=0.05)
    b_rms, p_rms = _last_rms(base, R_M), _last_rms(rec, R_M)
    h0 = _engaged_height(rec)
    flight.report("px4 path, target 3 m/s, R 60 m", s.line())
    flight.report(
        "px4 DO_ORBIT baseline, target 3 m/s, R 60 m",
        f"{flight.score(base, R_M).line()}; last 120 s RMS {b_rms:.2f} m",
    )
    flight.report(
        "px4 path vs DO_ORBIT",
        f"last 120 s RMS path {p_rms:.2f} m, DO_ORBIT "
        f"{b_rms:.2f} m, ratio {b_rms / max(p_rms, 1e-9):.1f}",
    )
    assert np.isfinite(s.capture_s)
    # the baseline is a baseline: PX4 flew the orbit it was given (an envelope trip that
    # stopped the DO_ORBIT stream once made it 627 m, and the ratio "passed")
    assert b_rms <= 0.25 * R_M
    assert s.steady_rms_m <= 0.02 * R_M and 2.0 * p_rms <= b_rms
    assert h0 - 5.0 <= s.height_min_m and s.height_max_m <= h0 + 5.0
    # +-15 % of the airspeed PX4 flies in its own orbit on the same run (the SIH airplane: 12-14
    # m/s at its 15 m/s FW_AIRSPD_TRIM; still accelerating when it reaches HOLD after take-off)
    own = float(np.median(base.airspeed_m_s))
    assert s.airspeed_min_m_s >= 0.85 * own and s.airspeed_max_m_s <= 1.15 * own


def test_smooth_path_around_a_3_m_s_target(tmp_path: Path) -> None:
    """Issue 12 §2: the smoothed synthesis flown as path setpoints, the road of the case above."""
    rec, log = _fly(
        tmp_path, "px4_hale_path.yaml", TARGET_3, 300.0, guidance={"radius": R_M, "law": "smooth"}
    )
    s = flight.score(rec, R_M, band_fraction=0.05)
    h0 = _engaged_height(rec)
    t_plan = flight.planned_time_s(log)
    flight.report(
        "px4 path smooth, target 3 m/s, R 60 m",
        f"planned {t_plan:.1f} s, {s.line()}; last 120 s RMS {_last_rms(rec, R_M):.2f} m",
    )
    # T falls at >= 1 - delta/4 of real time (smoothed_synthesis); the 10 s is NPFG's own
    # entry into C (ab3d1df: 29.7 s for T = 21.9 s)
    assert s.capture_s <= 1.1 * t_plan / descent_rate_bound(DELTA_DEFAULT) + 10.0
    assert s.steady_rms_m <= 0.02 * R_M
    assert h0 - 5.0 <= s.height_min_m and s.height_max_m <= h0 + 5.0


def test_path_still_target(tmp_path: Path) -> None:
    rec, _ = _fly(tmp_path, "px4_hale_path.yaml", flight.still(north_m=300.0), 240.0)
    s = flight.score(rec, R_M, band_fraction=0.05)
    flight.report("px4 path, still target, R 60 m", s.line())
    assert s.steady_rms_m <= 1.0


def test_male_lyapunov3d_reaches_its_circle_above_the_target(tmp_path: Path) -> None:
    """The circle 130 m above the target (the aircraft engages at 100 m): a 30 m climb."""
    rec, _log = _fly(
        tmp_path,
        "px4_male_lyapunov3d.yaml",
        flight.still(north_m=300.0),
        300.0,
        guidance={"radius": R_M, "height_above_target_m": 130.0, "eps_m": 5.0},
        vehicle={"roll_rate_max_rad_s": 0.5, "pitch_rate_max_rad_s": 0.5},
    )
    s = flight.score(rec, R_M, band_fraction=0.10)
    t, pos, _ = rec.arrays()
    # the plan's height: the circle's altitude, joined from the engaged height; no overshoot
    # beyond +-20 m of the band between the two
    lo, hi = min(_engaged_height(rec), 130.0) - 20.0, max(_engaged_height(rec), 130.0) + 20.0
    late = pos[t >= t[-1] - 60.0, 2]
    flight.report(
        "px4 male lyapunov3d, still target, R 60 m, 130 m above",
        f"{s.line()}; late height {late.min():.1f}..{late.max():.1f} m",
    )
    assert np.isfinite(s.capture_s)
    assert lo <= pos[:, 2].min() and pos[:, 2].max() <= hi
    assert np.all(np.abs(late - 130.0) <= 20.0)


def _clock_errors(log: Path) -> tuple[list[float], int]:
    """Each sent setpoint's time_boot_ms against PX4's own clock at that moment: the last
    received ATTITUDE's stamp plus the wall time since (PX4 SIH runs at real time)."""
    from tests.e2e.harness import read_tlog

    last: tuple[float, float] | None = None
    errs: list[float] = []
    for wall, sent, m in read_tlog(log / "companion.tlog"):
        kind = m.get_type()
        if not sent and kind == "ATTITUDE" and m.get_srcSystem() == 1:
            last = (wall, m.time_boot_ms / 1000.0)
        elif sent and kind == "SET_POSITION_TARGET_GLOBAL_INT" and last is not None:
            errs.append(m.time_boot_ms / 1000.0 - (last[1] + (wall - last[0])))
    reboots = len(re.findall(r"reboot", (log.parent / "daemon.log").read_text()))
    return errs, reboots


def test_clock_over_ten_minutes_and_one_real_reboot(tmp_path: Path) -> None:
    rec, log = _fly(
        tmp_path,
        "px4_hale_path.yaml",
        flight.still(north_m=300.0),
        float(os.environ.get("REAL_SITL_CLOCK_S", "600")),
    )
    errs, reboots = _clock_errors(log)
    worst = max(abs(e) for e in errs)
    flight.report(
        "px4 clock",
        f"{len(errs)} setpoints over {rec.t_s[-1] - rec.t_s[0]:.0f} s, "
        f"max |daemon time - PX4 time| {worst * 1000:.0f} ms, reboots {reboots}",
    )
    assert worst <= 0.1 and reboots == 0
    steps = list(csv.DictReader((log / "steps.csv").open(newline="")))
    states = [r["state"] for r in steps[len(steps) // 3 :]]
    assert "PREDICTING" not in states


def test_a_real_px4_restart_is_recognised_once(tmp_path: Path) -> None:
    tport = free_udp_port()
    cfg = flight.daemon_config(
        "px4_hale_path.yaml",
        "udpin:127.0.0.1:14540",
        tport,
        vehicle=VEHICLE,
        guidance={"radius": R_M},
    )
    with flight.daemon(tmp_path, cfg):
        for run in ("first", "second"):
            with px4(tmp_path / f"sitl-{run}") as (_proc, pilot):
                end = time.monotonic() + 40.0
                while time.monotonic() < end:
                    pilot.pump(0.2)
    text = (tmp_path / "daemon.log").read_text()
    n = len(re.findall(r"reboot", text))
    flight.report("px4 restart", f"reboots recognised: {n}")
    assert n == 1
