"""Theory checks of the extended Dubins model (paper eq. 4.1): flow, Jacobian, process noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg  # type: ignore[import-untyped]

from companion.estimation import dubins_model as dm

STATES = [
    np.array([1.0, -2.0, 3.0, 0.7, 10.0, 0.5, 0.1]),
    np.array([0.0, 0.0, 0.0, -2.9, 15.0, -1.0, 0.0]),  # straight: the u3 -> 0 limit
    np.array([5.0, 5.0, 0.0, 3.1, 8.0, 0.0, -1e-7]),  # almost straight, heading near the wrap
    np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.3]),  # stopped while turning
    np.array([0.0, 0.0, 0.0, -1.2, 12.0, 2.0, -0.8]),  # tight turn
]


def rk4(x: np.ndarray, dt: float, n: int = 2000) -> np.ndarray:
    """Eq. 4.1 integrated numerically with constant controls (an independent method)."""

    def f(y: np.ndarray) -> np.ndarray:
        return np.array([y[4] * math.cos(y[3]), y[4] * math.sin(y[3]), y[5], y[6], 0, 0, 0])

    y = x.astype(float).copy()
    h = dt / n
    for _ in range(n):
        k1 = f(y)
        k2 = f(y + 0.5 * h * k1)
        k3 = f(y + 0.5 * h * k2)
        k4 = f(y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


def angle_diff(a: float, b: float) -> float:
    return math.remainder(a - b, 2 * math.pi)


@pytest.mark.parametrize("a", [0.0, 1e-12, 1e-6, 9.99e-3, 1.001e-2, 0.3, -2.0, 6.0])
def test_arc_functions_match_their_definitions_and_derivatives(a: float) -> None:
    s, c, ds, dc = dm.arc_functions(a)
    if a == 0.0:
        assert (s, c, ds, dc) == (1.0, 0.0, 0.0, 0.5)
        return
    # Definitions in extended precision via mpmath-free identities: compare with a tiny-step FD.
    assert s == pytest.approx(math.sin(a) / a, rel=1e-12, abs=1e-15)
    assert c == pytest.approx((1 - math.cos(a)) / a if abs(a) > 1e-4 else a / 2, rel=1e-8)
    eps = 1e-5
    s_p, c_p, _, _ = dm.arc_functions(a + eps)
    s_m, c_m, _, _ = dm.arc_functions(a - eps)
    assert ds == pytest.approx((s_p - s_m) / (2 * eps), abs=1e-9)
    assert dc == pytest.approx((c_p - c_m) / (2 * eps), abs=1e-9)


def test_arc_functions_are_continuous_across_the_series_switch() -> None:
    below = dm.arc_functions(np.nextafter(1e-2, 0.0))
    above = dm.arc_functions(1e-2)
    assert np.allclose(below, above, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("x", STATES)
@pytest.mark.parametrize("dt", [0.05, 1.0, 20.0])
def test_propagate_is_the_exact_flow_of_eq_4_1(x: np.ndarray, dt: float) -> None:
    got = dm.propagate(x, dt)
    ref = rk4(x, dt)
    assert np.allclose(got[[0, 1, 2, 4, 5, 6]], ref[[0, 1, 2, 4, 5, 6]], atol=1e-8)
    assert abs(angle_diff(got[3], ref[3])) < 1e-10
    assert -math.pi < got[3] <= math.pi


@pytest.mark.parametrize("x", STATES)
def test_propagate_has_the_flow_property(x: np.ndarray) -> None:
    once = dm.propagate(x, 7.0)
    twice = dm.propagate(dm.propagate(x, 2.5), 4.5)
    back = dm.propagate(once, -7.0)
    assert np.allclose(once[[0, 1, 2]], twice[[0, 1, 2]], atol=1e-9)
    assert np.allclose(back[[0, 1, 2, 4, 5, 6]], x[[0, 1, 2, 4, 5, 6]], atol=1e-9)
    assert abs(angle_diff(back[3], x[3])) < 1e-12


def test_turn_rate_to_zero_limit_is_smooth_and_straight() -> None:
    base = np.array([0.0, 0.0, 0.0, 0.4, 10.0, 0.0, 0.0])
    straight = dm.propagate(base, 30.0)
    assert np.allclose(straight[:2], 300.0 * np.array([math.cos(0.4), math.sin(0.4)]), atol=1e-12)
    for w in (1e-15, 1e-10, -1e-8, 1e-5):
        x = base.copy()
        x[6] = w
        moved = dm.propagate(x, 30.0)
        # Displacement differs from the straight line by the sagitta, v dt^2 w / 2 to first order.
        assert np.linalg.norm(moved[:2] - straight[:2]) == pytest.approx(
            10.0 * 30.0**2 * abs(w) / 2, rel=1e-3, abs=1e-12
        )


@pytest.mark.parametrize("x", STATES)
@pytest.mark.parametrize("dt", [0.2, 3.0, 40.0])
def test_jacobian_matches_finite_differences(x: np.ndarray, dt: float) -> None:
    f = dm.jacobian(x, dt)
    num = np.zeros((7, 7))
    for j in range(7):
        e = np.zeros(7)
        e[j] = 1e-6 * max(1.0, abs(x[j]))
        hi, lo = dm.propagate(x + e, dt), dm.propagate(x - e, dt)
        d = hi - lo
        d[3] = angle_diff(hi[3], lo[3])
        num[:, j] = d / (2 * e[j])
    scale = np.maximum(1.0, np.abs(f))
    assert np.all(np.abs(f - num) / scale < 1e-6)


def riccati_q(x: np.ndarray, dt: float, q: tuple[float, float, float], n: int = 4000) -> np.ndarray:
    """Q(dt) by integrating dP/dt = A(t) P + P A(t)^T + G Qc G^T from P = 0 (RK4 along the arc)."""
    gqg = np.diag([0, 0, 0, 0, q[0], q[1], q[2]]).astype(float)

    def a_of(y: np.ndarray) -> np.ndarray:
        a = np.zeros((7, 7))
        th, v = y[3], y[4]
        a[0, 3], a[0, 4] = -v * math.sin(th), math.cos(th)
        a[1, 3], a[1, 4] = v * math.cos(th), math.sin(th)
        a[2, 5] = 1.0
        a[3, 6] = 1.0
        return a

    def rhs(t: float, p: np.ndarray) -> np.ndarray:
        a = a_of(dm.propagate(x, t))
        return a @ p + p @ a.T + gqg

    p = np.zeros((7, 7))
    h = dt / n
    for i in range(n):
        t = i * h
        k1 = rhs(t, p)
        k2 = rhs(t + h / 2, p + h / 2 * k1)
        k3 = rhs(t + h / 2, p + h / 2 * k2)
        k4 = rhs(t + h, p + h * k3)
        p = p + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return p


@pytest.mark.parametrize(
    ("x", "dt"),
    [(STATES[0], 1.0), (STATES[1], 0.2), (STATES[4], 2.0), (STATES[0], 30.0)],
)
def test_process_noise_solves_the_covariance_ode_of_the_linearised_model(
    x: np.ndarray, dt: float
) -> None:
    q = (0.5, 0.05, 1e-3)
    got = dm.process_noise(x, dt, q)
    ref = riccati_q(x, dt, q, n=400 if dt < 5 else 1500)
    assert np.allclose(got, ref, rtol=1e-5, atol=1e-9 * np.abs(ref).max())


def test_process_noise_on_a_straight_step_equals_van_loan() -> None:
    """At u3 = 0 the linearised model is time-invariant: Van Loan's matrix exponential applies."""
    x = STATES[1]
    dt, q = 1.5, (0.3, 0.1, 2e-3)
    a = np.zeros((7, 7))
    a[0, 3], a[0, 4] = -x[4] * math.sin(x[3]), math.cos(x[3])
    a[1, 3], a[1, 4] = x[4] * math.cos(x[3]), math.sin(x[3])
    a[2, 5] = a[3, 6] = 1.0
    gqg = np.diag([0, 0, 0, 0, *q])
    m = np.zeros((14, 14))
    m[:7, :7], m[:7, 7:], m[7:, 7:] = -a, gqg, a.T
    e = scipy.linalg.expm(m * dt)
    phi = e[7:, 7:].T
    ref = phi @ e[:7, 7:]
    assert np.allclose(dm.jacobian(x, dt), phi, atol=1e-12)
    assert np.allclose(dm.process_noise(x, dt, q), ref, rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("x", STATES)
def test_process_noise_is_symmetric_positive_semidefinite(x: np.ndarray) -> None:
    for dt in (0.0, 0.1, 1.0, 60.0):
        qd = dm.process_noise(x, dt, (0.5, 0.05, 1e-3))
        assert np.array_equal(qd, qd.T)
        assert np.linalg.eigvalsh(qd).min() >= -1e-9 * max(1.0, np.abs(qd).max())
