"""Paper §3 time-optimal synthesis: exactness against an independent oracle, the paper's special
points and formulas, flying the plan, mirror/scaling, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.guidance import time_optimal
from companion.guidance.time_optimal import (
    candidate_plans,
    feedback_turn_rate,
    feedback_turn_rates,
    fly_segments,
    plan_first_turn_rates,
    plan_times,
    plan_to_circle,
)
from tests.guidance import dubins_oracle

SQ3 = math.sqrt(3.0)


def q_state(big_x, big_y):
    """A point (X, Y) of the paper's (Q) plane as a full state: (x~, y~) = (X, -Y), theta = 0."""
    return big_x, -big_y, 0.0


def gamma_minus(t):
    return -2.0 * math.sin(t), 2.0 * math.cos(t) - 1.0


def q_flow(tau_list):
    """Integrate (Q), q' = F + uG = (-1 + u Y, -u X) from q0 = (0, 1), for [(u, tau), ...]."""
    big_x, big_y = 0.0, 1.0
    for u, tau in tau_list:
        if u == 0:
            big_x -= tau
            continue
        # rotation about (0, 1/u)... exact: (X, Y - 1/u) rotates by angle -u t
        cy = 1.0 / u
        a = -u * tau
        dx, dy = big_x, big_y - cy
        big_x = dx * math.cos(a) - dy * math.sin(a)
        big_y = cy + dx * math.sin(a) + dy * math.cos(a)
    return big_x, big_y


def _states(rng, n, rho):
    """Random states from on C to 50 r away (inside C too): 5 % exactly on C with C's heading,
    25 % within 3 r, 30 % up to 50 r, 40 % within 1e-5 .. 1e-2 r of C on either side; headings
    uniform (60 %), or within 1e-5 .. 1e-2 rad of C's tangent heading (25 %) or of its reverse
    (15 %).  Closer to C than 1e-5 r with a near-tangent heading, T (discontinuous at C) is
    resolved by the oracle only to about 1.5e-13 / distance relative (its 1e-12 rounding
    window admits paths that miss C by 1e-12), so those states are not compared at 1e-7."""
    kind = rng.random(n)
    near = 10 ** rng.uniform(-5, -2, n) * rng.choice([-1.0, 1.0], n)
    dist = np.where(
        kind < 0.3,
        rng.uniform(-min(rho, 3.0), 3.0, n),
        np.where(kind < 0.6, rng.uniform(0, 50, n), near),
    )
    dist = np.where(kind < 0.05, 0.0, dist)
    ang = rng.uniform(-np.pi, np.pi, n)
    rr = rho + dist
    x, y = rr * np.cos(ang), rr * np.sin(ang)
    tangent = np.arctan2(x, -y)
    off = 10 ** rng.uniform(-5, -2, n) * rng.choice([-1.0, 1.0], n)
    pick = rng.random(n)
    th = np.where(
        pick < 0.6,
        rng.uniform(-np.pi, np.pi, n),
        np.where(pick < 0.85, tangent + off, tangent + np.pi + off),
    )
    th = np.where(kind < 0.05, tangent, th)
    return x, y, th


def _special_curve_states(rng, n):
    """rho = 1: states near gamma^-, the family 1 and 3 switching curves, K1, the turnpike, K2."""
    out = []
    eps = lambda: 10 ** rng.uniform(-9, -2) * rng.choice([-1, 1])  # noqa: E731
    for _ in range(n):
        k = rng.integers(6)
        if k == 0:
            p = gamma_minus(rng.uniform(0, 2 * np.pi))
        elif k == 1:
            al = rng.uniform(np.pi / 2, 2 * np.pi / 3)
            t1 = -al + math.acos(2 * math.cos(al))
            p = q_flow([(-1, t1), (1, rng.uniform(0, 2 * math.acos(2 * math.cos(al))))])
        elif k == 2:
            al = rng.uniform(4 * np.pi / 3, 3 * np.pi / 2)
            t1 = (-al + math.acos(2 * math.cos(al))) % (2 * np.pi)
            p = q_flow([(-1, t1), (1, rng.uniform(0, 3))])
        elif k == 3:
            p = (rng.uniform(SQ3, 50), 0.0)
        elif k == 4:
            p = (-rng.uniform(SQ3, 50), 0.0)
        else:
            top = (-math.sqrt(59 * SQ3 / 2 - 51), (5 * SQ3 - 9) / 2)
            mid = (-math.sqrt(15) / 4, -0.75)
            bot = (-SQ3, -2.0)
            a, b = (top, mid) if rng.random() < 0.5 else (mid, bot)
            s = rng.random()
            p = (a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]))
        out.append(q_state(p[0] + eps(), p[1] + eps()))
    x, y, th = (np.array(v) for v in zip(*out, strict=True))
    return x, y, th


def _arrival_phi(x, y, th, rho):
    """Where the planner's path meets C (its heading there)."""
    out = []
    for xi, yi, ti in zip(x, y, th, strict=True):
        p = plan_to_circle(xi, yi, ti, 1.0, 1.0, "ccw", rho)
        out.append(fly_segments(xi, yi, ti, p.segments, 1.0)[2])
    return np.array(out)


def _check_against_oracle(x, y, th, rho):
    mine = plan_times(x, y, th, 1.0, 1.0, "ccw", rho)
    oracle, _ = dubins_oracle.min_time(x, y, th, rho, seeds=_arrival_phi(x, y, th, rho))
    rel = np.abs(mine - oracle) / np.maximum(oracle, 1.0)
    worst = int(np.argmax(rel))
    assert rel.max() <= 1e-7, (x[worst], y[worst], th[worst], mine[worst], oracle[worst])
    return rel.max()


@pytest.mark.parametrize(
    ("rho", "seed", "n"),
    [
        (1.0, 11, 3000),
        (1.0, 12, 2000),
        (1.5, 13, 1500),
        (2.0, 14, 1500),
        (3.0, 15, 1000),
        (4.0, 16, 1000),
    ],
)
def test_minimum_time_equals_oracle(rho, seed, n):
    """10,000 seeded states in all: T equals min over phi of the Dubins length to 1e-7 relative
    (relative to max(T, r / V))."""
    rng = np.random.default_rng(seed)
    if seed == 12:
        x, y, th = _special_curve_states(rng, n)
    else:
        x, y, th = _states(rng, n, rho)
    _check_against_oracle(x, y, th, rho)


def test_oracle_evaluator_agrees_with_ompl_where_ompl_is_exact():
    rng = np.random.default_rng(5)
    om = dubins_oracle.OmplDubins()
    n = 3000
    a = rng.uniform(-6, 6, (6, n))
    a[2] = rng.uniform(-np.pi, np.pi, n)
    a[5] = rng.uniform(-np.pi, np.pi, n)
    mine = dubins_oracle.dubins_length(*a)
    checked = 0
    for i in range(n):
        d, miss = om.distance(*a[:, i])
        if miss < 1e-11:
            assert abs(d - mine[i]) <= 1e-9 * (1 + d)
            checked += 1
    assert checked > 0.95 * n


@pytest.mark.parametrize("rho", [1.0, 1.7, 4.0])
def test_flying_the_plan_ends_on_the_circle_with_its_heading(rho):
    rng = np.random.default_rng(int(rho * 10))
    x, y, th = _states(rng, 300, rho)
    for xi, yi, ti in zip(x, y, th, strict=True):
        p = plan_to_circle(xi, yi, ti, 1.0, 1.0, "ccw", rho)
        assert sum(d for _, d in p.segments) == pytest.approx(p.time_s, abs=1e-12)
        assert all(u in (-1.0, 0.0, 1.0) for u, _ in p.segments)
        xe, ye, te = fly_segments(xi, yi, ti, p.segments, 1.0)
        assert abs(math.hypot(xe, ye) - rho) < 1e-7
        assert abs(math.remainder(te - math.atan2(xe, -ye), 2 * math.pi)) < 1e-7


def test_paper_special_points():
    # q_S = gamma^-(pi/3) = (-sqrt 3, 0): bang for pi/3, start of the turnpike
    p = plan_to_circle(*q_state(-SQ3, 0.0), 1.0)
    assert p.time_s == pytest.approx(math.pi / 3, abs=1e-12)
    assert p.kind == "bang" and p.segments[0][0] == -1.0
    # q_bottom = (-sqrt 3, -2) = gamma^-(2 pi / 3)
    assert plan_to_circle(*q_state(-SQ3, -2.0), 1.0).time_s == pytest.approx(
        2 * math.pi / 3, abs=1e-12
    )
    # bar q_S = gamma^-(5 pi / 3) = (sqrt 3, 0): gamma^- still optimal there (not after)
    assert plan_to_circle(*q_state(SQ3, 0.0), 1.0).time_s == pytest.approx(
        5 * math.pi / 3, abs=1e-9
    )
    after = q_flow([(-1, 5 * math.pi / 3 + 0.05)])
    assert plan_to_circle(*q_state(*after), 1.0).time_s < 5 * math.pi / 3 + 0.05 - 1e-3
    # q_bottom and q_middle lie on the cut locus K2 (q_middle also on gamma_double): distinct
    # optimal paths of equal time -- at q_middle three (two bang-bang, one bang-bang-bang)
    for q, count in [((-math.sqrt(15) / 4, -0.75), 3)]:
        plans = candidate_plans(*q_state(*q), 1.0, 1.0, "ccw", None)
        ties = {
            tuple((u, round(d, 6)) for u, d in p.segments)
            for p in plans
            if p.time_s <= plans[0].time_s + 1e-9
        }
        assert len(ties) == count, ties
    # q_top, where K2 leaves the switching curve tangentially ((C, K)_2): its time is the
    # oracle's, reached by the family 2.3 bang-bang path (+1, then -1)
    q_top = (-math.sqrt(59 * SQ3 / 2 - 51), (5 * SQ3 - 9) / 2)
    p = plan_to_circle(*q_state(*q_top), 1.0)
    x, y, th = (np.array([v]) for v in q_state(*q_top))
    assert p.time_s == pytest.approx(dubins_oracle.min_time(x, y, th, 1.0)[0][0], abs=1e-9)
    assert p.kind == "bang-bang" and p.segments[0][0] == 1.0


def test_tau1_tau2_switching_curve_family_1():
    """eq. 3.10, 3.11: from q0, u = -1 for tau1 then +1 for tau2; the end point has T = tau1 + tau2
    while that point is before the cut locus K2 (alpha up to about 2.02); for alpha nearer
    2 pi / 3 the end point lies past K2 and a shorter path exists (the oracle agrees)."""
    for al in np.linspace(np.pi / 2 + 1e-3, 2.0, 12):
        t1 = -al + math.acos(2 * math.cos(al))
        t2 = 2 * math.acos(2 * math.cos(al))
        q = q_flow([(-1, t1), (1, t2)])
        p = plan_to_circle(*q_state(*q), 1.0)
        assert p.time_s == pytest.approx(t1 + t2, abs=1e-9)
        assert p.kind == "bang-bang" and p.segments[0][0] == 1.0
    for al in (2.05, 2.08):
        t1 = -al + math.acos(2 * math.cos(al))
        q = q_flow([(-1, t1), (1, 2 * math.acos(2 * math.cos(al)))])
        assert (
            plan_to_circle(*q_state(*q), 1.0).time_s < t1 + 2 * math.acos(2 * math.cos(al)) - 1e-2
        )


def test_remark_3_12_limit_and_discontinuity():
    """V(q_n) = -alpha_n + 3 arccos(2 cos alpha_n) -> pi as alpha_n -> pi / 2, while V(q0) = 0."""
    for al in [np.pi / 2 + 1e-2, np.pi / 2 + 1e-3, np.pi / 2 + 1e-4]:
        t1 = -al + math.acos(2 * math.cos(al))
        q = q_flow([(-1, t1), (1, 2 * math.acos(2 * math.cos(al)))])
        expected = -al + 3 * math.acos(2 * math.cos(al))
        assert plan_to_circle(*q_state(*q), 1.0).time_s == pytest.approx(expected, abs=1e-9)
        assert math.hypot(q[0], q[1] - 1.0) < 1e-1
    assert expected == pytest.approx(math.pi, abs=1e-3)
    assert plan_to_circle(*q_state(0.0, 1.0), 1.0).kind == "on-circle"


def test_lemma_3_13_straight_pieces_and_inflections_on_a_line_through_the_centre():
    rng = np.random.default_rng(7)
    seen = set()
    for rho in (1.0, 2.5):
        x, y, th = _states(rng, 400, rho)
        for xi, yi, ti in zip(x, y, th, strict=True):
            p = plan_to_circle(xi, yi, ti, 1.0, 1.0, "ccw", rho)
            pts = []
            state = (xi, yi, ti)
            for k, seg in enumerate(p.segments[:-1]):
                state = fly_segments(*state, [seg], 1.0)
                nxt = p.segments[k + 1][0]
                if seg[0] == 0.0 or nxt == 0.0 or nxt != seg[0]:
                    pts.append(state)
            if len(pts) >= 1 and p.kind in ("bang-singular-bang", "bang-bang-bang"):
                seen.add(p.kind)
                if p.kind == "bang-singular-bang":
                    # the straight piece runs along a line through O
                    sx, sy, sth = pts[0]
                    assert abs(sx * math.sin(sth) - sy * math.cos(sth)) < 1e-7
                else:
                    (ax, ay, _), (bx, by, _) = pts
                    assert abs(ax * by - ay * bx) < 1e-7 * (
                        1 + math.hypot(ax, ay) * math.hypot(bx, by)
                    )
    assert seen == {"bang-singular-bang", "bang-bang-bang"}


def test_k1_has_two_optimal_paths_of_equal_time():
    for big_x in (2.0, 3.0, 10.0):
        plans = candidate_plans(*q_state(big_x, 0.0), 1.0, 1.0, "ccw", None)
        a, b = plans[0], next(p for p in plans[1:] if p.segments[0][0] != plans[0].segments[0][0])
        assert b.time_s == pytest.approx(a.time_s, abs=1e-9)
        # and just off K1 the tie breaks
        up = plan_to_circle(*q_state(big_x, 1e-4), 1.0)
        down = plan_to_circle(*q_state(big_x, -1e-4), 1.0)
        assert up.segments[0][0] != down.segments[0][0]


def test_design_facts_turnpike_and_gamma_minus():
    for d in (SQ3, 2.0, 5.0, 40.0):
        p = plan_to_circle(d, 0.0, math.pi, 1.0)  # heading straight at the centre
        assert p.time_s == pytest.approx(d - SQ3 + math.pi / 3, abs=1e-12)
    for t in np.linspace(0.05, 2 * np.pi / 3, 8):
        assert plan_to_circle(*q_state(*gamma_minus(t)), 1.0).time_s == pytest.approx(t, abs=1e-12)


def test_mirror_and_scaling():
    rng = np.random.default_rng(3)
    x, y, th = _states(rng, 200, 2.0)
    t = plan_times(x, y, th, 1.0, 1.0, "ccw", 2.0)
    assert np.allclose(plan_times(x, -y, -th, 1.0, 1.0, "cw", 2.0), t, rtol=1e-12, atol=1e-12)
    assert np.allclose(plan_times(30 * x, 30 * y, th, 30.0, 15.0, "ccw", 60.0), 2 * t, rtol=1e-12)
    u = plan_first_turn_rates(x, y, th, 1.0, 1.0, "ccw", 2.0)
    assert np.array_equal(plan_first_turn_rates(x, -y, -th, 1.0, 1.0, "cw", 2.0), -u)
    p = plan_to_circle(x[0], -y[0], -th[0], 1.0, 1.0, "cw", 2.0)
    xe, ye, te = fly_segments(x[0], -y[0], -th[0], p.segments, 1.0)
    assert abs(math.hypot(xe, ye) - 2.0) < 1e-7
    assert abs(math.remainder(te - math.atan2(-xe, ye), 2 * math.pi)) < 1e-7  # clockwise tangent


@pytest.mark.parametrize("rho", [1.0, 1.5, 2.0, 4.0])
def test_scalar_fast_path_agrees_with_the_batch_form(rho):
    rng = np.random.default_rng(int(40 * rho))
    x, y, th = _states(rng, 1500, rho)
    if rho == 1.0:
        sx, sy, sth = _special_curve_states(rng, 1500)
        x, y, th = np.r_[x, sx], np.r_[y, sy], np.r_[th, sth]
    t = plan_times(x, y, th, 1.0, 1.0, "ccw", rho)
    u = plan_first_turn_rates(x, y, th, 1.0, 1.0, "ccw", rho)
    for i in range(x.shape[0]):
        p = plan_to_circle(x[i], y[i], th[i], 1.0, 1.0, "ccw", rho)
        assert p.time_s == pytest.approx(t[i], rel=1e-11, abs=1e-11)
        if p.segments and abs(p.time_s - t[i]) < 1e-13:
            assert p.segments[0][0] == u[i] or p.segments[0][1] < 1e-9


def test_feedback_on_the_circle_flies_the_circle():
    assert feedback_turn_rate(0.0, -30.0, 0.0, 10.0, 5.0, "ccw", 30.0) == pytest.approx(5.0 / 30.0)
    assert feedback_turn_rate(0.0, 30.0, 0.0, 10.0, 5.0, "cw", 30.0) == pytest.approx(-5.0 / 30.0)
    # far out, heading at the centre: the plan's first segment (straight, the turnpike)
    assert feedback_turn_rate(200.0, 0.0, math.pi, 10.0, 5.0) == 0.0
    # and it is pure: the same inputs give the same command
    a = feedback_turn_rate(12.0, 3.0, 0.4, 10.0, 5.0, previous_turn_rate_rad_s=0.5)
    assert a == feedback_turn_rate(12.0, 3.0, 0.4, 10.0, 5.0, previous_turn_rate_rad_s=0.5)


def test_fly_segments_to_a_time_along_the_plan():
    p = plan_to_circle(20.0, 5.0, 1.0, 2.0, 3.0)
    half = fly_segments(20.0, 5.0, 1.0, p.segments, 3.0, t_s=p.time_s / 2)
    rest = plan_to_circle(*half, 2.0, 3.0)
    assert rest.time_s == pytest.approx(p.time_s / 2, abs=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"x_m": math.nan}, "x_m"),
        ({"y_m": math.inf}, "y_m"),
        ({"theta_rad": math.nan}, "theta_rad"),
        ({"radius_m": 0.0}, "radius_m"),
        ({"radius_m": -1.0}, "radius_m"),
        ({"speed_m_s": 0.0}, "speed_m_s"),
        ({"speed_m_s": math.nan}, "speed_m_s"),
        ({"direction": "up"}, "direction"),
        ({"circle_radius_m": 0.5}, "circle_radius_m"),
        ({"circle_radius_m": math.inf}, "circle_radius_m"),
    ],
)
def test_bad_input_names_the_argument(kwargs, name):
    args = {
        "x_m": 3.0,
        "y_m": 4.0,
        "theta_rad": 0.1,
        "radius_m": 1.0,
        "speed_m_s": 1.0,
        "direction": "ccw",
        "circle_radius_m": None,
    }
    args.update(kwargs)
    for fn in (plan_to_circle, plan_times, plan_first_turn_rates, feedback_turn_rate):
        with pytest.raises(ValueError, match=name):
            fn(**args)


def test_fly_segments_bad_input():
    with pytest.raises(ValueError, match="duration"):
        fly_segments(0.0, 0.0, 0.0, [(1.0, -1.0)], 1.0)
    with pytest.raises(ValueError, match="speed_m_s"):
        fly_segments(0.0, 0.0, 0.0, [(1.0, 1.0)], 0.0)
    with pytest.raises(ValueError, match="t_s"):
        fly_segments(0.0, 0.0, 0.0, [(1.0, 1.0)], 1.0, t_s=math.nan)


@pytest.mark.parametrize(("rho", "direction"), [(1.0, "ccw"), (2.5, "cw")])
def test_scalar_feedback_agrees_with_the_batch_feedback(rho, direction):
    rng = np.random.default_rng(int(rho * 7))
    x, y, th = _states(rng, 400, rho)
    x, y = 10.0 * x, 10.0 * y
    prev = rng.choice([-0.5, 0.0, 0.5, 0.13], x.shape[0])
    batch = feedback_turn_rates(x, y, th, 10.0, 5.0, direction, 10.0 * rho, prev, 0.02)

    def cost(i, u):
        # dt + T(flow_u(dt)): the look-ahead cost both forms minimise
        w = np.array([u])
        xi, yi, ti = (np.array([v[i]]) for v in (x, y, th))
        th1 = ti + w * 0.02
        if u == 0.0:
            x1, y1 = xi + 5.0 * 0.02 * np.cos(ti), yi + 5.0 * 0.02 * np.sin(ti)
        else:
            x1 = xi + 5.0 / w * (np.sin(th1) - np.sin(ti))
            y1 = yi - 5.0 / w * (np.cos(th1) - np.cos(ti))
        return 0.02 + plan_times(x1, y1, th1, 10.0, 5.0, direction, 10.0 * rho)[0]

    differ = 0
    for i in range(x.shape[0]):
        u = feedback_turn_rate(x[i], y[i], th[i], 10.0, 5.0, direction, 10.0 * rho, prev[i], 0.02)
        assert abs(u) <= 0.5 + 1e-12
        if u != pytest.approx(batch[i], abs=1e-9):
            # only where two commands tie (e.g. exactly on C, heading reversed: K1-like)
            assert cost(i, u) == pytest.approx(cost(i, batch[i]), abs=1e-6)
            differ += 1
    assert differ <= 0.02 * x.shape[0]


@pytest.mark.parametrize(("rho", "dt"), [(1.0, 0.005), (1.0, 0.05), (1.6, 0.0125)])
def test_the_lookahead_shortcut_picks_what_the_full_lookahead_picks(rho, dt, monkeypatch):
    """The shortcut (two solves, issue 12 §4) is exact: along closed-loop approaches from
    random starts, and from random states with each kind of previous command, it returns the
    very float the seven-solve look-ahead returns; and it decides most approach steps."""
    rng = np.random.default_rng(int(100 * rho + 1000 * dt))
    fast = time_optimal._lookahead_fast
    decided = []

    def counting(*args):
        u = fast(*args)
        decided.append(u is not None)
        return u

    def both(x, y, th, prev):
        monkeypatch.setattr(time_optimal, "_lookahead_fast", counting)
        u = time_optimal._feedback_scalar(x, y, th, rho, dt, prev)
        monkeypatch.setattr(time_optimal, "_lookahead_fast", lambda *a: None)
        full = time_optimal._feedback_scalar(x, y, th, rho, dt, prev)
        assert u == full, (x, y, th, prev)
        return u

    for _ in range(12):  # closed loop: prev is the last command, as in the tracker
        x, y, th = rng.uniform(-8.0, 8.0), rng.uniform(-8.0, 8.0), rng.uniform(-math.pi, math.pi)
        prev = math.nan
        for _ in range(int(3.0 / dt)):
            prev = both(x, y, th, prev)
            x, y, th = time_optimal._flow(x, y, th, prev, dt)
    for _ in range(1500):  # anywhere, with any kind of previous command
        r, a = rng.uniform(0.0, 12.0), rng.uniform(-math.pi, math.pi)
        prev = float(rng.choice([math.nan, 1.0, -1.0, 0.0, 0.3]))
        both(r * math.cos(a), r * math.sin(a), rng.uniform(-math.pi, math.pi), prev)
    assert np.mean(decided) >= 0.8


@pytest.mark.parametrize("t", [0.3, 1.0, 2.0, 2.8])
def test_just_off_gamma_minus_the_time_jumps_and_no_rounding_hides_it(t):
    """Remark 3.12: T is discontinuous on gamma^-([0, pi)).  A state 1e-9 r to the side where
    its right-turn circle cuts C must not be given gamma^-'s time by clipping a piece of length
    -1e-9 to 0; on the other side a 1e-9-short left turn first keeps T continuous."""
    big_x, big_y = gamma_minus(t)
    x, y, th = q_state(big_x, big_y)
    for dy in (1e-9, -1e-9):
        p = plan_to_circle(x, y + dy, th, 1.0)
        inside = math.hypot(x, y + dy - 1.0) < 2.0  # right-turn circle (centre (x, y - 1)) cuts C
        xe, ye, te = fly_segments(x, y + dy, th, p.segments, 1.0)
        assert abs(math.hypot(xe, ye) - 1.0) < 1e-10
        assert abs(math.remainder(te - math.atan2(xe, -ye), 2 * math.pi)) < 1e-10
        if inside:
            assert p.time_s > t + 1.0
        else:
            assert p.time_s == pytest.approx(t, abs=1e-6)
        ref = dubins_oracle.min_time(np.array([x]), np.array([y + dy]), np.array([th]), 1.0)[0]
        assert p.time_s == pytest.approx(ref[0], rel=1e-7)


def test_feedback_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="previous_turn_rate_rad_s"):
        feedback_turn_rate(3.0, 4.0, 0.1, 1.0, previous_turn_rate_rad_s=math.nan)
    with pytest.raises(ValueError, match="control_period_s"):
        feedback_turn_rate(3.0, 4.0, 0.1, 1.0, control_period_s=0.0)
    with pytest.raises(ValueError, match="control_period_s"):
        feedback_turn_rates([3.0], [4.0], [0.1], 1.0, control_period_s=-1.0)
    with pytest.raises(ValueError, match="x_m"):
        feedback_turn_rates([3.0, math.inf], [4.0, 1.0], [0.1, 0.2], 1.0)
