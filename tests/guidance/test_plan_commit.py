"""Keeping a time-optimal plan across a jump of the minimum time (plan_commit, Remark 3.12)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from companion.config import load_config
from companion.guidance import plan_commit
from companion.guidance.plan_commit import Commitment, keeps, miss, turn_rate
from companion.guidance.time_optimal import plan_to_circle
from tests.core.closed_loop import ROOT_CONFIGS, Log, fly

V, R = 20.0, 80.0
U = V / R


def test_remaining_pieces_and_time() -> None:
    c = Commitment(10.0, ((-U, 4.0), (0.0, 2.0), (U, 3.0)), "bang-singular-bang")
    assert c.remaining(10.0) == c.segments
    np.testing.assert_allclose(c.remaining(15.0), ((0.0, 1.0), (U, 3.0)))
    assert c.remaining_time_s(15.0) == pytest.approx(4.0)
    assert c.remaining(19.5) == ()
    assert c.remaining_time_s(5.0) == pytest.approx(9.0)  # before it was made: all of it


def test_turn_rate_is_the_mean_over_the_period_at_a_switch() -> None:
    c = Commitment(0.0, ((-U, 4.0), (0.0, 2.0)), "bang-singular")
    assert turn_rate(c, 1.0, 0.1) == pytest.approx(-U)
    assert turn_rate(c, 3.95, 0.1) == pytest.approx(-U / 2.0)
    assert turn_rate(c, 5.99, 0.1) == pytest.approx(0.0)  # the last piece's end: what is left
    assert turn_rate(c, 7.0, 0.1) == 0.0


@pytest.mark.parametrize("start", [(300.0, -50.0, 2.0), (-150.0, 90.0, -1.0), (40.0, 400.0, 0.3)])
def test_a_plan_flown_from_its_start_ends_on_c(start: tuple[float, float, float]) -> None:
    """Round trip with the synthesis: its segments end on C, tangent, in C's direction."""
    x, y, th = start
    plan = plan_to_circle(x, y, th, R, V, "ccw")
    pos_err, head_err = miss(x, y, th, plan.segments, V, R, 1.0)
    assert pos_err < 1e-6 * R and head_err < 1e-6
    c = Commitment(0.0, plan.segments, plan.kind)
    assert keeps(c, 0.0, x, y, th, V, R, 1.0)
    # half a metre off (estimate noise) still ends within the tolerance; 10 % of R does not
    assert keeps(c, 0.0, x + 0.5, y, th, V, R, 1.0)
    assert not keeps(c, 0.0, x + 0.1 * R, y + 0.1 * R, th, V, R, 1.0)
    assert not keeps(c, plan.time_s + 1.0, x, y, th, V, R, 1.0)  # nothing left to fly


# Starts from which the feedback, re-planning every 0.2 s with 0.5 m target noise, rode a plan
# whose straight piece had shrunk to zero (a u_max arc touching C): T jumped by 0.3 to 12 s
# between re-solves and the loop alternated between the plans until the envelope monitor
# tripped ("no progress", "off circle"). Found by a seeded sweep of 1-5 r_min starts.
KNIFE_EDGE_STARTS = [
    (153.0 * math.cos(2.282), 153.0 * math.sin(2.282), 0.261, 5),
    (-2.3896551456043253, 108.24135886026271, 0.23966150518651785, 3),
    (-182.0336504248922, -8.11665984078657, 0.915591390025563, 20),
]


def _capture(
    start: tuple[float, float, float, int],
) -> tuple[float, float, list[str], np.ndarray, Log]:
    cfg = load_config(ROOT_CONFIGS / "ardupilot_hale_time_optimal_rates.yaml")
    # The knife-edge starts were found with the EKF's centre estimates: a centre a few cm off
    # (another target model) puts a start on the other side of the edge (the IMM's, at d108:
    # captured at 22.8 s, then a 13 s re-plan lap 7 m outside C: docs/benchmarks.md).
    # The plant below turns at once (closed_loop.fly's turn_lag_s 0): no lag to lead.
    cfg = dataclasses.replace(
        cfg,
        vehicle=dataclasses.replace(cfg.vehicle, turn_lag_s=0.0),
        output=dataclasses.replace(cfg.output, rate_hz=10.0),
        target=dataclasses.replace(cfg.target, model="ekf"),
    )
    x, y, th, seed = start
    log = fly(cfg, duration_s=60.0, start=(x, y, th), pos_noise_m=0.5, seed=seed)
    err = log.radial_error_m(R)
    captured = [t for t, e in zip(log.t_s, err, strict=True) if e < 0.05 * R]
    trips = [o.log_row["envelope"] for o in log.outputs if o.log_row.get("envelope")]
    t_opt = plan_to_circle(x, y, th, R, V, "ccw").time_s
    return (captured[0] if captured else math.inf), t_opt, trips, err, log


@pytest.mark.parametrize("start", KNIFE_EDGE_STARTS, ids=["d153", "d108", "d182"])
def test_knife_edge_starts_capture_near_the_minimum_time(
    start: tuple[float, float, float, int],
) -> None:
    t_cap, t_opt, trips, err, log = _capture(start)
    print(f"\n  capture {t_cap:.1f} s, minimum {t_opt:.1f} s")
    assert not trips
    assert t_cap <= 1.2 * t_opt + 2.0
    # and then it stays on C
    after = np.array(log.t_s) >= t_cap + 5.0
    assert float(np.max(err[after])) < 0.05 * R


def test_without_commitment_the_first_knife_edge_start_chatters(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The case is one: with the commitment off, the same start trips the envelope monitor."""
    monkeypatch.setattr(plan_commit, "JUMP_S", math.inf)
    t_cap, t_opt, trips, _err, _log = _capture(KNIFE_EDGE_STARTS[0])
    assert trips or t_cap > 1.2 * t_opt + 2.0
