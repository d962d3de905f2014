"""Paper §4.2 STEP 1 for the Lyapunov laws: t* against an independent event-located integration."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from companion.geometry.so3 import exp_so3, hat
from companion.guidance.lyapunov2d import kbar_nd, turn_rate
from companion.guidance.lyapunov3d import Law3D, _checked_state, body_rates, law_3d, rates_nd
from companion.guidance.lyapunov_tstar import (
    _band_reach_nd,
    _body_state_nd,
    _closed_loop_3d,
    _cubic_range,
    _hermite_entry,
    _kbar_slope_nd,
    time_to_band_2d,
    time_to_band_3d,
)

RNG = np.random.default_rng(5)


def _law2(ratio: float) -> dict:
    r, v = 50.0, 15.0
    big_r = ratio * r
    return dict(
        radius_m=r, speed_m_s=v, a_rad_s=0.2 * v / big_r, eps_m=0.3 * big_r, circle_radius_m=big_r
    )


LAW3 = dict(
    radius_m=2.0,
    speed_m_s=1.0,
    rate_limits_rad_s=(0.1, 0.1, 0.5),
    sigma=1.0,
    a_rad_s=0.1,
    eps_m=1.0,
)


def _reference_2d(law: dict, start: tuple[float, float, float], horizon: float) -> float:
    big_r, eps, v = law["circle_radius_m"], law["eps_m"], law["speed_m_s"]

    def rhs(_t: float, s: np.ndarray) -> list[float]:
        return [v * math.cos(s[2]), v * math.sin(s[2]), turn_rate(s[0], s[1], s[2], **law)]

    def band(_t: float, s: np.ndarray) -> float:
        return abs(math.hypot(s[0], s[1]) - big_r) - eps

    band.terminal = True  # type: ignore[attr-defined]
    band.direction = -1  # type: ignore[attr-defined]
    sol = solve_ivp(
        rhs, (0, horizon), list(start), method="DOP853", events=band, rtol=1e-10, atol=1e-9
    )
    return float(sol.t_events[0][0]) if sol.t_events[0].size else math.inf


def _random_start_2d(big_r: float) -> tuple[float, float, float]:
    rho = big_r * float(RNG.choice([RNG.uniform(0.0, 0.6), RNG.uniform(1.5, 12.0)]))
    ang = float(RNG.uniform(-math.pi, math.pi))
    return rho * math.cos(ang), rho * math.sin(ang), float(RNG.uniform(-math.pi, math.pi))


@pytest.mark.parametrize("ratio", [1.0, 2.0, 4.0])
def test_2d_agrees_with_event_located_integration(ratio: float) -> None:
    law = _law2(ratio)
    ts = law["radius_m"] / law["speed_m_s"]  # one nondimensional time unit
    for _ in range(6):
        start = _random_start_2d(law["circle_radius_m"])
        ref = _reference_2d(law, start, 600.0)
        fine = time_to_band_2d(*start, **law, dt_s=0.01 * ts)
        coarse = time_to_band_2d(*start, **law)
        assert math.isfinite(ref)
        # the law is held over each step: first order in dt
        assert fine == pytest.approx(ref, abs=0.05 * ts + 2e-3 * ref)
        assert coarse == pytest.approx(ref, abs=0.5 * ts + 2e-2 * ref)


@pytest.mark.parametrize("ratio", [1.0, 3.0])
def test_2d_is_never_faster_than_flying_straight_at_the_band(ratio: float) -> None:
    law = _law2(ratio)
    big_r, eps, v = law["circle_radius_m"], law["eps_m"], law["speed_m_s"]
    for _ in range(100):
        x, y, th = _random_start_2d(big_r)
        gap = abs(math.hypot(x, y) - big_r) - eps
        t = time_to_band_2d(x, y, th, **law)
        if gap < 0:
            assert t == 0.0
        else:
            assert t >= gap / v * (1 - 1e-9)
            assert time_to_band_2d(x, y, th, **law, horizon_s=0.99 * gap / v) == math.inf


def test_2d_on_the_circle_is_zero_and_cw_is_the_mirror() -> None:
    law = _law2(2.0)
    big_r = law["circle_radius_m"]
    assert time_to_band_2d(big_r, 0.0, math.pi / 2, **law) == 0.0
    for _ in range(20):
        x, y, th = _random_start_2d(big_r)
        assert time_to_band_2d(x, -y, -th, **law, direction="cw") == pytest.approx(
            time_to_band_2d(x, y, th, **law), rel=1e-12
        )


def test_2d_scales_with_length_and_speed() -> None:
    base = dict(radius_m=1.0, speed_m_s=1.0, a_rad_s=0.15, eps_m=0.4, circle_radius_m=1.3)
    length, speed = 120.0, 25.0
    scaled = dict(
        radius_m=length,
        speed_m_s=speed,
        a_rad_s=0.15 * speed / length,
        eps_m=0.4 * length,
        circle_radius_m=1.3 * length,
    )
    for _ in range(10):
        x, y, th = _random_start_2d(1.3)
        t = time_to_band_2d(x, y, th, **base, dt_s=0.05, horizon_s=300.0)
        t_scaled = time_to_band_2d(
            x * length,
            y * length,
            th,
            **scaled,
            dt_s=0.05 * length / speed,
            horizon_s=300.0 * length / speed,
        )
        assert t_scaled == pytest.approx(t * length / speed, rel=1e-9)


def _reference_3d(law: dict, x0: np.ndarray, r0: np.ndarray, horizon: float) -> float:
    big_r, eps, v = law.get("circle_radius_m") or law["radius_m"], law["eps_m"], law["speed_m_s"]

    def rhs(_t: float, s: np.ndarray) -> np.ndarray:
        u_, _, vt = np.linalg.svd(s[3:].reshape(3, 3))
        rot = u_ @ vt
        w = body_rates(s[:3], rot, **law)
        return np.concatenate([v * rot[:, 0], (rot @ hat(w)).ravel()])

    def band(_t: float, s: np.ndarray) -> float:
        return max(abs(math.hypot(s[0], s[1]) - big_r), abs(s[2])) - eps

    band.terminal = True  # type: ignore[attr-defined]
    band.direction = -1  # type: ignore[attr-defined]
    s0 = np.concatenate([x0, r0.ravel()])
    sol = solve_ivp(rhs, (0, horizon), s0, method="DOP853", events=band, rtol=1e-9, atol=1e-9)
    return float(sol.t_events[0][0]) if sol.t_events[0].size else math.inf


@pytest.mark.parametrize(
    "x0, w0",
    [((50.0, 20.0, 20.0), (0.0, 0.0, 0.0)), ((-6.0, 3.0, -4.0), (0.3, -0.2, 2.0))],
)
def test_3d_agrees_with_event_located_integration(x0: tuple, w0: tuple) -> None:
    p, r = np.array(x0), exp_so3(w0)
    ref = _reference_3d(LAW3, p, r, 400.0)
    assert math.isfinite(ref)
    assert time_to_band_3d(p, r, **LAW3, dt_s=0.01) == pytest.approx(ref, abs=0.05 + 2e-3 * ref)
    assert time_to_band_3d(p, r, **LAW3) == pytest.approx(ref, abs=0.5 + 2e-2 * ref)


def test_3d_wider_circle_agrees_with_event_located_integration() -> None:
    law = dict(LAW3, circle_radius_m=6.0, a_rad_s=0.05, eps_m=1.5)
    p, r = np.array([30.0, -10.0, 8.0]), exp_so3([0.2, -0.1, 0.5])
    ref = _reference_3d(law, p, r, 400.0)
    assert math.isfinite(ref)
    assert time_to_band_3d(p, r, **law) == pytest.approx(ref, abs=0.5 + 2e-2 * ref)
    assert time_to_band_3d(np.array([0.0, -6.0, 0.0]), np.eye(3), **law) == 0.0


def test_3d_lower_bound_zero_on_c1_and_horizon() -> None:
    assert time_to_band_3d(np.array([0.0, -2.0, 0.0]), np.eye(3), **LAW3) == 0.0
    # horizontally on the circle but too high: not in the band
    p = np.array([0.0, -2.0, 10.0])
    t = time_to_band_3d(p, np.eye(3), **LAW3)
    assert t >= 9.0 / LAW3["speed_m_s"]
    assert time_to_band_3d(p, np.eye(3), **LAW3, horizon_s=8.9) == math.inf


@pytest.mark.parametrize("name, value", [("dt_s", 0.0), ("dt_s", math.nan), ("horizon_s", -1.0)])
def test_bad_step_or_horizon_raises(name: str, value: float) -> None:
    with pytest.raises(ValueError, match=name):
        time_to_band_2d(10.0, 0.0, 0.0, **_law2(1.0), **{name: value})
    with pytest.raises(ValueError, match=name):
        time_to_band_3d(np.ones(3), np.eye(3), **LAW3, **{name: value})


def test_bad_state_raises() -> None:
    with pytest.raises(ValueError, match="x_m"):
        time_to_band_2d(math.nan, 0.0, 0.0, **_law2(1.0))
    with pytest.raises(ValueError, match="direction"):
        time_to_band_2d(1.0, 0.0, 0.0, **_law2(1.0), direction="up")
    with pytest.raises(ValueError, match="R"):
        time_to_band_3d(np.ones(3), np.eye(3) * 2.0, **LAW3)
    with pytest.raises(ValueError, match="pos_m"):
        time_to_band_3d(np.ones(2), np.eye(3), **LAW3)


def _body_frame_reference(law: Law3D, xb0: np.ndarray, g0: np.ndarray, t_nd: float) -> np.ndarray:
    """Eq. 2.5 in the body frame, xb' = e1 + xb x u, g' = g x u, by DOP853 (nondimensional)."""

    def rhs(_t: float, s: np.ndarray) -> list[float]:
        k = rates_nd(law, s[0], s[2], s[3], s[4])
        return [*(np.array([1.0, 0.0, 0.0]) + np.cross(s[:3], k)), *np.cross(s[3:], k)]

    s0 = np.concatenate([xb0, g0])
    sol = solve_ivp(rhs, (0, t_nd), s0, method="DOP853", rtol=1e-12, atol=1e-12, max_step=0.01)
    return sol.y[:, -1]


def test_3d_integrator_is_second_order_and_keeps_g_a_unit_vector() -> None:
    # flown short of the band (t* is 51 time units here) so the flight is compared whole
    law = law_3d(**LAW3)
    p, r = np.array([25.0, 10.0, 10.0]), exp_so3([0.3, -0.2, 2.0])
    xb0, g0 = r.T @ p, r[2]
    ref = _body_frame_reference(law, xb0, g0, 20.0)
    errs = []
    for tol in (1e-3, 1e-4, 1e-5, 1e-6):
        t, xb, g = _closed_loop_3d(law, tuple(xb0), tuple(g0), 20.0, 0.01, tol)
        assert t == math.inf
        # R's third row is moved by exact rotations only
        assert math.sqrt(sum(v * v for v in g)) == pytest.approx(1.0, abs=1e-12)
        errs.append(float(np.max(np.abs(np.array(xb + g) - ref))))
    assert errs[-1] < 5e-4
    # local error ~ h^3 held at tol: the global error falls as tol^(2/3), ~4.6 per decade
    for coarse, fine in itertools.pairwise(errs):
        assert fine < coarse / 3.0


def test_3d_tolerance_tightens_t_star() -> None:
    p, r = np.array([-6.0, 3.0, -4.0]), exp_so3([0.3, -0.2, 2.0])
    ref = _reference_3d(LAW3, p, r, 400.0)
    misses = [abs(time_to_band_3d(p, r, **LAW3, tol_rad=tol) - ref) for tol in (3e-4, 1e-5)]
    assert misses[1] < misses[0] < 0.2  # seconds, t* = 84 s
    assert misses[1] < 0.02
    with pytest.raises(ValueError, match="tol_rad"):
        time_to_band_3d(p, r, **LAW3, tol_rad=0.0)


@pytest.mark.parametrize("circle", [1.0, 3.0])
def test_kbar_slope_is_kbar_and_its_derivative(circle: float) -> None:
    a, eps, uc = 0.1, 0.5, 1.0 / circle
    for xb in np.linspace(-0.8, 0.8, 33):
        k, s = _kbar_slope_nd(float(xb), a, eps, uc)
        assert k == pytest.approx(kbar_nd(float(xb), a, eps, uc), abs=1e-15)
        dx = 1e-6
        fd = (kbar_nd(float(xb) + dx, a, eps, uc) - kbar_nd(float(xb) - dx, a, eps, uc)) / (2 * dx)
        assert s == pytest.approx(fd, rel=1e-5, abs=1e-8)


def test_band_reach_is_a_lower_bound() -> None:
    # straight at the band from outside, level: exactly the gap; grazing: more than the gap
    assert _band_reach_nd(-3.0, 0.0, 0.0, 3.0, 1.0, 0.5, 1.0) == pytest.approx(1.5)
    assert _band_reach_nd(0.0, 0.0, 0.0, 3.0, 1.0, 0.5, 1.0) > 1.5
    # inside the band horizontally but high: the climb-down bound
    assert _band_reach_nd(0.0, 0.0, 2.0, 1.0, 1.0, 0.5, 1.0) >= 1.5


def _hermite(u: np.ndarray, f0: float, s0: float, f1: float, s1: float) -> np.ndarray:
    """The cubic with values f0, f1 and slopes s0, s1 at u = 0, 1 (Hermite basis)."""
    v = 1.0 - u
    return v * v * (1 + 2 * u) * f0 + u * v * v * s0 + u * u * (3 - 2 * u) * f1 - u * u * v * s1


def test_cubic_range_is_the_range_of_the_hermite_cubic() -> None:
    rng = np.random.default_rng(11)
    u = np.linspace(0.0, 1.0, 200001)
    cases = [tuple(float(c) for c in rng.normal(size=4)) for _ in range(200)]
    cases += [(0.0, 1.0, 1.0, 1.0), (2.0, -0.5, 2.0, -0.5), (0.0, 2.0, 1.0, 0.0), (1.0, 0, 1.0, 0)]
    for f0, s0, f1, s1 in cases:
        f = _hermite(u, f0, s0, f1, s1)
        lo, hi = _cubic_range(f0, s0, f1, s1)
        assert lo == pytest.approx(float(f.min()), abs=1e-9)
        assert hi == pytest.approx(float(f.max()), abs=1e-9)


def test_hermite_entry_finds_where_the_band_error_falls_to_eps() -> None:
    # a = rho - R_c and b = z as cubics on a step of length h; the band error max(|a|, |b|)
    h, eps = 0.8, 0.5
    s = np.linspace(0.0, h, 400001)
    for a_poly, b_poly in [
        ((1.0, -1.5, 0.2, 0.3), (0.1, 0.2, -0.1, 0.0)),  # radial entry
        ((0.2, 0.1, 0.0, 0.0), (1.2, -0.4, -0.9, 0.3)),  # descending into the band
        ((0.9, -0.6, -0.5, 0.2), (-0.7, 0.6, 0.3, -0.2)),  # both at once
    ]:
        a, b = np.polyval(a_poly[::-1], s), np.polyval(b_poly[::-1], s)
        da = np.polyval(np.polyder(np.array(a_poly[::-1])), s)
        db = np.polyval(np.polyder(np.array(b_poly[::-1])), s)
        band = np.maximum(np.abs(a), np.abs(b)) - eps
        assert band[0] > 0.0 > band[-1]
        first = float(s[np.argmax(band < 0.0)])
        t = _hermite_entry(
            h, (a[0], da[0], a[-1], da[-1]), (b[0], db[0], b[-1], db[-1]), eps
        )  # cubics: the Hermite interpolants are exact
        assert t == pytest.approx(first, abs=1e-5)


def test_body_state_is_checked_states_and_refuses_what_it_refuses() -> None:
    rng = np.random.default_rng(12)
    for _ in range(200):
        p = rng.normal(scale=300.0, size=3)
        r = exp_so3(rng.normal(scale=2.0, size=3))
        xb, g = _body_state_nd(p, r, 80.0)
        pc, rc = _checked_state(p, r)
        np.testing.assert_allclose(xb, rc.T @ pc / 80.0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(g, rc[2], rtol=0, atol=0)
    r = exp_so3([0.3, -0.2, 1.0])
    near = r + 4e-6 * np.outer([1.0, 0.0, 0.0], [0.0, 1.0, 0.0])  # within ROTATION_TOL
    np.testing.assert_allclose(_body_state_nd(np.ones(3), near, 1.0)[1], near[2], atol=0)
    for bad_p, bad_r, key in [
        (np.ones(3), r * 1.001, "R must be a rotation"),
        (np.ones(3), r @ np.diag([1.0, 1.0, -1.0]), "R must be a rotation"),  # a reflection
        (np.ones(3), np.full((3, 3), math.nan), "R"),
        (np.ones(3), np.where(np.eye(3, k=2) > 0, math.nan, r), "R"),  # one off-diagonal NaN
        ([1.0, math.inf, 0.0], r, "pos_m"),
        (np.ones(4), r, "pos_m"),
        (np.ones(3), "abc", "R"),
    ]:
        with pytest.raises(ValueError, match=key):
            _checked_state(bad_p, bad_r)
        with pytest.raises(ValueError, match=key):
            _body_state_nd(bad_p, bad_r, 1.0)


def _first_entry_dense(law: Law3D, xb0: np.ndarray, g0: np.ndarray, t_nd: float) -> tuple:
    """(first time the band error is below eps, how long it stays), nd, by DOP853 every 1e-3."""
    rc, eps = law.circle_nd, law.eps_nd

    def rhs(_t: float, s: np.ndarray) -> list[float]:
        k = rates_nd(law, s[0], s[2], s[3], s[4])
        return [*(np.array([1.0, 0.0, 0.0]) + np.cross(s[:3], k)), *np.cross(s[3:], k)]

    s0 = np.concatenate([xb0, g0])
    sol = solve_ivp(rhs, (0, t_nd), s0, method="DOP853", rtol=1e-10, atol=1e-10, dense_output=True)
    ts = np.arange(0.0, t_nd, 1e-3)
    y = sol.sol(ts)
    z = np.einsum("ij,ij->j", y[:3], y[3:])
    rho = np.sqrt(np.maximum(np.einsum("ij,ij->j", y[:3], y[:3]) - z * z, 0.0))
    inside = np.maximum(np.abs(rho - rc), np.abs(z)) < eps
    if not inside.any():
        return math.inf, 0.0
    first = int(np.argmax(inside))
    stay = int(np.argmax(~inside[first:])) if (~inside[first:]).any() else len(ts) - first
    return float(ts[first]), stay * 1e-3


GUARD_LAW = dict(
    radius_m=100.0,
    speed_m_s=20.0,
    rate_limits_rad_s=(0.5, 0.5, 0.2),
    sigma=1.0,
    eps_m=50.0,
    a_rad_s=0.04,
)


@pytest.mark.parametrize(
    "pos_m, att",
    [
        # they cross a corner of the band in 0.9 s and 0.27 s; without the guard (steps only
        # cut by the accuracy) t* was 28.4 s and 49.6 s, the next entry
        ((-9.19, 21.16, 57.81), (-0.166, 0.204, 2.408)),
        ((-21.33, 43.45, -54.11), (-0.176, 0.081, -0.17)),
    ],
)
def test_3d_band_guard_catches_an_entry_that_grazes_the_band(pos_m: tuple, att: tuple) -> None:
    law = law_3d(**GUARD_LAW)
    p, r = np.array(pos_m), exp_so3(att)
    ref, stay = _first_entry_dense(law, r.T @ p / law.radius_m, r[2], 30.0)
    ref, stay = ref * law.time_scale_s, stay * law.time_scale_s
    assert stay < 1.0
    assert time_to_band_3d(p, r, **GUARD_LAW) == pytest.approx(ref, abs=0.1)


def test_3d_band_guard_misses_no_entry_near_the_band() -> None:
    # starts near the band's edge, where a step could enter and leave it: every first entry of
    # a dense reference flight is found, at the accuracy t* has elsewhere
    rng = np.random.default_rng(13)
    law = law_3d(**GUARD_LAW)
    checked = 0
    for _ in range(24):
        ang = rng.uniform(0.0, 2.0 * math.pi)
        rad = rng.choice([rng.uniform(150.0, 200.0), rng.uniform(0.0, 50.0)])
        p = np.array([rad * math.cos(ang), rad * math.sin(ang), rng.uniform(-80.0, 80.0)])
        r = exp_so3([rng.normal(scale=0.3), rng.normal(scale=0.3), rng.uniform(-3.0, 3.0)])
        t = time_to_band_3d(p, r, **GUARD_LAW, horizon_s=150.0)
        if t == 0.0:
            continue
        ref, _ = _first_entry_dense(law, r.T @ p / law.radius_m, r[2], 30.0)
        ref_s = ref * law.time_scale_s
        checked += 1
        assert t == pytest.approx(ref_s, abs=0.5 + 2e-2 * ref_s)
    assert checked >= 12


@pytest.mark.parametrize("dt_s", [0.1, 0.3])
def test_3d_an_entry_shorter_than_one_step_of_dt_s_is_found(dt_s: float) -> None:
    # a 10 m band crossed in 0.02 s, 0.225 s from the start: the guard's bound cuts the step
    # to dt_s, and the interpolants of that step dip into the band (without that search: inf)
    kw = dict(GUARD_LAW, eps_m=10.0)
    law = law_3d(**kw)
    p, r = np.array([-0.0547, 85.990, 8.057]), exp_so3([0.6147, -0.1245, 1.3578])
    ref, stay = _first_entry_dense(law, r.T @ p / law.radius_m, r[2], 1.0)
    assert stay * law.time_scale_s < 0.05
    t = time_to_band_3d(p, r, **kw, dt_s=dt_s, horizon_s=200.0)
    assert t == pytest.approx(ref * law.time_scale_s, abs=0.01)


def test_3d_default_tolerance_scales_with_a_narrow_band() -> None:
    # eps = 0.1 r_min, starts 1-3 eps off the band: the entry of a shallow approach moves by
    # the position error over eps, so the default tightens with eps (2e-3 unscaled: 11 s off)
    kw = dict(GUARD_LAW, eps_m=10.0)
    rng = np.random.default_rng(21)
    worst = 0.0
    for _ in range(30):
        ang = rng.uniform(0.0, 2.0 * math.pi)
        rad = 100.0 + rng.choice([-1.0, 1.0]) * 10.0 * rng.uniform(1.0, 3.0)
        p = np.array([rad * math.cos(ang), rad * math.sin(ang), rng.uniform(-30.0, 30.0)])
        r = exp_so3([rng.normal(scale=0.3), rng.normal(scale=0.3), rng.uniform(-3.0, 3.0)])
        ref = time_to_band_3d(p, r, **kw, horizon_s=200.0, tol_rad=1e-6, dt_s=0.005)
        t = time_to_band_3d(p, r, **kw, horizon_s=200.0)
        if math.isfinite(ref) and ref < 190.0:
            worst = max(worst, abs(t - ref))
    assert worst < 2.5


def test_3d_law_cache_is_the_uncached_law_and_still_refuses_bad_values() -> None:
    p, r = np.array([30.0, -10.0, 8.0]), exp_so3([0.2, -0.1, 0.5])
    cached = time_to_band_3d(p, r, **LAW3)
    as_array = dict(LAW3, rate_limits_rad_s=np.array(LAW3["rate_limits_rad_s"]))  # unhashable
    assert time_to_band_3d(p, r, **as_array) == cached
    assert time_to_band_3d(p, r, **dict(LAW3, a_rad_s=0.05)) != cached  # a key, not a stale law
    for _ in range(2):  # a refusal is not cached
        with pytest.raises(ValueError, match="sigma"):
            time_to_band_3d(p, r, **dict(LAW3, sigma=-1.0))
        with pytest.raises(ValueError, match="rate_limits_rad_s"):
            time_to_band_3d(p, r, **dict(LAW3, rate_limits_rad_s=(0.1, math.nan, 0.5)))
