"""Every shipped ArduPlane config flown on real ArduPlane SITL (docs/real_sitl.md).

Each case: SITL takes off in TAKEOFF mode, the daemon starts with a shipped config (only the
link, the airspeed, the turn efficiency, the radius and the target overridden), the pilot
switches to GUIDED, a scripted target drives on its own link, and the score comes from the
autopilot's own telemetry.
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from companion.guidance.smoothed_synthesis import DELTA_DEFAULT, descent_rate_bound
from tests.e2e.harness import free_udp_port
from tests.real_sitl import flight
from tests.real_sitl.firmware import ARDUPLANE_MODES, Pilot, arduplane, takeoff_arduplane

SPEEDUP = float(os.environ.get("REAL_SITL_SPEEDUP", "3"))
# plane.parm's AIRSPEED_CRUISE is 22 m/s equivalent airspeed; at the SITL field's 684 m it
# flies 23.5 m/s true (its ground speed in still air), and the laws need the true speed.
AIRSPEED_M_S = 23.5
# The tightest turn at the config's 45 degree roll limit: V^2 / (eta g) = 80.4 m at 23.5 m/s.
R_MIN_M = 85.0

# Measured on this plane model (docs/real_sitl.md): it turns at 0.70 g tan(bank) / V.
TURN_EFFICIENCY = 0.70
# Measured like the turn efficiency, an airframe figure the tier overrides: plane.parm's
# RLL2SRV_TCONST 0.25 s with RLL2SRV_RMAX 90 deg/s make a 90-degree bank reversal take about a
# second; the turn rate lags a step by about half of it.
TURN_LAG_S = 0.5
VEHICLE = {
    "airspeed_m_s": AIRSPEED_M_S,
    "turn_efficiency": TURN_EFFICIENCY,
    "r_min_m": R_MIN_M,
    "turn_lag_s": TURN_LAG_S,
}
GUIDED = ARDUPLANE_MODES["GUIDED"]
pytestmark = pytest.mark.timeout(2400)


def _fly(
    tmp_path: Path,
    config: str,
    target: flight.Polyline,
    duration_s: float,
    *,
    radius: float | str,
    law: str = "time-optimal",
    events: Callable[[Pilot], dict[float, Callable[[], None]]] | None = None,
    guidance: dict[str, Any] | None = None,
    link_cut: flight.LinkCut | None = None,
    **over: dict[str, Any],
) -> tuple[flight.Record, Path, Pilot]:
    """Fly ``target`` for ``duration_s`` after the engagement; ``link_cut``: the autopilot's
    link runs through that relay (its events cut it)."""
    port, tport = free_udp_port(), free_udp_port()
    cfg = flight.daemon_config(
        config,
        f"udpin:127.0.0.1:{port}",
        tport,
        vehicle=VEHICLE,
        guidance={"radius": radius, "law": law, **(guidance or {})},
        **over,
    )
    with contextlib.ExitStack() as stack:
        sitl_port = port
        if link_cut is not None:
            stack.enter_context(link_cut.relaying(port))
            sitl_port = link_cut.port
        _proc, pilot = stack.enter_context(arduplane(tmp_path / "sitl", sitl_port, SPEEDUP))
        takeoff_arduplane(pilot)
        with flight.daemon(tmp_path, cfg) as d:
            rec = flight.fly(
                pilot,
                target,
                tport,
                engage=lambda: pilot.set_mode_arduplane("GUIDED"),
                engage_mode=GUIDED,
                duration_s=duration_s,
                daemon_proc=d,
                events=events(pilot) if events else None,
            )
    rec.save(tmp_path / "record.json")
    return rec, tmp_path / "log", pilot


def _steps(log: Path) -> list[dict[str, str]]:
    with (log / "steps.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def _radius(log: Path) -> float:
    rows = [r for r in _steps(log) if r["state"] == "TRACKING" and r["circle_radius_m"]]
    return float(rows[-1]["circle_radius_m"])


def _engaged_height(rec: flight.Record) -> float:
    return rec.pos[0][2]


ROAD_6 = flight.u_turn_road(6.0)
CONVOY_25 = flight.convoy_corners(5.5)  # 25 % of the 22 m/s cruise
# Its corners' v^2 / r (15 m arcs), which radius: auto leaves turn for. Without it (R 131-136 m)
# the corner met flying against the convoy needs 26 % more turn than the airframe has: the
# plane flew it at its limit for 1.5-5 s and drifted out by up to 11.2 m, 3 of 6 flights over
# 3 % of R on 2026-12-24, depending only on where on the orbit the third corner came
# (docs/real_sitl.md).
CONVOY_25_ACCEL_M_S2 = 5.5**2 / 15.0


@pytest.mark.parametrize(
    ("name", "target", "radius"),
    [
        ("u-turn road 6 m/s, R 200 m", ROAD_6, 200.0),
        # issue 12 §2: the smoothed synthesis, on the same road
        ("smooth: u-turn road 6 m/s, R 200 m", ROAD_6, 200.0),
        ("convoy 25 % with corners, R auto", CONVOY_25, "auto"),
        ("still target, R 100 m", flight.still(), 100.0),
        pytest.param(
            "still target, R min",
            flight.still(),
            "min",
            marks=pytest.mark.xfail(
                strict=False,
                reason="R = r_min leaves no bank to tighten with: the plane's TECS swings the "
                "airspeed +-3.5 %, so at the u_max bank its radius swings +-7 % (flown 84-91 m "
                "for 85); the slide law can only widen (docs/real_sitl.md)",
            ),
        ),
    ],
)
def test_rates(tmp_path: Path, name: str, target: flight.Polyline, radius: float | str) -> None:
    law = "smooth" if name.startswith("smooth") else "time-optimal"
    corners = {"radius_target_accel_m_s2": CONVOY_25_ACCEL_M_S2} if target is CONVOY_25 else {}
    rec, log, _ = _fly(
        tmp_path,
        "ardupilot_hale_time_optimal_rates.yaml",
        target,
        300.0,
        radius=radius,
        law=law,
        guidance=corners,
    )
    r = _radius(log)
    t_plan = flight.planned_time_s(log)
    # radius auto moves with the target's and the wind's estimates: score against it
    s = flight.score(
        rec,
        flight.radius_series(log) if radius == "auto" else r,
        band_fraction=0.03,
        steady_after_s=30.0,
    )
    h0 = _engaged_height(rec)
    assert rec.engaged_t_s is not None
    jitter = flight.hold_roll_jitter_deg(
        log, rec.engaged_t_s + s.capture_s + 30.0, AIRSPEED_M_S, TURN_EFFICIENCY
    )
    reversals, approach_s = flight.approach_reversals(log, AIRSPEED_M_S / R_MIN_M)
    flight.report(
        f"arduplane rates, {name}",
        f"R {r:.1f} m, planned {t_plan:.1f} s, {s.line()}, hold roll jitter {jitter:.1f} deg, "
        f"{reversals} bank reversals in the {approach_s:.1f} s approach",
    )
    # smooth: its minimum time falls at >= 1 - delta/4 of real time (smoothed_synthesis)
    slack = 1.0 / descent_rate_bound(DELTA_DEFAULT) if law == "smooth" else 1.0
    assert s.capture_s <= 1.1 * slack * t_plan + 10.0
    # the hold does not limit-cycle against the roll loop (14-18 deg at 0.8 Hz with the course
    # gain of 2 /s; 1.4-4.6 deg with 1 /s and the lead)
    assert not jitter > 6.0
    # the approach is the plan's turn-straight-turn, not alternating full bank (the correction
    # horizon, docs/design.md; 23 reversals in 20 s without it)
    assert reversals <= 4
    assert s.steady_rms_m <= 0.01 * r and s.steady_max_m <= 0.03 * r
    assert h0 - 5.0 <= s.height_min_m and s.height_max_m <= h0 + 5.0
    own = rec.own_airspeed_m_s  # VFR_HUD's airspeed in TAKEOFF's loiter: the trim
    assert s.airspeed_min_m_s >= 0.9 * own and s.airspeed_max_m_s <= 1.1 * own


def test_waypoints(tmp_path: Path) -> None:
    rec, log, _ = _fly(tmp_path, "ardupilot_hale_waypoints.yaml", ROAD_6, 300.0, radius=200.0)
    r = _radius(log)
    s = flight.score(rec, r, band_fraction=0.10, steady_after_s=0.0)
    flight.report("arduplane waypoints, u-turn road 6 m/s, R 200 m", s.line())
    assert math.isfinite(s.capture_s) and s.steady_rms_m <= 0.05 * r


def test_rates_beat_the_autopilot_loiter_baseline(tmp_path: Path) -> None:
    base, _blog, _ = _fly(
        tmp_path / "loiter", "ardupilot_hale_autopilot_loiter.yaml", ROAD_6, 240.0, radius=200.0
    )
    rates, _rlog, _ = _fly(
        tmp_path / "rates", "ardupilot_hale_time_optimal_rates.yaml", ROAD_6, 240.0, radius=200.0
    )
    b = flight.score(base, 200.0, band_fraction=0.05)
    # the baseline may never settle in its band: score both over the last 120 s
    t_b, t_r = np.array(base.t_s), np.array(rates.t_s)
    rms = []
    for rec, t in ((base, t_b), (rates, t_r)):
        _, pos, tgt = rec.arrays()
        sel = t >= t[-1] - 120.0
        d = np.hypot(pos[sel, 0] - tgt[sel, 0], pos[sel, 1] - tgt[sel, 1])
        rms.append(float(np.sqrt(np.mean((d - 200.0) ** 2))))
    flight.report(
        "arduplane autopilot-loiter baseline, u-turn road 6 m/s, R 200 m",
        f"{b.line()}; last 120 s RMS {rms[0]:.2f} m",
    )
    flight.report(
        "arduplane rates vs baseline",
        f"last 120 s RMS rates {rms[1]:.2f} m, "
        f"baseline {rms[0]:.2f} m, ratio {rms[0] / max(rms[1], 1e-9):.1f}",
    )
    assert rms[1] * 5.0 <= rms[0]


def test_pilot_mode_change_mid_orbit_stops_the_setpoints(tmp_path: Path) -> None:
    def events(pilot: Pilot) -> dict[float, Callable[[], None]]:
        return {150.0: lambda: pilot.set_mode_arduplane("LOITER")}

    rec, log, _ = _fly(
        tmp_path,
        "ardupilot_hale_time_optimal_rates.yaml",
        ROAD_6,
        170.0,
        radius=200.0,
        events=events,
    )
    from tests.e2e.harness import read_tlog  # the daemon's own record of what it sent

    away, after = False, 0
    for _, sent, m in read_tlog(log / "companion.tlog"):
        if not sent and m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
            away = away or m.custom_mode == ARDUPLANE_MODES["LOITER"]
        elif sent and away and m.get_type() == "SET_ATTITUDE_TARGET":
            after += 1
    flight.report("arduplane pilot mode change", f"setpoints after LOITER heartbeat: {after}")
    assert any(mode == ARDUPLANE_MODES["LOITER"] for mode in rec.mode)
    assert after == 0


def test_link_loss_lets_guided_timeout_take_over(tmp_path: Path) -> None:
    """The daemon dies mid-orbit: after GUIDED_TIMEOUT the plane loiters at its last guided
    point instead of holding the last roll (ModeGuided::update's forced-roll timeout)."""
    port, tport = free_udp_port(), free_udp_port()
    cfg = flight.daemon_config(
        "ardupilot_hale_time_optimal_rates.yaml",
        f"udpin:127.0.0.1:{port}",
        tport,
        vehicle=VEHICLE,
        guidance={"radius": 200.0},
    )
    with arduplane(tmp_path / "sitl", port, SPEEDUP) as (_proc, pilot):
        takeoff_arduplane(pilot)
        with flight.daemon(tmp_path, cfg) as d:
            rec = flight.fly(
                pilot,
                flight.still(),
                tport,
                engage=lambda: pilot.set_mode_arduplane("GUIDED"),
                engage_mode=GUIDED,
                duration_s=150.0,
                daemon_proc=d,
            )
            rec.save(tmp_path / "record.json")
            d.kill()
            d.wait(10)
        t_kill = pilot.time_boot_s()
        assert t_kill is not None
        heights: list[float] = []
        pilot.wait(
            "60 s after the link loss", lambda: (pilot.time_boot_s() or 0) > t_kill + 60, 200.0
        )
        end = t_kill + 90.0
        while (pilot.time_boot_s() or 0) < end:
            pilot.pump(0.1)
            assert pilot.last is not None
            g = pilot.last["GLOBAL_POSITION_INT"]
            heights.append(g.relative_alt * 1e-3)
        mode = pilot.mode()
    flight.report(
        "arduplane link loss",
        f"mode after 60 s {mode}, height {min(heights):.1f}..{max(heights):.1f} m",
    )
    assert mode == GUIDED  # still GUIDED: loitering at the guided point, not a fly-away
    assert max(heights) - min(heights) < 15.0


def test_a_stream_rate_arduplane_refuses_is_lowered_to_its_fastest(tmp_path: Path) -> None:
    """At its default SCHED_LOOP_RATE 50 ArduPlane DENIES a 50 Hz stream
    (GCS_MAVLINK::set_message_interval) and keeps the old rate (1 Hz): the daemon logs the
    refusal, asks 40 Hz (link/stream_rate.py), and the positions then come at 40 Hz (what
    sitl_stub's ArduPlane now does too)."""
    from pymavlink import mavutil

    port, tport = free_udp_port(), free_udp_port()
    cfg = flight.daemon_config(
        "ardupilot_hale_time_optimal_rates.yaml",
        f"udpin:127.0.0.1:{port}",
        tport,
        vehicle=VEHICLE,
        output={"rate_hz": 50.0},
    )
    with (
        arduplane(tmp_path / "sitl", port, SPEEDUP) as (_proc, pilot),
        flight.daemon(tmp_path, cfg) as d,
    ):
        t0 = pilot.time_boot_s() or 0.0
        pilot.wait("30 s of flight time", lambda: (pilot.time_boot_s() or 0) > t0 + 30, 120.0)
        assert d.poll() is None
    log = (tmp_path / "daemon.log").read_text()
    refusals = log.count(
        "autopilot refused a stream rate (MAV_CMD_SET_MESSAGE_INTERVAL: MAV_RESULT_DENIED): "
        "output.rate_hz = 50 Hz is above ArduPlane's 0.8 x SCHED_LOOP_RATE"
    )
    lowered = log.count("after a refused stream rate of 50 Hz: asking 40 Hz")
    asked: list[tuple[float, float]] = []  # (wall s, GLOBAL_POSITION_INT interval us asked)
    stamps: list[tuple[float, float]] = []  # (wall s, time_boot_ms / 1000)
    tlog = mavutil.mavlink_connection(str(tmp_path / "log" / "companion.tlog"))
    while (m := tlog.recv_match()) is not None:
        t = m._timestamp  # the tlog's own stamp: when the daemon read or sent it
        if m.get_type() == "COMMAND_LONG" and m.command == 511 and int(m.param1) == 33:
            asked.append((t, m.param2))
        elif m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == 1:
            stamps.append((t, m.time_boot_ms / 1000.0))
    lowered_at = [t for t, us in asked if us == 25_000.0]
    assert lowered_at, f"40 Hz never asked; GLOBAL_POSITION_INT intervals asked: {asked}"
    t_lowered = lowered_at[0]
    before = [s for t, s in stamps if asked[0][0] < t < t_lowered]
    after = [s for t, s in stamps if t > t_lowered + 1.0]
    rate_before = (len(before) - 1) / (before[-1] - before[0]) if len(before) > 2 else 0.0
    span = after[-1] - after[0]
    rate = (len(after) - 1) / span
    flight.report(
        "arduplane 50 Hz asked",
        f"{refusals} refusals logged; 40 Hz asked {t_lowered - asked[0][0]:.1f} s (wall) after "
        f"the first request; GLOBAL_POSITION_INT at {rate_before:.1f} Hz before, {rate:.1f} Hz "
        f"over the {span:.0f} s after",
    )
    assert refusals == 1  # position and attitude refused alike: one line for both
    assert lowered == 1 and [us for _, us in asked][:1] == [20_000.0]
    assert rate_before < 36.0  # it was refused: the old rate stayed until 40 Hz was asked
    assert span > 10.0 and 36.0 <= rate <= 41.0


def test_a_link_dropout_mid_orbit_keeps_the_orbit(tmp_path: Path) -> None:
    """The e2e gauntlet's first fault on the firmware: the link between ArduPlane and the daemon
    drops every datagram for 1.5 s of flight mid-orbit (a UDP relay, ``flight.LinkCut``). With
    the gauntlet's ``link.heartbeat_timeout_s`` of 1 s the daemon disengages on the stale
    vehicle state and re-engages when it comes back, its commands forgotten; the plane flies
    its last roll meanwhile (under GUIDED's timeout). It must pick the orbit up where it is,
    not replan a detour. An end-to-end test of the dropout on the firmware; the guard of the
    re-engagement's forecast (at R = r_min it flew straight and replanned a 13 s swing to 9 m
    outside on the stub) is tests/core's test_a_re_engagement_on_c_at_r_min_keeps_the_orbit.
    R 100 m: at R = r_min this plane's hold already swings 14 m (the xfail of test_rates),
    which would hide any detour."""
    cut_s, back_s, radius = 120.0, 121.5, 100.0
    relay = flight.LinkCut()
    rec, log, _ = _fly(
        tmp_path,
        "ardupilot_hale_time_optimal_rates.yaml",
        flight.still(),
        200.0,
        radius=radius,
        events=lambda _pilot: {cut_s: relay.setter(True), back_s: relay.setter(False)},
        link_cut=relay,
        link={"heartbeat_timeout_s": 1.0},
    )
    assert rec.engaged_t_s is not None
    t_cut = rec.engaged_t_s + cut_s
    steps = [(float(s["t_s"]), s["state"], s["cmd_kind"]) for s in _steps(log)]
    away = [t for t, state, _ in steps if t_cut <= t < t_cut + 10.0 and state != "TRACKING"]
    assert away, "the daemon never disengaged over the dropout"
    back = next((s for s in steps if s[0] > away[-1] and s[1] == "TRACKING"), None)
    assert back is not None, f"no TRACKING step after the dropout (last away {away[-1]:.1f} s)"
    t_back, _, kind_back = back
    r = _radius(log)
    t, pos, tgt = rec.arrays()
    err = np.abs(np.hypot(pos[:, 0] - tgt[:, 0], pos[:, 1] - tgt[:, 1]) - r)
    before = float(err[(t >= t_cut - 30.0) & (t < t_cut)].max())
    after = float(err[(t >= t_back) & (t < t_back + 40.0)].max())
    flight.report(
        f"arduplane link dropout 1.5 s, R {r:.1f} m",
        f"{relay.dropped} datagrams dropped; disengaged {away[0] - t_cut:.2f} s after the cut, "
        f"TRACKING again {t_back - t_cut:.2f} s after it ({kind_back}); max radial error "
        f"{before:.2f} m over the 30 s before, {after:.2f} m over the 40 s after",
    )
    assert relay.dropped > 0 and t_back - t_cut < 5.0
    assert after <= max(before, 0.01 * r) + 0.02 * r  # no detour
