"""Paper §2.1, eq. 2.4: the 2D Lyapunov-LaSalle law against its theory (Lemma 2.4, LaSalle)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from companion.guidance.lyapunov2d import lyapunov_2d, turn_rate

RNG = np.random.default_rng(7)
CIRCLE_RATIOS = [1.0, 1.7, 2.5, 4.0]  # R / r_min, issue 2 part 4


def _state(xb: float, yb: float, th: float, big_r: float) -> tuple[float, float, float]:
    """World (x, y, theta) of reduced coordinates (x_bar, y_bar), ccw circle of radius R."""
    xt, yt = xb, yb - big_r
    return math.cos(th) * xt - math.sin(th) * yt, math.sin(th) * xt + math.cos(th) * yt, th


def _x_bar(x: float, y: float, th: float) -> float:
    return math.cos(th) * x + math.sin(th) * y


def _law(big_r_ratio: float, r: float = 2.0, v: float = 1.5, eps_r: float = 0.5) -> dict:
    big_r = big_r_ratio * r
    return dict(
        radius_m=r,
        speed_m_s=v,
        a_rad_s=0.2 * v / big_r,
        eps_m=eps_r * big_r,
        circle_radius_m=big_r,
    )


def _fly_arc(x: float, y: float, th: float, u: float, v: float, t: float) -> tuple[float, ...]:
    """Exact Dubins arc (eq. 2.1) at constant turn rate u for time t (t may be negative)."""
    d = u * t
    f = v * t * (math.sin(d / 2) / (d / 2) if abs(d) > 1e-12 else 1.0)
    return x + f * math.cos(th + d / 2), y + f * math.sin(th + d / 2), th + d


def _closed_loop(law: dict, start: tuple[float, float, float], t_end: float, n: int) -> np.ndarray:
    """High-accuracy closed-loop trajectory (DOP853, tight tolerances), sampled at n times."""
    v = law["speed_m_s"]

    def rhs(_t: float, s: np.ndarray) -> list[float]:
        u = turn_rate(float(s[0]), float(s[1]), float(s[2]), **law)
        return [v * math.cos(s[2]), v * math.sin(s[2]), u]

    ts = np.linspace(0.0, t_end, n)
    sol = solve_ivp(
        rhs, (0.0, t_end), list(start), method="DOP853", t_eval=ts, rtol=1e-11, atol=1e-11
    )
    assert sol.success
    return sol.y.T


def test_eq_2_4_branches_in_the_papers_case() -> None:
    law = dict(radius_m=2.0, speed_m_s=1.0, a_rad_s=0.1, eps_m=2.0)  # Figure 1 (a)
    u_max = 0.5
    for th in np.linspace(-3, 3, 7):
        for yb in (-3.0, 0.0, 4.0):
            for xb in (0.0, 1e-9, 0.5, 30.0):
                assert turn_rate(*_state(xb, yb, th, 2.0), **law) == pytest.approx(u_max, abs=1e-12)
            for xb in (-2.0, -2.0 - 1e-9, -7.0, -100.0):
                assert turn_rate(*_state(xb, yb, th, 2.0), **law) == pytest.approx(0.1, abs=1e-12)
    inner = np.linspace(-2.0 + 1e-3, -1e-3, 400)
    us = [turn_rate(*_state(float(xb), 0.3, 0.4, 2.0), **law) for xb in inner]
    assert all(0.1 <= u <= u_max for u in us)
    # strictly below u_max until the flat end rounds to it (exp(-39) is below one ulp)
    assert all(u < u_max for xb, u in zip(inner, us, strict=True) if xb < -0.2)
    assert np.all(np.diff(us) >= -1e-15), "k-bar must not decrease with x_bar"
    # the paper's formula, in nondimensional units (lengths / r_min)
    xb = -0.8
    xn, en = xb / 2.0, 2.0 / 2.0
    expected = (u_max - 0.1) / (1 + math.exp(1 / (xn + en) + 1 / xn)) + 0.1
    assert turn_rate(*_state(xb, 0.3, 0.4, 2.0), **law) == pytest.approx(expected, rel=1e-13)


@pytest.mark.parametrize("ratio", CIRCLE_RATIOS)
def test_on_the_circle_the_turn_rate_is_v_over_r(ratio: float) -> None:
    law = _law(ratio)
    big_r, v = law["circle_radius_m"], law["speed_m_s"]
    for th in np.linspace(-math.pi, math.pi, 9):
        assert turn_rate(*_state(0.0, 0.0, float(th), big_r), **law) == pytest.approx(v / big_r)


@pytest.mark.parametrize("ratio", CIRCLE_RATIOS)
def test_turn_rate_stays_within_bounds_and_is_finite(ratio: float) -> None:
    law = _law(ratio)
    u_max = law["speed_m_s"] / law["radius_m"]
    for _ in range(500):
        x, y = RNG.normal(scale=20.0, size=2)
        u = turn_rate(float(x), float(y), float(RNG.uniform(-10, 10)), **law)
        assert math.isfinite(u)
        assert -u_max <= u <= u_max


@pytest.mark.parametrize("ratio", [1.0, 3.0])
def test_transition_edges_are_warning_free_and_flat(ratio: float) -> None:
    # pytest turns RuntimeWarning into errors: overflow in exp or a 0/0 would fail here
    law = _law(ratio)
    big_r, eps, v = law["circle_radius_m"], law["eps_m"], law["speed_m_s"]
    u_c = v / big_r
    u_max = v / law["radius_m"]
    tiny = [5e-324, 1e-310, 1e-300, 1e-200, 1e-16, 1e-12, 1e-8]
    for d in tiny:
        for xb in (-d, -eps + d * eps, d, eps - d * eps, eps + d):
            u = turn_rate(*_state(xb, 0.0, 0.3, big_r), **law)
            assert math.isfinite(u)
    # C-infinity flatness: the transition touches its end values with all derivatives zero
    assert turn_rate(*_state(-1e-3 * eps, 0.0, 0.3, big_r), **law) == pytest.approx(u_c, abs=1e-12)
    assert turn_rate(*_state(-eps * (1 - 1e-3), 0.0, 0.3, big_r), **law) == pytest.approx(
        law["a_rad_s"], abs=1e-12
    )
    if ratio > 1.0:
        assert turn_rate(*_state(1e-3 * eps, 0.0, 0.3, big_r), **law) == pytest.approx(
            u_c, abs=1e-12
        )
        assert turn_rate(*_state(eps, 0.0, 0.3, big_r), **law) == pytest.approx(u_max, abs=1e-12)


@pytest.mark.parametrize("ratio", CIRCLE_RATIOS)
def test_v_dot_is_2_x_bar_times_v_minus_r_u_and_never_positive(ratio: float) -> None:
    """Lemma 2.4's V' = 2 x_bar (V - R u) <= 0, by central differences along the exact flow."""
    law = _law(ratio)
    big_r, v = law["circle_radius_m"], law["speed_m_s"]
    h = 1e-5
    for _ in range(300):
        xb = float(RNG.choice([RNG.uniform(-1.5, 1.5) * law["eps_m"], RNG.normal(scale=10.0)]))
        s = _state(xb, float(RNG.normal(scale=5.0)), float(RNG.uniform(-4, 4)), big_r)
        u = turn_rate(*s, **law)
        vp = lyapunov_2d(*_fly_arc(*s, u, v, h), circle_radius_m=big_r)
        vm = lyapunov_2d(*_fly_arc(*s, u, v, -h), circle_radius_m=big_r)
        v_dot = (vp - vm) / (2 * h)
        theory = 2 * _x_bar(*s) * (v - big_r * u)
        assert v_dot == pytest.approx(theory, rel=1e-6, abs=1e-7)
        assert theory <= 1e-15


@pytest.mark.parametrize("ratio", CIRCLE_RATIOS)
def test_lyapunov_function_never_increases_along_trajectories(ratio: float) -> None:
    law = _law(ratio)
    big_r = law["circle_radius_m"]
    t_end = 40.0 * big_r / law["speed_m_s"]
    for start in [
        (3 * big_r, 0.0, 0.0),
        (0.2 * big_r, -0.4 * big_r, 2.5),
        (-8 * big_r, 5 * big_r, 1.0),
    ]:
        traj = _closed_loop(law, start, t_end, 1500)
        vs = np.array([lyapunov_2d(*s, circle_radius_m=big_r) for s in traj])
        assert np.max(np.diff(vs)) <= 1e-8 * vs[0]
        assert vs[-1] < vs[0]


def _fly_law(law: dict, x: float, y: float, th: float, t_end: float, h: float) -> tuple[float, ...]:
    """The closed loop with the law held over steps h, each an exact arc (converges as h -> 0)."""
    v = law["speed_m_s"]
    for _ in range(round(t_end / h)):
        x, y, th = _fly_arc(x, y, th, turn_rate(x, y, th, **law), v, h)
    return x, y, th


@pytest.mark.parametrize("ratio", [1.0, 2.5, 4.0])
def test_converges_from_a_grid_of_starts(ratio: float) -> None:
    law = _law(ratio, r=1.0, v=1.0, eps_r=1.0)
    big_r = law["circle_radius_m"]
    t_end = 150.0
    starts = [(0.0, 0.0, 0.0), (0.0, 0.0, 2.0)] + [
        (rho * big_r * math.cos(ang), rho * big_r * math.sin(ang), th)
        for rho, ang, th in itertools.product(
            (0.5, 2.0, 5.0), (0.0, 2.1, 4.2), (0.0, 1.6, 3.1, 4.7)
        )
    ]
    for start in starts:
        end = _fly_law(law, *start, t_end=t_end, h=0.1)
        v0 = lyapunov_2d(*start, circle_radius_m=big_r)
        v1 = lyapunov_2d(*end, circle_radius_m=big_r)
        assert math.sqrt(v1) < 0.2 * big_r, start
        assert v1 < v0
        assert abs(math.hypot(end[0], end[1]) - big_r) < 0.2 * big_r, start


@pytest.mark.parametrize("eps_m", [2.0, 0.5])
def test_figure_1_runs_reach_the_circle(eps_m: float) -> None:
    """Figure 1: start (20, 0, 0), u_max = 0.5 (r = 2, speed 1), a = 0.1, 200 time units."""
    law = dict(radius_m=2.0, speed_m_s=1.0, a_rad_s=0.1, eps_m=eps_m)
    traj = _closed_loop(law, (20.0, 0.0, 0.0), 200.0, 2001)
    radial = np.abs(np.hypot(traj[:, 0], traj[:, 1]) - 2.0)
    assert radial[-1] < 0.05 * 2.0
    vs = np.array([lyapunov_2d(*s, circle_radius_m=2.0) for s in traj])
    assert vs[-1] < 1e-3 * vs[0]


@pytest.mark.parametrize("xb0, yb0", [(1.0, 0.5), (0.3, -1.2), (2.0, 0.0), (0.01, 3.0)])
def test_escape_time_from_the_lasalle_set(xb0: float, yb0: float) -> None:
    """On E = {x_bar >= 0}, u = u_max and (x_bar, y_bar) rotates; it leaves E at the closed form.

    x_bar(t) = x0 cos(u t) + y0 sin(u t) solves eq. 2.3 there (x_bar' = u y_bar). The paper
    prints x0 cos - y0 sin, which swaps its cases y0 > 0 and y0 < 0; this is the corrected time.
    """
    law = dict(radius_m=2.0, speed_m_s=1.0, a_rad_s=0.1, eps_m=1.0)
    u = 0.5
    if yb0 > 0:
        t_exit = (math.pi - math.atan(xb0 / yb0)) / u
    elif yb0 < 0:
        t_exit = math.atan(xb0 / -yb0) / u
    else:
        t_exit = math.pi / (2 * u)
    s0 = _state(xb0, yb0, 0.7, 2.0)
    for frac in (0.25, 0.5, 0.75, 0.999):
        s = _fly_arc(*s0, u, 1.0, frac * t_exit)
        assert _x_bar(*s) > 0
        assert turn_rate(*s, **law) == u
    assert _x_bar(*_fly_arc(*s0, u, 1.0, t_exit)) == pytest.approx(0.0, abs=1e-12)
    assert _x_bar(*_fly_arc(*s0, u, 1.0, t_exit * 1.001)) < 0


def test_clockwise_is_the_mirror_image() -> None:
    law = _law(2.0)
    for _ in range(200):
        x, y = RNG.normal(scale=10.0, size=2)
        th = float(RNG.uniform(-4, 4))
        ccw = turn_rate(float(x), float(y), th, **law)
        cw = turn_rate(float(x), float(-y), -th, **law, direction="cw")
        assert cw == pytest.approx(-ccw, rel=1e-12, abs=1e-15)
    big_r = law["circle_radius_m"]
    # on the clockwise circle (x, y) = R (-sin th, cos th), heading th, u = -V/R
    for th in (0.0, 1.0, -2.0):
        s = (-big_r * math.sin(th), big_r * math.cos(th), th)
        assert turn_rate(*s, **law, direction="cw") == pytest.approx(-law["speed_m_s"] / big_r)


def test_speed_and_length_scale_the_law() -> None:
    base = dict(radius_m=1.0, speed_m_s=1.0, a_rad_s=0.1, eps_m=0.5, circle_radius_m=1.5)
    for length, speed in [(80.0, 20.0), (0.01, 3.0)]:
        scaled = dict(
            radius_m=length,
            speed_m_s=speed,
            a_rad_s=0.1 * speed / length,
            eps_m=0.5 * length,
            circle_radius_m=1.5 * length,
        )
        for _ in range(50):
            x, y = RNG.normal(scale=3.0, size=2)
            th = float(RNG.uniform(-4, 4))
            u = turn_rate(float(x), float(y), th, **base)
            assert turn_rate(float(x * length), float(y * length), th, **scaled) == pytest.approx(
                u * speed / length, rel=1e-12, abs=1e-15
            )


GOOD = dict(radius_m=2.0, speed_m_s=1.0, a_rad_s=0.1, eps_m=2.0)


@pytest.mark.parametrize(
    "name, value",
    [
        ("radius_m", 0.0),
        ("radius_m", -1.0),
        ("radius_m", math.nan),
        ("speed_m_s", 0.0),
        ("speed_m_s", -2.0),
        ("speed_m_s", math.inf),
        ("eps_m", 0.0),
        ("eps_m", math.nan),
        ("a_rad_s", math.nan),
        ("a_rad_s", 0.5),  # must be < u_max = 0.5
        ("a_rad_s", -0.6),  # must be >= -u_max
        ("direction", "left"),
        ("circle_radius_m", 1.0),  # below radius_m
        ("circle_radius_m", math.inf),
    ],
)
def test_bad_parameters_raise_naming_the_argument(name: str, value: object) -> None:
    kw = dict(GOOD, **{name: value})
    with pytest.raises(ValueError, match=name) as info:
        turn_rate(1.0, 2.0, 0.0, **kw)  # type: ignore[arg-type]
    assert repr(value) in str(info.value) or str(value) in str(info.value)


def test_a_must_stay_below_the_wider_circles_rate() -> None:
    with pytest.raises(ValueError, match="a_rad_s"):
        turn_rate(1.0, 2.0, 0.0, **dict(GOOD, circle_radius_m=8.0, a_rad_s=0.2))  # 0.2 > 1/8


@pytest.mark.parametrize("index, name", [(0, "x_m"), (1, "y_m"), (2, "theta_rad")])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "1.0x"])
def test_bad_state_raises_naming_the_argument(index: int, name: str, value: object) -> None:
    args: list[object] = [1.0, 2.0, 0.0]
    args[index] = value
    with pytest.raises(ValueError, match=name):
        turn_rate(*args, **GOOD)  # type: ignore[arg-type]
