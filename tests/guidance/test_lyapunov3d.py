"""Paper §2.2, eq. 2.8-2.11: the body-rate law on R^3 x SO(3) against Theorem 2.6's proof."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from companion.geometry.so3 import exp_so3, hat, left_jacobian_so3, orthonormality_error
from companion.guidance.lyapunov3d import body_rates, lyapunov_3d

RNG = np.random.default_rng(11)
J1, J2, J3 = hat([1.0, 0, 0]), hat([0, 1.0, 0]), hat([0, 0, 1.0])
DELTA1 = np.diag([1.0, -1.0, -1.0])
E1 = np.array([1.0, 0.0, 0.0])

# Figures 2 and 3: speed 1, u1max = u2max = 0.1, u3max = 0.5 (r3 = 2), a3 = 0.1, sigma = 1
PAPER = dict(radius_m=2.0, speed_m_s=1.0, rate_limits_rad_s=(0.1, 0.1, 0.5), sigma=1.0, a_rad_s=0.1)


def _law(ratio: float, eps_r: float = 1.0, v: float = 2.0, r: float = 3.0) -> dict:
    big_r = ratio * r
    return dict(
        radius_m=r,
        speed_m_s=v,
        rate_limits_rad_s=(0.3 * v / r, 0.2 * v / r, 1.2 * v / r),
        sigma=1.0,
        eps_m=eps_r * big_r,
        a_rad_s=0.2 * v / big_r,
        circle_radius_m=big_r,
    )


def _step(x: np.ndarray, rot: np.ndarray, w: np.ndarray, v: float, h: float) -> tuple:
    """Exact flow of eq. 2.5 at constant body rates w for time h (h may be negative)."""
    return x + v * h * rot @ left_jacobian_so3(w * h) @ E1, rot @ exp_so3(w * h)


def _random_rotation() -> np.ndarray:
    return exp_so3(RNG.normal(size=3) * 2.0)


def _circle_state(th: float, big_r: float, which: int) -> tuple[np.ndarray, np.ndarray]:
    """A point of C1 (which = 1) or C2 (which = 2) of radius R, paper §2.2.1."""
    if which == 1:
        return big_r * np.array([math.sin(th), -math.cos(th), 0.0]), exp_so3([0, 0, th])
    return big_r * np.array([math.sin(th), math.cos(th), 0.0]), DELTA1 @ exp_so3([0, 0, th])


def _closed_loop(law: dict, x0: np.ndarray, r0: np.ndarray, t_end: float, n: int) -> tuple:
    v = law["speed_m_s"]

    def rhs(_t: float, s: np.ndarray) -> np.ndarray:
        rot = s[3:].reshape(3, 3)
        # Runge-Kutta stages leave SO(3) by O(h^2); evaluate the law at the nearest rotation
        u_, _, vt = np.linalg.svd(rot)
        w = body_rates(s[:3], u_ @ vt, **law)
        return np.concatenate([v * rot[:, 0], (rot @ hat(w)).ravel()])

    ts = np.linspace(0.0, t_end, n)
    s0 = np.concatenate([x0, r0.ravel()])
    sol = solve_ivp(rhs, (0.0, t_end), s0, method="DOP853", t_eval=ts, rtol=1e-10, atol=1e-10)
    assert sol.success
    return sol.y[:3].T, sol.y[3:].T.reshape(-1, 3, 3)


@pytest.mark.parametrize("ratio", [1.0, 2.5, 4.0])
def test_v_dot_matches_the_papers_formula_and_is_never_positive(ratio: float) -> None:
    """V' = sigma x1 (1 - r3 u3) + u1 (sigma r3 x3 - tr(R J2 R' J3)) + u2 tr(R J1 R' J3) <= 0."""
    law = _law(ratio)
    r, v, big_r, sigma = law["radius_m"], law["speed_m_s"], law["circle_radius_m"], law["sigma"]
    h = 1e-5
    for _ in range(200):
        x = RNG.normal(scale=3.0 * big_r, size=3)
        rot = _random_rotation()
        w = body_rates(x, rot, **law)
        kw = dict(radius_m=r, sigma=sigma, circle_radius_m=big_r)
        vp = lyapunov_3d(*_step(x, rot, w, v, h), **kw)
        vm = lyapunov_3d(*_step(x, rot, w, v, -h), **kw)
        v_dot_nd = (vp - vm) / (2 * h) * r / v  # per nondimensional time unit
        xb = rot.T @ x / r + np.array([0.0, big_r / r, 0.0])
        u = w * r / v
        rc = big_r / r
        theory = (
            sigma * xb[0] * (1 - rc * u[2])
            + u[0] * (sigma * rc * xb[2] - np.trace(rot @ J2 @ rot.T @ J3))
            + u[1] * np.trace(rot @ J1 @ rot.T @ J3)
        )
        assert v_dot_nd == pytest.approx(theory, rel=1e-5, abs=1e-7)
        assert theory <= 1e-15


def test_lyapunov_function_is_eq_2_8() -> None:
    for _ in range(50):
        x = RNG.normal(scale=5.0, size=3)
        rot = _random_rotation()
        comm = rot @ J3 - J3 @ rot
        xb = rot.T @ x / 2.0 + np.array([0.0, 1.0, 0.0])
        expected = 0.5 * (0.7 * xb @ xb + np.trace(comm.T @ comm))
        assert lyapunov_3d(x, rot, radius_m=2.0, sigma=0.7) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("ratio", [1.0, 2.5, 4.0])
def test_on_c1_the_rates_are_zero_roll_pitch_and_v_over_r_yaw(ratio: float) -> None:
    law = _law(ratio)
    big_r = law["circle_radius_m"]
    for th in np.linspace(-3, 3, 7):
        x, rot = _circle_state(float(th), big_r, 1)
        w = body_rates(x, rot, **law)
        np.testing.assert_allclose(w, [0.0, 0.0, law["speed_m_s"] / big_r], atol=1e-12)
        assert (
            lyapunov_3d(x, rot, radius_m=law["radius_m"], sigma=1.0, circle_radius_m=big_r) < 1e-24
        )


def test_rates_stay_within_the_limits() -> None:
    law = _law(2.0)
    lim = np.array(law["rate_limits_rad_s"])
    lim[2] = law["speed_m_s"] / law["radius_m"]
    for _ in range(300):
        w = body_rates(RNG.normal(scale=20.0, size=3), _random_rotation(), **law)
        assert np.all(np.isfinite(w))
        assert np.all(np.abs(w) <= lim)


@pytest.mark.parametrize("ratio", [1.0, 4.0])
def test_lyapunov_function_never_increases_along_trajectories(ratio: float) -> None:
    law = _law(ratio)
    big_r = law["circle_radius_m"]
    kw = dict(radius_m=law["radius_m"], sigma=law["sigma"], circle_radius_m=big_r)
    t_end = 40.0 * law["radius_m"] / law["speed_m_s"]
    for x0, r0 in [
        (np.array([4.0, 1.0, 2.0]) * big_r, np.eye(3)),
        (np.array([-0.5, 0.3, -0.8]) * big_r, _random_rotation()),
    ]:
        xs, rs = _closed_loop(law, x0, r0, t_end, 800)
        vs = np.array([lyapunov_3d(x, rot, **kw) for x, rot in zip(xs, rs, strict=True)])
        assert np.max(np.diff(vs)) <= 1e-8 * vs[0]
        assert vs[-1] < vs[0]


@pytest.mark.parametrize("eps_m", [3.0, 1.0])
def test_figures_2_and_3_converge_to_c1(eps_m: float) -> None:
    """From (50, 20, 20), level, for 200 time units: circle altitude, level, near the circle."""
    law = dict(PAPER, eps_m=eps_m)
    xs, rs = _closed_loop(law, np.array([50.0, 20.0, 20.0]), np.eye(3), 200.0, 401)
    x, rot = xs[-1], rs[-1]
    assert abs(x[2]) < 0.01 * 2.0
    assert rot[2, 2] > 1 - 1e-6  # level: body z is world up
    assert abs(math.hypot(x[0], x[1]) - 2.0) < 0.2 * 2.0
    v0 = lyapunov_3d(xs[0], rs[0], radius_m=2.0, sigma=1.0)
    assert lyapunov_3d(x, rot, radius_m=2.0, sigma=1.0) < 1e-3 * v0


def _fly(law: dict, x: np.ndarray, rot: np.ndarray, t_end: float, h: float) -> tuple:
    for _ in range(round(t_end / h)):
        x, rot = _step(x, rot, body_rates(x, rot, **law), law["speed_m_s"], h)
    return x, rot


def test_c2_is_invariant_but_unstable() -> None:
    """Theorem 2.6: C2 (inverted) is a limit cycle; a small roll perturbation ends on C1."""
    law = dict(PAPER, eps_m=1.0)
    x0, r0 = _circle_state(0.4, 2.0, 2)
    np.testing.assert_allclose(body_rates(x0, r0, **law), [0.0, 0.0, 0.5], atol=1e-15)
    x, rot = _fly(law, x0, r0, 60.0, 0.05)
    assert rot[2, 2] == pytest.approx(-1.0, abs=1e-12)  # stays inverted
    assert np.linalg.norm(rot.T @ x - [0.0, -2.0, 0.0]) < 1e-9
    perturbed = r0 @ exp_so3([1e-3, 0.0, 0.0])
    x, rot = _fly(law, x0, perturbed, 40.0, 0.05)
    v2_mid = 2 * (1 - rot[2, 2])
    assert v2_mid < 4.0 - 1e-3, "the perturbation must grow away from C2"
    x, rot = _fly(law, x, rot, 300.0, 0.05)
    assert rot[2, 2] > 0.999  # level, upright: on C1
    assert abs(x[2]) < 0.05 * 2.0
    assert abs(math.hypot(x[0], x[1]) - 2.0) < 0.25 * 2.0


@pytest.mark.parametrize("ratio", [1.0, 2.5, 4.0])
def test_converges_to_the_wider_circle(ratio: float) -> None:
    """Issue 2 part 4: with R_c = ratio x r_min the law ends on C1 of radius R_c."""
    law = _law(ratio)
    big_r, ts = law["circle_radius_m"], law["radius_m"] / law["speed_m_s"]
    for x0, w0 in [((3.0, 1.0, 1.0), (0.3, 0.2, 1.0)), ((-0.3, 0.2, -0.5), (-0.4, 0.1, -2.0))]:
        x, rot = _fly(law, np.array(x0) * big_r, exp_so3(w0), 150.0 * ts, 0.1 * ts)
        assert rot[2, 2] > 1 - 1e-6
        assert abs(x[2]) < 1e-3 * big_r
        assert abs(math.hypot(x[0], x[1]) - big_r) < 0.2 * big_r


@pytest.mark.slow
def test_rotations_stay_orthonormal_over_1e5_exponential_map_steps() -> None:
    law = dict(PAPER, eps_m=1.0)
    x, rot = np.array([50.0, 20.0, 20.0]), exp_so3([0.3, -0.2, 1.0])
    h = 0.01
    v = law["speed_m_s"]
    for i in range(100_000):
        if i % 10 == 0:  # the law is re-evaluated every 0.1 s; every step is one exponential map
            w = body_rates(x, rot, **law)
            step, dx = exp_so3(w * h), v * h * left_jacobian_so3(w * h) @ E1
        x, rot = x + rot @ dx, rot @ step
    assert orthonormality_error(rot) < 1e-9
    assert np.linalg.det(rot) == pytest.approx(1.0, abs=1e-9)


def test_speed_and_length_scale_the_law() -> None:
    base = _law(1.5, v=1.0, r=1.0)
    for length, speed in [(80.0, 20.0), (0.01, 3.0)]:
        scaled = dict(
            base,
            radius_m=length,
            speed_m_s=speed,
            rate_limits_rad_s=tuple(u * speed / length for u in base["rate_limits_rad_s"]),
            eps_m=base["eps_m"] * length,
            a_rad_s=base["a_rad_s"] * speed / length,
            circle_radius_m=base["circle_radius_m"] * length,
        )
        for _ in range(30):
            x, rot = RNG.normal(scale=3.0, size=3), _random_rotation()
            np.testing.assert_allclose(
                body_rates(x * length, rot, **scaled),
                body_rates(x, rot, **base) * speed / length,
                rtol=1e-12,
                atol=1e-15,
            )


GOOD = dict(PAPER, eps_m=1.0)
POS = np.array([1.0, 2.0, 3.0])


@pytest.mark.parametrize(
    "name, value",
    [
        ("radius_m", 0.0),
        ("radius_m", math.nan),
        ("speed_m_s", -1.0),
        ("speed_m_s", math.inf),
        ("sigma", 0.0),
        ("eps_m", -1.0),
        ("a_rad_s", 0.5),
        ("a_rad_s", math.nan),
        ("rate_limits_rad_s", (0.1, 0.0, 0.5)),
        ("rate_limits_rad_s", (0.1, -0.1, 0.5)),
        ("rate_limits_rad_s", (0.1, 0.1)),
        ("rate_limits_rad_s", (0.1, math.nan, 0.5)),
        ("rate_limits_rad_s", (0.1, 0.1, 0.4)),  # yaw limit below speed / radius
        ("circle_radius_m", 1.0),
    ],
)
def test_bad_parameters_raise_naming_the_argument(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=name):
        body_rates(POS, np.eye(3), **dict(GOOD, **{name: value}))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "pos",
    [[1.0, 2.0], [1.0, 2.0, 3.0, 4.0], [math.nan, 0, 0], [0, math.inf, 0], [[1, 2, 3]], "xyz"],
)
def test_bad_position_raises(pos: object) -> None:
    with pytest.raises(ValueError, match="pos_m"):
        body_rates(pos, np.eye(3), **GOOD)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "rot",
    [
        np.eye(3) * 1.01,  # not orthonormal
        DELTA1 @ np.diag([1.0, 1.0, -1.0]),  # a reflection: det -1
        np.eye(2),
        np.full((3, 3), math.nan),
        [[1, 0, 0], [0, 1, 0]],
    ],
)
def test_bad_rotation_raises(rot: object) -> None:
    with pytest.raises(ValueError, match="R"):
        body_rates(POS, rot, **GOOD)  # type: ignore[arg-type]


def test_float32_quaternion_attitudes_are_accepted() -> None:
    rot = _random_rotation().astype(np.float32).astype(np.float64)
    assert orthonormality_error(rot) > 1e-9
    assert np.all(np.isfinite(body_rates(POS, rot, **GOOD)))
