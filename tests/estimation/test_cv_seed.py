"""The scalar constant-velocity helper equals a textbook matrix Kalman filter."""

from __future__ import annotations

import numpy as np
import pytest

from companion.estimation.cv_seed import HorizontalCv


@pytest.mark.parametrize("with_vel", [False, True])
def test_scalar_cv_matches_a_generic_matrix_kalman_filter(with_vel: bool) -> None:
    rng = np.random.default_rng(7)
    q, r_pos, r_vel, v0 = 0.4, 9.0, 0.25, 400.0
    cv = HorizontalCv(0.0, np.array([1.0, 2.0, 0.0]), None, r_pos, r_vel, v0, q)
    # Generic 4-state filter, state (e, n, ve, vn).
    x = np.array([1.0, 2.0, 0.0, 0.0])
    p = np.diag([r_pos, r_pos, v0, v0])
    t = 0.0
    for _ in range(60):
        dt = rng.uniform(0.05, 2.0)
        t += dt
        z_pos = rng.normal(0.0, 50.0, 2)
        z_vel = rng.normal(0.0, 5.0, 2) if with_vel else None
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt
        qd = q * np.kron(np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]]), np.eye(2))
        x, p = f @ x, f @ p @ f.T + qd
        if with_vel:
            h, r, z = np.eye(4), np.diag([r_pos, r_pos, r_vel, r_vel]), np.r_[z_pos, z_vel]
        else:
            h, r, z = np.eye(4)[:2], r_pos * np.eye(2), z_pos
        s = h @ p @ h.T + r
        y = z - h @ x
        d2_ref = y @ np.linalg.solve(s, y)
        k = p @ h.T @ np.linalg.inv(s)
        x = x + k @ y
        p = (np.eye(4) - k @ h) @ p @ (np.eye(4) - k @ h).T + k @ r @ k.T
        pos3, vel3 = np.r_[z_pos, 0.0], None if z_vel is None else np.r_[z_vel, 0.0]
        assert cv.innovation_d2(t, pos3, vel3, r_pos, r_vel) == pytest.approx(d2_ref, rel=1e-9)
        cv.update(t, pos3, vel3, r_pos, r_vel)
        assert np.allclose(cv.pos, x[:2], rtol=1e-9, atol=1e-9)
        assert np.allclose(cv.vel, x[2:], rtol=1e-9, atol=1e-9)
        assert np.allclose(cv.cov, p[np.ix_([0, 2], [0, 2])], rtol=1e-9, atol=1e-9)
        assert np.allclose(cv.cov, p[np.ix_([1, 3], [1, 3])], rtol=1e-9, atol=1e-9)
