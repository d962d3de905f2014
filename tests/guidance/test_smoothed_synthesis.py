"""The smooth law (issue 12 §2): the §3 synthesis with a boundary layer on T_theta.

Theory checked: the HJB identity the proof rests on, T falling at >= 1 - delta/4 along the
closed loop (the Lyapunov argument), the capture bound it implies, saturation, the mirror.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.guidance import smoothed_synthesis as ss
from companion.guidance.time_optimal import plan_to_circle
from tests.core.closed_loop import arc_step

R_MIN = 80.0
V = 20.0


def _t_nd(x: float, y: float, th: float, rho: float) -> float:
    return ss._time_nd(x, y, th, rho)


def _random_states(n: int, seed: int, rho: float) -> list[tuple[float, float, float]]:
    rng = np.random.default_rng(seed)
    d = rng.uniform(1.0, 20.0, n)
    b = rng.uniform(-math.pi, math.pi, n)
    th = rng.uniform(-math.pi, math.pi, n)
    return [
        (float(di * math.cos(bi)), float(di * math.sin(bi)), float(t))
        for di, bi, t in zip(d, b, th, strict=True)
    ]


@pytest.mark.parametrize("rho", [1.0, 1.5, 2.5])
def test_the_minimum_time_solves_the_hjb_equation_where_it_is_smooth(rho: float) -> None:
    """T_x cos(theta) + T_y sin(theta) = -1 + |T_theta| (the identity behind dT/dt <= -1 + d/4)."""
    h = 1e-5
    checked = 0
    for x, y, th in _random_states(300, 3, rho):
        tx = (_t_nd(x + h, y, th, rho) - _t_nd(x - h, y, th, rho)) / (2 * h)
        ty = (_t_nd(x, y + h, th, rho) - _t_nd(x, y - h, th, rho)) / (2 * h)
        tt = ss.time_gradient_nd(x, y, th, rho)
        # smooth here: one-sided differences agree with the central one (not on a kink)
        fwd = (_t_nd(x, y, th + h, rho) - _t_nd(x, y, th, rho)) / h
        bwd = (_t_nd(x, y, th, rho) - _t_nd(x, y, th - h, rho)) / h
        fx = (_t_nd(x + h, y, th, rho) - _t_nd(x, y, th, rho)) / h
        if abs(fwd - bwd) > 1e-3 or abs(fx - tx) > 1e-3:
            continue
        checked += 1
        assert tx * math.cos(th) + ty * math.sin(th) == pytest.approx(-1.0 + abs(tt), abs=1e-4)
    assert checked >= 250


def _fly(
    x: float, y: float, th: float, rho: float, delta: float, dt: float = 0.01
) -> tuple[list[float], list[float], float]:
    """Closed loop in units of r_min, V (exact arcs); T and u each step until C's 1 % band."""
    times, cmds = [], []
    t = 0.0
    t0 = _t_nd(x, y, th, rho)
    while abs(math.hypot(x, y) - rho) > 0.01 * rho and t < 3.0 * t0 + 10.0:
        times.append(_t_nd(x, y, th, rho))
        u = ss.turn_rate(x, y, th, 1.0, 1.0, "ccw", rho, delta)
        cmds.append(u)
        x, y, th = arc_step(x, y, th, u, 1.0, dt)
        t += dt
    return times, cmds, t


@pytest.mark.parametrize(("rho", "delta"), [(1.0, 0.5), (1.5, 0.5), (2.5, 1.0)])
def test_the_minimum_time_is_a_lyapunov_function_falling_at_1_minus_delta_over_4(
    rho: float, delta: float
) -> None:
    """dT/dt <= -(1 - delta/4) wherever T is differentiable. The minimum time is discontinuous
    on a few curves (Remark 3.12: just off them the plan is another lap) and has kinks where two
    plans tie; a sampled approach crosses one at most twice here. The capture stays within
    T0 / (1 - delta/4)."""
    dt = 0.01
    bound = ss.descent_rate_bound(delta)
    tightest = -math.inf
    for x, y, th in _random_states(25, 11, rho):
        times, cmds, t_cap = _fly(x, y, th, rho, delta, dt)
        d_t = np.diff(times)
        # a crossing: T jumps up, or the command jumps (T_theta changes sign across a kink)
        du = np.abs(np.diff(cmds))
        crossings = (d_t > 0.0) | (du > 0.5)
        assert int(crossings.sum()) <= 2, (x, y, th)
        rate = d_t[~crossings] / dt
        assert np.all(rate <= -bound + 1e-3), (x, y, th, rate.max())
        tightest = max(tightest, float(rate.max()))
        assert t_cap <= times[0] / bound + 2 * dt
        assert max(abs(u) for u in cmds) <= 1.0 + 1e-12
    print(f"\nrho {rho} delta {delta}: slowest descent of T {tightest:.4f} (bound {-bound})")


def test_a_narrower_layer_flies_closer_to_the_minimum_time() -> None:
    ratios = {}
    for delta in (0.25, 1.0):
        worst = 0.0
        for x, y, th in _random_states(15, 5, 1.5):
            times, _, t_cap = _fly(x, y, th, 1.5, delta)
            worst = max(worst, t_cap / times[0])
        ratios[delta] = worst
    assert ratios[0.25] <= 1.0 / ss.descent_rate_bound(0.25)
    assert ratios[0.25] < ratios[1.0]


def test_the_command_is_continuous_off_the_dispersal_set() -> None:
    """No chattering: over an approach the command jumps by more than u_max / 2 in one 0.01
    step at most once (crossing the set where turning either way is optimal), and its total
    variation is a few u_max."""
    for x, y, th in _random_states(20, 8, 1.5):
        _, cmds, _ = _fly(x, y, th, 1.5, 0.5)
        du = np.abs(np.diff(cmds))
        assert int(np.sum(du > 0.5)) <= 1
        assert float(du.sum()) <= 6.0


def test_cw_is_the_mirror_image() -> None:
    for x, y, th in _random_states(30, 2, 1.5):
        ccw = ss.turn_rate(x * R_MIN, y * R_MIN, th, R_MIN, V, "ccw", 1.5 * R_MIN)
        cw = ss.turn_rate(x * R_MIN, -y * R_MIN, -th, R_MIN, V, "cw", 1.5 * R_MIN)
        assert cw == pytest.approx(-ccw, abs=1e-9)


def test_cw_turns_the_way_the_cw_plan_does() -> None:
    """Against the §3 planner's own cw plans: outside the layer the command is the plan's bang."""
    agreed = 0
    for x, y, th in _random_states(60, 9, 1.5):
        plan = plan_to_circle(x * R_MIN, y * R_MIN, th, R_MIN, V, "cw", 1.5 * R_MIN)
        u = ss.turn_rate(x * R_MIN, y * R_MIN, th, R_MIN, V, "cw", 1.5 * R_MIN)
        first = plan.segments[0][0]
        if abs(u) == pytest.approx(V / R_MIN) and first != 0.0 and plan.segments[0][1] > 1.0:
            assert u == pytest.approx(first)
            agreed += 1
    assert agreed >= 30


def test_far_away_it_turns_like_the_plan_and_flies_its_straight_piece() -> None:
    """Outside the layer the command is the plan's bang; on the plan's straight piece it is ~0."""
    x, y, th = 1500.0, 400.0, 0.0
    plan = plan_to_circle(x, y, th, R_MIN, V, "ccw", 120.0)
    u = ss.turn_rate(x, y, th, R_MIN, V, "ccw", 120.0)
    assert u == pytest.approx(plan.segments[0][0])
    # fly the first arc exactly: now on the straight piece
    w, dur = plan.segments[0]
    th1 = th + w * dur
    x1 = x + V / w * (math.sin(th1) - math.sin(th))
    y1 = y - V / w * (math.cos(th1) - math.cos(th))
    assert plan_to_circle(x1, y1, th1, R_MIN, V, "ccw", 120.0).segments[0][0] == 0.0
    assert abs(ss.turn_rate(x1, y1, th1, R_MIN, V, "ccw", 120.0)) < 0.01 * V / R_MIN


@pytest.mark.parametrize(
    ("key", "value"),
    [("delta", 0.0), ("delta", -1.0), ("x_m", math.nan), ("slew_s", -1.0), ("slew_s", math.inf)],
)
def test_bad_input_names_the_argument(key: str, value: float) -> None:
    args = {"x_m": 500.0, "delta": 0.5, "slew_s": 1.0} | {key: value}
    with pytest.raises(ValueError, match=key):
        ss.turn_rate(
            args["x_m"], 0.0, 0.0, R_MIN, V, delta=args["delta"], previous_turn_rate_rad_s=0.0,
            control_period_s=0.05, slew_s=args["slew_s"],
        )  # fmt: skip


def test_the_slew_limit_bounds_the_command_rate_and_costs_little_time() -> None:
    """With ``slew_s`` the command moves at most u_max per slew_s (no step at the junction of
    the straight piece and the last turn); each slewed step costs at most slew_s."""
    dt, slew, u_max = 0.05, 1.0, V / R_MIN
    for x, y, th in _random_states(20, 4, 1.5):
        x, y = x * R_MIN, y * R_MIN
        t_min = plan_to_circle(x, y, th, R_MIN, V, "ccw", 1.5 * R_MIN).time_s
        prev: float | None = None
        t, steps = 0.0, []
        while abs(math.hypot(x, y) - 1.5 * R_MIN) > 0.05 * 1.5 * R_MIN:
            u = ss.turn_rate(
                x, y, th, R_MIN, V, "ccw", 1.5 * R_MIN,
                previous_turn_rate_rad_s=prev, control_period_s=dt, slew_s=slew,
            )  # fmt: skip
            if prev is not None:
                steps.append(abs(u - prev))
            prev = u
            x, y, th = arc_step(x, y, th, u, V, dt)
            t += dt
            assert t < 3.0 * t_min + 60.0
        assert max(steps) <= u_max * dt / slew + 1e-12
        assert t <= t_min / ss.descent_rate_bound(ss.DELTA_DEFAULT) + 2.0 * slew
