"""Our minimal EKF equals filterpy's ExtendedKalmanFilter (imported here only, as the oracle)."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter  # type: ignore[import-untyped]

from companion.estimation import dubins_model as dm
from companion.estimation.track import DubinsEkf, measurement, measurement_jacobian


class FilterpyDubinsEkf(ExtendedKalmanFilter):  # type: ignore[misc]
    """The former ``DubinsEkf``: filterpy's predict with the exact arc of eq. 4.1 for f(x)."""

    def __init__(self, q: tuple[float, float, float]) -> None:
        super().__init__(dim_x=dm.STATE_DIM, dim_z=3)
        self.q = q
        self._dt_s = 0.0

    def predict_x(self, u: object = 0) -> None:
        self.x = dm.propagate(self.x, self._dt_s)

    def predict_dt(self, dt_s: float, q_scale: float) -> None:
        self._dt_s = dt_s
        self.F = dm.jacobian(self.x, dt_s)
        self.Q = dm.process_noise(self.x, dt_s, self.q) * q_scale
        super().predict()


def _spd(rng: np.random.Generator, n: int, scales: np.ndarray) -> np.ndarray:
    a = rng.normal(size=(n, n))
    c = a @ a.T / n + 0.1 * np.eye(n)
    return c * np.outer(scales, scales)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """Largest difference, relative to the largest entry of the reference."""
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def run_both(seed: int, steps: int = 400) -> tuple[float, float]:
    """Max relative difference of x and of P over a random predict/update sequence."""
    rng = np.random.default_rng(seed)
    q = (0.3, 0.02, 3e-4) if seed % 2 else tuple(rng.uniform(1e-4, 1.0, 3))
    ours, ref = DubinsEkf(q), FilterpyDubinsEkf(q)
    x0 = np.array([100.0, -50.0, 30.0, 0.7, 15.0, 0.5, 0.05]) + rng.normal(size=7)
    p0 = _spd(rng, 7, np.array([5.0, 5.0, 3.0, 0.5, 4.0, 1.0, 0.05]))
    ours.x, ours.P = x0.copy(), p0.copy()
    ref.x, ref.P = x0.copy(), p0.copy()
    worst_x = worst_p = 0.0
    for _ in range(steps):
        dt, q_scale = rng.uniform(0.01, 3.0), rng.choice([1.0, rng.uniform(1.0, 30.0)])
        ours.predict_dt(dt, q_scale=q_scale)
        ref.predict_dt(dt, q_scale)
        kind = rng.integers(3)
        if kind == 0:  # position, a full R of random scale
            r = _spd(rng, 3, rng.uniform(0.3, 20.0) * np.ones(3))
            z = ref.x[:3] + rng.multivariate_normal(np.zeros(3), r)
            h = np.eye(3, dm.STATE_DIM)
            ours.update(z, lambda _x, h=h: h, lambda x: x[:3], R=r)
            ref.update(z, lambda _x, h=h: h, lambda x: x[:3], R=r)
        elif kind == 1:  # position and velocity, a diagonal R as the track uses
            sd = np.r_[rng.uniform(0.5, 10.0, 3), rng.uniform(0.1, 3.0, 3)]
            r = np.diag(sd**2)
            z = measurement(ref.x, True) + rng.normal(0.0, sd)
            args = (lambda x: measurement_jacobian(x, True), lambda x: measurement(x, True))
            ours.update(z, *args, R=r)
            ref.update(z, *args, R=r)
        else:  # the one-dimensional pseudo-measurement u3 = 0 of a stopped target
            h1 = np.zeros((1, dm.STATE_DIM))
            h1[0, dm.IU3] = 1.0
            r1 = np.array([[rng.uniform(1e-5, 1e-2)]])
            z1 = np.zeros(1)
            ours.update(z1, lambda _x, h1=h1: h1, lambda x: x[dm.IU3 : dm.IU3 + 1], R=r1)
            ref.update(z1, lambda _x, h1=h1: h1, lambda x: x[dm.IU3 : dm.IU3 + 1], R=r1)
        np.testing.assert_allclose(ours.y, ref.y, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(ours.S, ref.S, rtol=1e-9)
        worst_x = max(worst_x, _rel(ours.x, ref.x))
        worst_p = max(worst_p, _rel(ours.P, ref.P))
        # Keep the heading bounded as the track does (the oracle sees the same numbers).
        for f in (ours, ref):
            f.x[dm.ITH] = dm.wrap_angle(float(f.x[dm.ITH]))
    return worst_x, worst_p


@pytest.mark.parametrize("seed", range(6))
def test_our_ekf_equals_filterpys(seed: int) -> None:
    worst_x, worst_p = run_both(seed)
    assert worst_x < 1e-9, worst_x
    assert worst_p < 1e-9, worst_p
