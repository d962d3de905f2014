"""End to end: `companion run` (the shipped configs) against `python -m sitl_stub` on loopback.

Scored from the simulator's ground truth. Each case also checks what the daemon sent (its tlog):
it never armed, never changed modes, never wrote a parameter, and it stopped with exit 0 on
SIGTERM. Figures are printed (run with ``-s``) for the closing note; bounds are asserted.
The simulator runs at ``SPEED`` (8) x real time; the shipped configs are used as they are except for
the link (a free loopback port) and, where noted, the control rate (the CPU budget at SPEED).
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from companion.guidance.time_optimal import plan_to_circle

from .harness import (
    REPO,
    RunResult,
    Truth,
    assert_never_fought_the_pilot,
    assert_no_envelope_trip,
    assert_sent_only_allowed,
    believed_heading_error_rad,
    free_udp_port,
    largest_step_gap_s,
    run_case,
)

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(150)]

SPEED = 8.0
R_MIN_M = 80.0
V_M_S = 20.0
LAP_S = 2 * math.pi * R_MIN_M / V_M_S


def shipped(name: str, port: int, **sections: dict[str, Any]) -> dict[str, Any]:
    """A shipped config (configs/NAME) with the link pointed at the simulator on ``port``."""
    cfg: dict[str, Any] = yaml.safe_load((REPO / "configs" / name).read_text())
    cfg["link"] = {
        "autopilot": f"udpout:127.0.0.1:{port}",
        "autopilot_sysid": 1,
        "heartbeat_timeout_s": 1.0,
    }
    cfg.setdefault("log", {}).pop("dir", None)
    # 10 Hz keeps the daemon ahead of a 4x simulator on a loaded 2-core machine.
    cfg.setdefault("output", {})["rate_hz"] = 10.0
    for key, values in sections.items():
        cfg.setdefault(key, {}).update(values)
    return cfg


def fly(
    tmp_path: Path,
    scenario: str,
    cfg_name: str,
    duration_s: float,
    *,
    latch: bool = False,
    speed: float = SPEED,
    **sections: Any,
) -> RunResult:
    """Fly one case. ``latch``: the simulator pushes to the daemon (``--out``), the daemon
    listens (udpin) and latches the autopilot (``autopilot_sysid: null``)."""
    port = free_udp_port()
    cfg = shipped(cfg_name, port, **sections)
    outs: tuple[str, ...] = ()
    if latch:
        listen = free_udp_port()
        cfg["link"].update(autopilot=f"udpin:127.0.0.1:{listen}", autopilot_sysid=None)
        outs = (f"udp:127.0.0.1:{listen}",)
    res = run_case(
        tmp_path, scenario, cfg, sim_port=port, speed=speed, duration_s=duration_s,
        sim_outs=outs,
    )  # fmt: skip
    assert res.daemon_rc == 0, f"daemon exit {res.daemon_rc}:\n{res.daemon_log[-3000:]}"
    assert res.sim_rc == 0
    assert "Traceback" not in res.daemon_log, res.daemon_log[-3000:]
    assert_never_fought_the_pilot(res)
    assert_sent_only_allowed(res, cfg)  # issue 11: the allow-list, on what really left
    assert_no_envelope_trip(res)  # issue 13: no false alarm in any shipped case
    hb = res.sent("HEARTBEAT")
    assert hb and all(m.type == 18 and m.autopilot == 8 for m in hb)
    return res


ENGAGE_MODES = ("GUIDED", "OFFBOARD")


def engage_index(tr: Truth, modes: tuple[str, ...] = ENGAGE_MODES) -> int:
    """First truth row in an engage mode at which the autopilot reports one of our commands
    (PX4's pre-OFFBOARD stream, flown by nobody, does not count)."""
    prefixes = ("SET_ATTITUDE_TARGET", "DO_REPOSITION", "SET_POSITION_TARGET", "DO_ORBIT")
    for i, (c, m) in enumerate(zip(tr.commands, tr.modes, strict=True)):
        if m in modes and c.startswith(prefixes):
            return i
    raise AssertionError("the autopilot never took a command from the daemon")


def capture_index(err_m: np.ndarray, start: int, band_m: float) -> int:
    for j in range(start, len(err_m)):
        if abs(err_m[j]) <= band_m:
            return j
    closest = float(np.nanmin(np.abs(err_m[start:])))
    raise AssertionError(f"never within {band_m:.1f} m of the circle; closest {closest:.1f} m")


def steady(
    tr: Truth, err_m: np.ndarray, after_t_s: float, until_t_s: float | None = None
) -> tuple[float, float, float]:
    """(mean, RMS, max |.|) of the radial error over [after_t_s, until_t_s]."""
    t = tr.t_s
    sel = (t >= after_t_s) & (t <= (until_t_s if until_t_s is not None else np.inf))
    e = err_m[sel]
    assert len(e) > 20, "too little steady-state data"
    return float(np.mean(e)), float(np.sqrt(np.mean(e**2))), float(np.max(np.abs(e)))


def report(name: str, **figures: float) -> None:
    text = " ".join(
        f"{k}={v:.2f}" if isinstance(v, float) else f"{k}={v}" for k, v in figures.items()
    )
    print(f"\nE2E {name}: {text}")
    out = os.environ.get("E2E_FIGURES")
    if out:  # collect the figures of a whole (parallel) run for the closing note
        with open(out, "a", encoding="utf-8") as f:
            f.write(f"E2E {name}: {text}\n")


# --------------------------------------------------------------------------------------------
# Stationary target: the paper's base case, every style on both profiles.


@pytest.mark.parametrize(
    ("profile", "scenario", "config", "law"),
    [
        ("ardupilot", "ap_stationary.yaml", "ardupilot_hale_time_optimal_rates.yaml",
         "time-optimal"),
        ("px4", "px4_stationary.yaml", "px4_hale_path.yaml", "time-optimal"),
        # smooth around C of 1.5 r_min, where the field hold has room to correct (docs/design.md)
        ("ardupilot", "ap_stationary.yaml", "ardupilot_hale_time_optimal_rates.yaml", "smooth"),
        ("px4", "px4_stationary.yaml", "px4_hale_path.yaml", "smooth"),
    ],
)  # fmt: skip
def test_stationary_time_optimal_rates_capture_and_hold(
    tmp_path: Path, profile: str, scenario: str, config: str, law: str
) -> None:
    radius = 1.5 * R_MIN_M if law == "smooth" else R_MIN_M
    guidance: dict[str, Any] = {"law": law, "radius": radius if law == "smooth" else "min"}
    # PX4's path setpoints at 10 Hz, flown at 8 x under CI's load: a 40 ms stall of the daemon's
    # process is 0.3 s of flight, over which PX4 flies on from a stale path point, turns less,
    # and leaves the turning centre 1.5 m out; at R = r_min only the slide brings it back,
    # over ~10 s (CI 2026-12-25: 2.21 m in the last lap, steps 0.26-0.36 s apart in its
    # steps.csv, for 0.73 m in 4 runs without the stalls). At 4 x a stall is half that flight.
    speed = SPEED if profile == "ardupilot" else SPEED / 2.0
    res = fly(tmp_path, scenario, config, 110.0, speed=speed, guidance=guidance)
    tr = res.truth
    err = tr.radial_error_m(radius)
    i0 = engage_index(tr)
    x = tr["e_m"][i0] - tr["tgt_e_m"][i0]
    y = tr["n_m"][i0] - tr["tgt_n_m"][i0]
    t_opt = plan_to_circle(
        x, y, tr["heading_rad"][i0], R_MIN_M, speed_m_s=V_M_S, circle_radius_m=radius
    ).time_s
    j = capture_index(err, i0, 0.02 * R_MIN_M)
    t_cap = tr.t_s[j] - tr.t_s[i0]
    _mean, rms, worst = steady(tr, err, tr.t_s[j] + LAP_S)
    _, last_rms, last_worst = steady(tr, err, tr.t_s[-1] - LAP_S)
    settled = [t for t, e in zip(tr.t_s[j:], err[j:], strict=True) if abs(e) > 0.02 * R_MIN_M]
    report(
        f"{profile} stationary {law}",
        capture_s=t_cap, t_opt_s=t_opt, capture_ratio=t_cap / t_opt,
        after_1_lap_rms_m=rms, after_1_lap_max_m=worst, last_lap_rms_m=last_rms,
        last_lap_max_m=last_worst,
        within_2pct_after_s=(settled[-1] - tr.t_s[j]) if settled else 0.0,
        largest_step_gap_s=largest_step_gap_s(res),
    )  # fmt: skip
    if law == "smooth":
        # smoothed_synthesis: the minimum time T falls at >= 1 - delta/4 (0.875) of real time
        assert 0.95 * t_opt <= t_cap <= t_opt / 0.875
    elif profile == "ardupilot":
        # The scenario's roll loop (ArduPlane SITL's: 0.5 s behind, 90 deg/s) takes 1 s from one
        # bank limit to the other; the Dubins plan's turn rate switches at once (18.2 s for
        # 17.2 s measured; 0.97 x with a roll that followed at once).
        assert abs(t_cap - t_opt) <= 0.05 * t_opt + 1.0
    else:
        assert abs(t_cap - t_opt) <= 0.05 * t_opt
    # The heading is the position report's instant's. The stub's PX4 sends its attitude up to
    # 100 ms before the position it is joined to (real PX4 SIH: 20-32 ms; the stub's ArduPlane,
    # as ArduPlane, in one bucket). Read as it came (-26 mrad in the turn), it left the slide
    # law a 2 m dead zone (CI, 2026-12-25: held 1.9 m off the circle for 85 s).
    heading_err = believed_heading_error_rad(res)
    assert abs(float(np.median(heading_err))) <= 0.005, np.median(heading_err)
    setpoint = "SET_ATTITUDE_TARGET" if profile == "ardupilot" else "SET_POSITION_TARGET_GLOBAL_INT"
    assert res.sent(setpoint)
    assert res.sent("NAMED_VALUE_FLOAT") and res.sent("STATUSTEXT")
    # Held within 2 % of r over the whole last lap (the core's circle hold slides the
    # vehicle's turning centre onto the circle's centre, so an arrival offset is corrected).
    assert last_worst <= 0.02 * R_MIN_M, (
        f"last lap max radial error {last_worst:.2f} m; the daemon's steps in the last lap up "
        f"to {largest_step_gap_s(res, tr.t_s[-1] - LAP_S):.2f} s of flight apart (a stall "
        "under load: see the speed)"
    )


@pytest.mark.parametrize(
    ("profile", "scenario", "config", "extra", "message"),
    [
        # the shipped lookahead (8 s, 160 m): a carrot inside ArduPlane's loiter radius
        # (60 m) would be circled, not flown to.
        (
            "ardupilot", "ap_stationary.yaml", "ardupilot_hale_waypoints.yaml",
            {}, "COMMAND_INT",
        ),
        (
            "ardupilot", "ap_stationary.yaml", "ardupilot_hale_autopilot_loiter.yaml", {},
            "COMMAND_INT",
        ),
        ("px4", "px4_hold_stationary.yaml", "px4_hale_autopilot_loiter.yaml", {}, "COMMAND_INT"),
    ],
)  # fmt: skip
def test_stationary_other_styles_orbit(
    tmp_path: Path, profile: str, scenario: str, config: str, extra: dict[str, Any], message: str
) -> None:
    res = fly(tmp_path, scenario, config, 85.0, **extra)
    style = yaml.safe_load((tmp_path / "companion.yaml").read_text())["output"]["style"]
    tr = res.truth
    err = tr.radial_error_m(R_MIN_M)
    i0 = engage_index(tr, ("HOLD",) if scenario.startswith("px4_hold") else ENGAGE_MODES)
    j = capture_index(err, i0, 0.1 * R_MIN_M)
    mean, rms, worst = steady(tr, err, tr.t_s[j] + LAP_S)
    report(
        f"{profile} stationary {style}",
        capture_s=tr.t_s[j] - tr.t_s[i0], steady_mean_m=mean, steady_rms_m=rms, steady_max_m=worst,
    )  # fmt: skip
    assert res.sent(message)
    # An orbit around the target, at most 40 % of r off (the autopilot baselines enlarge it).
    assert abs(mean) <= 0.4 * R_MIN_M
    if style == "waypoints":
        assert rms <= 0.3 * R_MIN_M
    if message == "COMMAND_INT":
        # command-style setpoints are rate-limited (command_period_s), never streamed per step
        sent = res.sent("COMMAND_INT")
        assert len(sent) < 0.5 * len(tr.t_s) / 20 * 10
        cmds = {m.command for m in sent}
        assert cmds <= {192, 34}


# --------------------------------------------------------------------------------------------
# Moving targets.


def _moving_figures(
    res: RunResult, settle_s: float, modes: tuple[str, ...] = ENGAGE_MODES
) -> tuple[float, float, float, float]:
    steps = (res.dir / "logs" / "steps.csv").read_text().splitlines()
    header = steps[0].split(",")
    rows = [dict(zip(header, line.split(","), strict=False)) for line in steps[1:]]
    radii = [float(r["circle_radius_m"]) for r in rows if r.get("circle_radius_m")]
    assert radii, "the daemon never chose a circle radius"
    radius = float(np.median(radii[len(radii) // 2 :]))
    tr = res.truth
    err = tr.radial_error_m(radius)
    i0 = engage_index(tr, modes)
    mean, rms, worst = steady(tr, err, tr.t_s[i0] + settle_s)
    return radius, mean, rms, worst


@pytest.mark.parametrize(
    ("profile", "scenario", "config"),
    [
        ("ardupilot", "ap_convoy.yaml", "ardupilot_hale_time_optimal_rates.yaml"),
        ("px4", "px4_convoy.yaml", "px4_hale_path.yaml"),
        ("ardupilot", "ap_convoy.yaml", "ardupilot_hale_autopilot_loiter.yaml"),
        ("px4", "px4_hold_convoy.yaml", "px4_hale_autopilot_loiter.yaml"),
        ("ardupilot", "ap_convoy.yaml", "ardupilot_hale_time_optimal_rates.yaml:smooth"),
        ("px4", "px4_convoy.yaml", "px4_hale_path.yaml:smooth"),
    ],
)
def test_straight_convoy_at_20_percent_of_airspeed(
    tmp_path: Path, profile: str, scenario: str, config: str
) -> None:
    config, _, law = config.partition(":")
    loiter = "loiter" in config
    guidance = {"radius": "auto"} | ({"law": law} if law else {})
    # ardupilot rates: the daemon latches the only autopilot it hears (sysid null, udpin)
    res = fly(
        tmp_path, scenario, config, 105.0, latch=profile == "ardupilot" and not loiter,
        guidance=guidance,
    )  # fmt: skip
    modes = ("HOLD",) if scenario.startswith("px4_hold") else ENGAGE_MODES
    radius, mean, rms, worst = _moving_figures(res, settle_s=45.0, modes=modes)
    style = (
        "autopilot-loiter (baseline)" if loiter else ("rates" if profile == "ardupilot" else "path")
    )
    style += f" {law}" if law else ""
    report(f"{profile} convoy 4 m/s {style}", radius_m=radius, steady_mean_m=mean,
           steady_rms_m=rms, steady_max_m=worst)  # fmt: skip
    # auto: r_min (1 + v/V)^2 + margin = 115 m + margin for v/V = 0.2
    assert radius >= R_MIN_M * 1.2**2
    if loiter:
        # the baseline only has to orbit the target; its error is the figure to beat
        assert abs(mean) <= 0.5 * radius
        assert {m.command for m in res.sent("COMMAND_INT")} <= {34, 192}
    else:
        assert rms <= 0.1 * radius


@pytest.mark.parametrize("model", ["ekf"])
def test_turning_road(tmp_path: Path, model: str) -> None:
    """With the paper's EKF: every other case flies the default target model, the IMM (issue
    12 §1); bench_convoy_models flies each model on three convoys."""
    res = fly(tmp_path, "ap_turning_road.yaml", "ardupilot_hale_time_optimal_rates.yaml", 115.0,
              guidance={"radius": "auto"}, target={"model": model})  # fmt: skip
    radius, mean, rms, worst = _moving_figures(res, settle_s=50.0)
    report(f"ardupilot turning road rates, target.model {model}", radius_m=radius,
           steady_mean_m=mean, steady_rms_m=rms, steady_max_m=worst)  # fmt: skip
    # eff 0.9 and bank lag: the airframe turns 10 % less than the bank it is given implies
    assert rms <= 0.2 * radius


# --------------------------------------------------------------------------------------------
# Faults on PX4: link loss, pilot mode change (ArduPlane: the whole fault list in test_faults_e2e).


def _setpoints_after_mode_change(
    res: RunResult, engage_mode: int, setpoint_types: tuple[str, ...]
) -> int:
    """Setpoints the daemon sent after a received HEARTBEAT showed the pilot leaving the engage
    mode (custom_mode ``engage_mode``), until it is entered again (tlog order is the daemon's
    processing order)."""
    away = False
    mode = None
    count = 0
    for _, sent, m in res.tlog:
        if not sent and m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
            if mode == engage_mode and m.custom_mode != engage_mode:
                away = True
            elif m.custom_mode == engage_mode:
                away = False
            mode = m.custom_mode
        elif sent and away and m.get_type() in setpoint_types:
            count += 1
    return count


def test_px4_link_loss_and_pilot_mode_change(tmp_path: Path) -> None:
    # 4x: the 4 s link loss must outlast heartbeat_timeout_s (1 s) of wall time
    res = fly(tmp_path, "px4_faults.yaml", "px4_hale_path.yaml", 100.0, speed=4.0)
    assert "link lost" in res.daemon_log and "link regained" in res.daemon_log
    offboard = 6 << 16
    n = _setpoints_after_mode_change(
        res, offboard, ("SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_GLOBAL_INT")
    )
    assert n == 0
    tr = res.truth
    # resumed after the 4 s link loss (PX4 stayed in OFFBOARD): on the circle before the pilot.
    # PX4 flies a stale path setpoint as a line through an old point: 4 s of it put the aircraft
    # 26 m outside C, and the plan's recapture (a lap at u_max) is back on C 16 s later.
    err = tr.radial_error_m(R_MIN_M)
    sel = (tr.t_s > 81.0) & (tr.t_s < 85.0)
    _mean, rms, worst = steady(tr, err, 81.0, 85.0)
    report("px4 faults", after_link_loss_rms_m=rms)
    assert [m for m in tr.modes if m == "OFFBOARD"] and tr.modes[-1] == "HOLD"
    assert sel.any() and worst < 0.15 * R_MIN_M


# --------------------------------------------------------------------------------------------
# MALE: 3D law, circle at a height above the target.


def test_male_lyapunov3d(tmp_path: Path) -> None:
    # the shipped MALE config takes the target from FOLLOW_TARGET (a tracker)
    # On a path the autopilot's TECS holds the circle's height and the law steers the turn:
    # far from C eq. 2.4's turn rate is about a, so the circle drifts onto C slowly (§2.1).
    res = fly(tmp_path, "px4_male.yaml", "px4_male_lyapunov3d.yaml", 380.0, speed=8.0)
    cfg = yaml.safe_load((tmp_path / "companion.yaml").read_text())
    height = float(cfg["guidance"]["height_above_target_m"])
    tr = res.truth
    err = tr.radial_error_m(R_MIN_M)
    dz = tr["u_m"] - tr["tgt_u_m"] - height
    i0 = engage_index(tr)
    mean, rms, _worst = steady(tr, err, tr.t_s[i0] + 300.0)
    _, z_rms, _z_worst = steady(tr, dz, tr.t_s[i0] + 80.0)
    report("px4 male lyapunov3d", steady_mean_m=mean, steady_rms_m=rms, height_rms_m=z_rms)
    assert res.sent("SET_POSITION_TARGET_GLOBAL_INT") and not res.sent("SET_ATTITUDE_TARGET")
    assert all(m.type_mask == 0x0C00 for m in res.sent("SET_POSITION_TARGET_GLOBAL_INT"))
    assert rms <= 0.25 * R_MIN_M and z_rms <= 20.0


# --------------------------------------------------------------------------------------------
# Transport: the same daemon over TCP (ArduPilot SITL's port 5760 style).


def test_tcp_link(tmp_path: Path) -> None:
    port = free_udp_port()
    cfg = shipped("ardupilot_hale_time_optimal_rates.yaml", port)
    cfg["link"]["autopilot"] = f"tcp:127.0.0.1:{port}"
    res = run_case(
        tmp_path, "ap_stationary.yaml", cfg, sim_port=port, speed=SPEED, duration_s=40.0,
        sim_master=f"tcpin:127.0.0.1:{port}",
    )  # fmt: skip
    assert res.daemon_rc == 0, res.daemon_log[-3000:]
    assert_never_fought_the_pilot(res)
    assert_sent_only_allowed(res, cfg)
    assert_no_envelope_trip(res)
    tr = res.truth
    i0 = engage_index(tr)
    assert tr.t_s[i0] < 30.0
    first = res.sent()[0]
    assert first.get_srcComponent() == 191


# --------------------------------------------------------------------------------------------
# Streams: a rate ArduPlane refuses is lowered to the fastest it takes.


def test_a_refused_50_hz_stream_is_flown_at_arduplane_s_40_hz(tmp_path: Path) -> None:
    """sitl_stub's ArduPlane DENIES intervals under 25 ms (GCS_MAVLINK::set_message_interval at
    SCHED_LOOP_RATE 50) and keeps its default 1 Hz position stream (SRx_POSITION): asked 50 Hz,
    the daemon asks 40 Hz after the refusal and flies on 40 Hz positions. Real time (speed 1):
    the rates are the simulator's vehicle time."""
    res = fly(
        tmp_path, "ap_stationary.yaml", "ardupilot_hale_time_optimal_rates.yaml", 12.0,
        speed=1.0, output={"rate_hz": 50.0},
    )  # fmt: skip
    asked = [
        (t, int(m.param1), m.param2)
        for t, sent, m in res.tlog
        if sent and m.get_type() == "COMMAND_LONG" and m.command == 511
    ]
    position = [(t, us) for t, mid, us in asked if mid == 33]
    assert position[0][1] == 20_000 and {us for _, us in position} == {20_000.0, 25_000.0}
    t_lowered = min(t for t, us in position if us == 25_000.0)
    stamps_s = np.array([
        m.time_boot_ms / 1000.0
        for t, sent, m in res.tlog
        if not sent and m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == 1
        and t > t_lowered + 1.0
    ])  # fmt: skip
    rate_hz = (len(stamps_s) - 1) / (stamps_s[-1] - stamps_s[0])
    report(
        "refused 50 Hz stream", lowered_after_s=t_lowered - position[0][0], position_rate_hz=rate_hz
    )
    assert 36.0 <= rate_hz <= 41.0
    assert "after a refused stream rate of 50 Hz: asking 40 Hz" in res.daemon_log
    assert len(res.sent("SET_ATTITUDE_TARGET")) > 0
