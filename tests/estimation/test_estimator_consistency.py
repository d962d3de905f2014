"""Consistency: on targets that move as the filter's own noise model says, NEES ~ chi-square.

Checked for the filtered state, its position, and the position forecast 10 s and 60 s ahead.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.stats  # type: ignore[import-untyped]

from companion.estimation import TargetEstimator

RATE_HZ = 5.0
SUB = 20  # Euler-Maruyama substeps per sample


def model_truth(rng: np.random.Generator, n: int, q: tuple[float, float, float]) -> np.ndarray:
    """(n, 7) states of eq. 4.1 with white-noise controls u1, u2, u3 of PSDs ``q``."""
    dt = 1.0 / RATE_HZ / SUB
    m = (n - 1) * SUB
    u = np.empty((m + 1, 3))
    u[0] = (12.0, 0.0, 0.0)
    u[1:] = u[0] + np.cumsum(rng.normal(0.0, 1.0, (m, 3)) * np.sqrt(np.asarray(q) * dt), axis=0)
    th = rng.uniform(-math.pi, math.pi) + np.concatenate([[0.0], np.cumsum(u[:-1, 2] * dt)])
    step = np.stack([u[:-1, 0] * np.cos(th[:-1]), u[:-1, 0] * np.sin(th[:-1]), u[:-1, 1]], axis=1)
    pos = np.vstack([np.zeros(3), np.cumsum(step * dt, axis=0)])
    return np.column_stack([pos, th, u])[::SUB]


def test_nees_over_runs_is_inside_its_chi_square_interval() -> None:
    runs, n, start = 24, round(40 * RATE_HZ) + 1, round(15 * RATE_HZ)
    q = TargetEstimator().process_noise_psd
    lag, lag60 = round(10 * RATE_HZ), round(60 * RATE_HZ)  # forecasts 10 s and 60 s ahead
    nees_x = np.zeros(n - start)
    nees_p = np.zeros(n - start)
    nees_f = np.zeros(n - start)
    nees_f60 = np.zeros(n - start)
    ests: list[TargetEstimator] = []
    for run in range(runs):
        rng = np.random.default_rng(500 + run)
        truth = model_truth(rng, n + lag60, q)
        est = TargetEstimator(pos_std_m=3.0, model="ekf")
        ests.append(est)
        for k in range(n):
            est.update(k / RATE_HZ, truth[k, :3] + rng.normal(0.0, 3.0, 3))
            if k >= start:
                e = est.state - truth[k]
                e[3] = math.remainder(e[3], 2 * math.pi)
                p = est.covariance
                nees_x[k - start] += e @ np.linalg.solve(p, e) / runs
                nees_p[k - start] += e[:3] @ np.linalg.solve(p[:3, :3], e[:3]) / runs
                f = est.predict(k / RATE_HZ + 10.0)
                ef = f.pos_enu_m - truth[k + lag, :3]
                nees_f[k - start] += ef @ np.linalg.solve(f.pos_cov_m2, ef) / runs
                f = est.predict(k / RATE_HZ + 60.0)
                ef = f.pos_enu_m - truth[k + lag60, :3]
                nees_f60[k - start] += ef @ np.linalg.solve(f.pos_cov_m2, ef) / runs
    # The 99.99 % gate refuses about one honest sample in 10^4.
    assert sum(e.rejections["gate"] for e in ests) <= 3
    # Each sample time's run-average is chi-square(runs * dof) / runs if the filter is honest;
    # averaging over time only narrows it, so the single-time 99 % interval is a safe bound.
    for avg, dof in ((nees_x.mean(), 7), (nees_p.mean(), 3), (nees_f.mean(), 3)):
        lo, hi = (scipy.stats.chi2.ppf(pr, runs * dof) / runs for pr in (0.005, 0.995))
        assert lo < avg < hi, (dof, avg, lo, hi)
    # A minute ahead the heading has spread over radians: the forecast may be cautious, but
    # it must not be overconfident.
    assert nees_f60.mean() < scipy.stats.chi2.ppf(0.995, runs * 3) / runs
    # And most single sample times are inside their own 95 % interval.
    lo, hi = (scipy.stats.chi2.ppf(pr, runs * 7) / runs for pr in (0.025, 0.975))
    assert np.mean((nees_x > lo) & (nees_x < hi)) > 0.8
