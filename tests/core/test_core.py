"""CompanionCore: supervision wired to the loop, status texts, named values, steps.csv rows."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from companion.config import parse_config
from companion.core import STEPS_CSV_COLUMNS, CompanionCore
from companion.core_types import (
    AutopilotStatus,
    LoiterSetpoint,
    RateSetpoint,
    SupervisionState,
    TargetSample,
    VehicleSample,
    WaypointSetpoint,
)

ROOT = Path(__file__).resolve().parents[2]
S = SupervisionState


def _core(**sections: dict[str, object]) -> CompanionCore:
    base: dict[str, dict[str, object]] = {
        "vehicle": {"airspeed_m_s": 20.0, "r_min_m": 80.0},
        "target": {"lost_after_s": 2.0, "max_predict_std_m": 30.0},
        "log": {"named_value_rate_hz": 1.0},
        # these feeds fly straight whatever is commanded: the envelope would (rightly) trip
        # (tests/core/test_envelope.py tests it through the core)
        "envelope": {"enabled": False},
    }
    for k, v in sections.items():
        base.setdefault(k, {}).update(v)
    return CompanionCore(parse_config(base))


def _feed(core: CompanionCore, t: float, *, target: bool = True, engaged: bool = True) -> None:
    core.on_autopilot_status(AutopilotStatus(t, True, "GUIDED" if engaged else "LOITER", engaged))
    core.on_vehicle(
        VehicleSample(
            t, np.array([300.0 + 20.0 * t, 200.0, 100.0]), np.array([20.0, 0, 0]), 0.0, 20.0
        )
    )
    if target:
        core.on_target(TargetSample(t, np.zeros(3), np.zeros(3)))


def test_log_row_has_exactly_the_architecture_columns() -> None:
    doc = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    block = doc.split("`DIR/steps.csv`", 1)[1].split("(ENU", 1)[0]
    documented = tuple(re.findall(r"[a-z_0-9]+", block.split("columns", 1)[1]))
    assert documented == STEPS_CSV_COLUMNS
    core = _core()
    for t in (0.0, 0.1):
        _feed(core, t)
        out = core.step(t)
        assert tuple(out.log_row) == STEPS_CSV_COLUMNS
        for v in out.log_row.values():
            assert isinstance(v, str) or np.isfinite(v)  # never NaN
    assert out.log_row["state"] == "TRACKING" and out.log_row["cmd_kind"].startswith("rates")


def _same_setpoint(a: object, b: object) -> bool:
    """Field by field, arrays element by element, floats exactly (NaN nowhere expected)."""
    if type(a) is not type(b):
        return False
    if a is None or not dataclasses.is_dataclass(a):
        return a == b
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            if not np.array_equal(x, y):
                return False
        elif x != y:
            return False
    return True


def test_without_a_row_the_step_decides_the_same() -> None:
    """``log_row=False`` (the daemon without a log directory) leaves out the row, nothing else."""
    with_row, without = _core(), _core()
    for k in range(60):
        t = 0.1 * k
        for core in (with_row, without):
            _feed(core, t, target=k % 5 == 0)
        a, b = with_row.step(t), without.step(t, log_row=False)
        assert b.log_row == {} and a.log_row["t_s"] == t
        assert (a.state, a.status_texts) == (b.state, b.status_texts)
        assert a.named_values == b.named_values
        assert _same_setpoint(a.setpoint, b.setpoint)
    assert a.state is S.TRACKING


@pytest.mark.parametrize("model", ["imm", "ekf", "cv"])
@pytest.mark.parametrize("law", ["time-optimal", "smooth"])
def test_a_step_without_the_covariance_sends_what_a_step_with_it_sends(
    model: str, law: str
) -> None:
    """Without a row the step skips the target's covariance unless a stale target is judged
    (``_inputs``): the same states, texts and setpoints as a step that reads it, bit for bit,
    through a turning target's young track (no forecast record: the IMM's mixture), its
    record, a silence (PREDICTING, then HOLDING once the covariance outgrows
    max_predict_std_m) and the reacquisition."""
    g = {"law": law, "radius": "auto"}
    cores = [_core(target={"model": model}, guidance=g) for _ in range(2)]
    states = set()
    pos, heading = np.array([600.0, -300.0, 100.0]), 2.0
    for k in range(10 * 60):
        t = 0.1 * k
        w = 0.05 * math.sin(0.2 * t)  # the target's turn rate, rad/s
        tgt = np.array([8.0 * t - 30.0 * math.cos(0.3 * t), 40.0 * math.sin(0.3 * t), 0.0])
        heard = k % 5 == 0 and not 25.0 <= t < 45.0
        for core in cores:
            core.on_autopilot_status(AutopilotStatus(t, True, "GUIDED", True))
            vel = 20.0 * np.array([math.cos(heading), math.sin(heading), 0.0])
            core.on_vehicle(VehicleSample(t, pos.copy(), vel, heading, 20.0))
            if heard:
                core.on_target(TargetSample(t, tgt, np.zeros(3)))
        a, b = cores[0].step(t), cores[1].step(t, log_row=False)
        assert (a.state, a.status_texts, a.named_values) == (
            b.state,
            b.status_texts,
            b.named_values,
        )
        assert _same_setpoint(a.setpoint, b.setpoint), (t, a.setpoint, b.setpoint)
        states.add(a.state)
        turn = a.setpoint.turn_rate_rad_s if isinstance(a.setpoint, RateSetpoint) else w
        heading += max(-0.25, min(0.25, turn)) * 0.1
        pos = pos + 2.0 * np.array([math.cos(heading), math.sin(heading), 0.0])
    assert {S.TRACKING, S.PREDICTING, S.HOLDING} <= states


def test_nothing_is_sent_before_engagement_and_engaging_says_so() -> None:
    core = _core()
    out = core.step(0.0)
    assert out.setpoint is None and out.state is S.DISENGAGED
    _feed(core, 0.1)
    out = core.step(0.1)
    assert out.state is S.TRACKING and isinstance(out.setpoint, RateSetpoint)
    assert [t.text for t in out.status_texts] == ["engaged: tracking target"]
    assert abs(out.setpoint.turn_rate_rad_s) <= 20.0 / 80.0 + 1e-12


def test_mode_change_stops_setpoints_in_the_same_step_and_latches() -> None:
    core = _core()
    for k in range(5):
        _feed(core, 0.1 * k)
        assert core.step(0.1 * k).setpoint is not None
    _feed(core, 0.5, engaged=False)
    out = core.step(0.5)
    assert out.setpoint is None and out.state is S.DISENGAGED
    assert out.status_texts[0].severity == 4 and "mode" in out.status_texts[0].text
    for k in range(6, 12):
        _feed(core, 0.1 * k, engaged=False)
        assert core.step(0.1 * k).setpoint is None
    _feed(core, 1.2)
    assert core.step(1.2).state is S.TRACKING


def test_target_dropout_predicts_then_holds_at_the_last_good_estimate() -> None:
    core = _core(target={"lost_after_s": 1.0, "max_predict_std_m": 8.0})
    for k in range(30):  # 3 s of a target moving East at 5 m/s
        t = 0.1 * k
        _feed(core, t, target=False)
        core.on_target(TargetSample(t, np.array([5.0 * t, 0.0, 0.0]), np.array([5.0, 0.0, 0.0])))
        core.step(t)
    states, texts, setpoints = [], [], []
    for k in range(30, 600):
        t = 0.1 * k
        _feed(core, t, target=False)
        out = core.step(t)
        states.append(out.state)
        texts += [x.text for x in out.status_texts]
        setpoints.append(out.setpoint)
    assert S.PREDICTING in states and S.HOLDING in states
    first_pred = states.index(S.PREDICTING)
    first_hold = states.index(S.HOLDING)
    assert first_pred < first_hold
    assert 0.1 * (30 + first_pred) - 2.9 >= 1.0 - 1e-6  # not before lost_after_s
    assert all(s is not None for s in setpoints)  # predicting keeps flying the loop
    hold = setpoints[first_hold]
    assert isinstance(hold, LoiterSetpoint) and hold.ccw
    # the last good estimate: where the target was at its last report (2.9 s * 5 m/s East)
    assert abs(hold.centre_enu_m[0] - 14.5) < 1.0 and abs(hold.centre_enu_m[1]) < 1.0
    assert hold.centre_enu_m[2] == 100.0  # the 2D circle's altitude, latched at engagement
    assert all(isinstance(s, LoiterSetpoint) for s in setpoints[first_hold:])
    assert "target lost: orbiting predicted position" in texts
    assert "target lost: holding at last estimate" in texts
    # heard again: tracking resumes, and says so
    _feed(core, 60.0)
    out = core.step(60.0)
    assert out.state is S.TRACKING and out.status_texts[0].text == "target reacquired: tracking"


def test_link_loss_stops_and_resumes_only_on_a_fresh_heartbeat() -> None:
    core = _core()
    _feed(core, 0.0)
    assert core.step(0.0).state is S.TRACKING
    core.on_link(False, 0.1)
    out = core.step(0.1)
    assert out.state is S.LINK_LOST and out.setpoint is None
    core.on_link(True, 0.5)
    core.on_vehicle(
        VehicleSample(0.5, np.array([310.0, 200, 100]), np.array([20.0, 0, 0]), 0.0, 20.0)
    )
    core.on_target(TargetSample(0.5, np.zeros(3)))
    out = core.step(0.5)  # the pre-loss "armed in GUIDED" is not believed
    assert out.state is S.DISENGAGED and out.setpoint is None
    assert "regained" in out.status_texts[0].text
    _feed(core, 0.6)
    assert core.step(0.6).state is S.TRACKING


def test_disarmed_refusal_is_said_once() -> None:
    core = _core()
    texts = []
    for k in range(20):
        t = 0.1 * k
        core.on_autopilot_status(AutopilotStatus(t, False, "GUIDED", True))
        core.on_target(TargetSample(t, np.zeros(3)))
        out = core.step(t)
        assert out.setpoint is None
        texts += [x.text for x in out.status_texts]
    assert texts == ["not engaging: vehicle disarmed"]


def test_named_values_at_the_configured_rate() -> None:
    core = _core(log={"named_value_rate_hz": 2.0})
    sent = []
    for k in range(101):  # 10 s at 10 Hz
        t = 0.1 * k
        _feed(core, t)
        out = core.step(t)
        sent += [(t, name, v) for name, v in out.named_values]
    radial = [s for s in sent if s[1] == "radial_err"]
    assert len(radial) == 21  # t = 0, 0.5, ..., 10
    assert {s[1] for s in sent} == {"radial_err", "t_star"}
    assert all(np.isfinite(v) and v >= 0.0 for _, _, v in sent)


def test_output_styles_waypoint_and_loiter() -> None:
    wp = _core(output={"style": "waypoints", "lookahead_s": 3.0})
    _feed(wp, 0.0)
    sp = wp.step(0.0).setpoint
    assert isinstance(sp, WaypointSetpoint)
    # the carrot is about lookahead_s * V along the path from the vehicle (an arc: not farther)
    d = np.hypot(sp.pos_enu_m[0] - 300.0, sp.pos_enu_m[1] - 200.0)
    assert 55.0 < d <= 60.0 + 1e-9 and sp.pos_enu_m[2] == 100.0
    lo = _core(output={"style": "autopilot-loiter"}, guidance={"direction": "cw"})
    _feed(lo, 0.0)
    sp = lo.step(0.0).setpoint
    assert isinstance(sp, LoiterSetpoint) and not sp.ccw and sp.radius_m == 80.0
    assert np.hypot(sp.centre_enu_m[0], sp.centre_enu_m[1]) < 2.0  # the (still) target
