"""The time-optimal feedback's correction horizon (beyond the paper; docs/design.md,
"Corrections shorter than the roll's response"): a first turn shorter than H, with C farther
than V H, is flown as the plan's mean rate over H; everywhere else the feedback is unchanged."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.guidance.time_optimal import (
    feedback_turn_rate,
    feedback_turn_rates,
    plan_to_circle,
)

R_MIN_M, V_M_S, RADIUS_M, DT_S = 85.0, 23.5, 150.0, 0.05
H_S = 1.0


def _mean_over_plan(x: float, y: float, th: float, direction: str, window_s: float) -> float:
    """The plan's mean turn rate over its first ``window_s``, from ``plan_to_circle``."""
    plan = plan_to_circle(x, y, th, R_MIN_M, V_M_S, direction, RADIUS_M)
    start, total = 0.0, 0.0
    for u, d in plan.segments:
        total += u * max(0.0, min(start + d, window_s) - min(start, window_s))
        start += d
    assert start > window_s  # far from C: the plan outlasts the window
    return total / window_s


def _states(seed: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    dist = rng.uniform(0.0, 1500.0, n)
    bearing = rng.uniform(-math.pi, math.pi, n)
    return dist * np.cos(bearing), dist * np.sin(bearing), rng.uniform(-math.pi, math.pi, n)


def _first_turn_s(x: float, y: float, th: float, direction: str) -> tuple[float, float]:
    """(the plan's first piece's turn rate, its duration)."""
    u, d = plan_to_circle(x, y, th, R_MIN_M, V_M_S, direction, RADIUS_M).segments[0]
    return u, d


def _far(x: float, y: float) -> bool:
    return abs(math.hypot(x, y) - RADIUS_M) > 1.01 * V_M_S * H_S


@pytest.mark.parametrize("direction", ["ccw", "cw"])
def test_a_short_correction_far_from_c_is_flown_as_its_mean_over_the_horizon(
    direction: str,
) -> None:
    """Along the straight leg of a capture the plan's first turn is a small correction: it is
    flown as u1 d1 / H over the horizon, not as +-u_max for d1."""
    x0, y0, th0 = _states(3, 40)
    checked = 0
    for x, y, th0_i in zip(x0, y0, th0, strict=True):
        # heading the plan's straight leg would have, then a few degrees off it
        plan = plan_to_circle(x, y, th0_i, R_MIN_M, V_M_S, direction, RADIUS_M)
        u1, d1 = plan.segments[0]
        th_straight = th0_i + u1 * d1
        for off_deg in (-3.0, -0.7, 0.4, 2.5):
            th = th_straight + math.radians(off_deg)
            u, d = _first_turn_s(x, y, th, direction)
            if u == 0.0 or d >= H_S or not _far(x, y):
                continue
            got = feedback_turn_rate(
                x, y, th, R_MIN_M, V_M_S, direction, RADIUS_M, None, DT_S, correction_horizon_s=H_S
            )
            want = _mean_over_plan(x, y, th, direction, H_S)
            assert got == pytest.approx(want, rel=1e-7, abs=1e-12)
            assert abs(got) < abs(u)  # softer than the bang it replaces
            batch = feedback_turn_rates(
                [x], [y], [th], R_MIN_M, V_M_S, direction, RADIUS_M, None, DT_S, H_S
            )
            assert batch[0] == pytest.approx(got, rel=1e-9, abs=1e-12)
            checked += 1
    assert checked >= 60


@pytest.mark.parametrize("direction", ["ccw", "cw"])
def test_elsewhere_the_feedback_is_the_same(direction: str) -> None:
    """No horizon, a horizon of one period or less, a first piece that is straight or lasts the
    horizon, or C within V H: the very same command as without a horizon."""
    x0, y0, th0 = _states(5, 300)
    kept = 0
    for x, y, th in zip(x0, y0, th0, strict=True):
        base = feedback_turn_rate(x, y, th, R_MIN_M, V_M_S, direction, RADIUS_M, 0.1, DT_S)
        for h in (0.0, DT_S / 2.0, DT_S):
            same = feedback_turn_rate(
                x, y, th, R_MIN_M, V_M_S, direction, RADIUS_M, 0.1, DT_S, correction_horizon_s=h
            )
            assert same == base
        u, d = _first_turn_s(x, y, th, direction)
        if u == 0.0 or d >= H_S or not _far(x, y):
            with_h = feedback_turn_rate(
                x, y, th, R_MIN_M, V_M_S, direction, RADIUS_M, 0.1, DT_S, correction_horizon_s=H_S
            )
            assert with_h == base
            kept += 1
    assert kept >= 250


@pytest.mark.parametrize("direction", ["ccw", "cw"])
def test_the_batch_feedback_agrees_with_the_scalar_one_with_a_horizon(direction: str) -> None:
    """Wherever the horizon decides, the two forms give the same command (to rounding); where
    the look-ahead decides, they may differ only on its ties, as without a horizon."""
    x, y, th = _states(11, 400)
    batch = feedback_turn_rates(x, y, th, R_MIN_M, V_M_S, direction, RADIUS_M, None, DT_S, H_S)
    spread = 0
    for i, (a, b, c) in enumerate(zip(x, y, th, strict=True)):
        u = feedback_turn_rate(a, b, c, R_MIN_M, V_M_S, direction, RADIUS_M, None, DT_S, H_S)
        first_u, first_d = _first_turn_s(a, b, c, direction)
        if first_u != 0.0 and first_d < H_S and _far(a, b):
            assert batch[i] == pytest.approx(u, rel=1e-12, abs=1e-14)
            spread += 1
    assert spread >= 20
    scalar = [
        feedback_turn_rate(a, b, c, R_MIN_M, V_M_S, direction, RADIUS_M, None, DT_S, H_S)
        for a, b, c in zip(x, y, th, strict=True)
    ]
    differ = np.flatnonzero(~np.isclose(batch, scalar, rtol=1e-9, atol=1e-12))
    assert differ.size <= 0.02 * x.size


def test_a_sliver_before_a_long_turn_is_not_a_short_correction(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A first piece under dt / 100 is flown as the next one: a straight sliver before a long
    turn is that turn, which lasts the horizon, so the look-ahead decides as without one; a
    sliver before a short turn is a short correction of the two together."""
    from companion.guidance import time_optimal, time_optimal_scalar

    dt, h = 0.02, 0.3  # normalised units
    x, y, th, rho = 8.0, 0.0, 1.0, 1.0
    for plan, spread in (
        (((0.0, 1e-6), (1.0, 2.0), (0.0, 5.0)), None),
        (((0.0, 1e-6), (-1.0, 0.1), (0.0, 5.0)), -(0.1 + 1e-6) / h),
    ):
        monkeypatch.setattr(time_optimal_scalar, "shortest", lambda *a, p=plan: (7.0, list(p)))
        got = time_optimal._feedback_scalar(x, y, th, rho, dt, 0.0, h)
        if spread is None:
            assert got == time_optimal._feedback_scalar(x, y, th, rho, dt, 0.0, 0.0)
        else:
            assert got == pytest.approx(spread, rel=1e-12)


def test_the_spread_never_exceeds_u_max(monkeypatch: pytest.MonkeyPatch) -> None:
    """Two same-sign pieces whose sum rounds above the horizon cannot give |u| > 1."""
    from companion.guidance import time_optimal, time_optimal_scalar

    h = 0.3
    plan = [(1.0, 0.1), (1.0, 0.2 * (1.0 + 4e-16)), (0.0, 5.0)]
    monkeypatch.setattr(time_optimal_scalar, "shortest", lambda *a: (7.0, plan))
    assert abs(time_optimal._feedback_scalar(8.0, 0.0, 1.0, 1.0, 0.02, 0.0, h)) <= 1.0


def test_a_bad_horizon_names_it() -> None:
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match="correction_horizon_s"):
            feedback_turn_rate(300.0, 0.0, 0.0, 85.0, 23.5, correction_horizon_s=bad)
        with pytest.raises(ValueError, match="correction_horizon_s"):
            feedback_turn_rates([300.0], [0.0], [0.0], 85.0, 23.5, correction_horizon_s=bad)
