"""A horizontal constant-velocity Kalman filter run beside the Dubins EKF.

The paper's state (eq. 4.1) carries speed and heading; at u1 = 0 the heading is unobservable and
the linearised EKF cannot turn its velocity towards a new direction (d position / d theta = 0).
This linear filter has no such singularity: it seeds the EKF's heading and speed when the target
(re)starts moving, and gives the forecasts while the heading is unknown.

Model per axis (East and North, independent and identically measured, so one 2x2 covariance
serves both): white acceleration of PSD ``q`` (m^2/s^3),
i.e. Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def cv_transition(dt_s: float) -> Array:
    """Per-axis constant-velocity transition for (position, velocity)."""
    return np.array([[1.0, dt_s], [0.0, 1.0]])


def cv_noise(dt_s: float, q: float) -> Array:
    """Per-axis discrete white-acceleration noise Q(dt) for PSD ``q`` (m^2/s^3)."""
    d = abs(dt_s)
    return q * np.array([[d**3 / 3.0, d**2 / 2.0], [d**2 / 2.0, d]])


class HorizontalCv:
    """East/North constant-velocity filter; ``pos`` and ``vel`` are (2,), ``cov`` is per axis."""

    def __init__(
        self,
        t_s: float,
        pos_m: Array,
        vel_m_s: Array | None,
        pos_var_m2: float,
        vel_var_m2_s2: float,
        init_vel_var_m2_s2: float,
        q: float,
    ) -> None:
        self.t_s = t_s
        self.q = q
        self.pos = np.array(pos_m[:2], dtype=np.float64)
        self.vel = np.zeros(2) if vel_m_s is None else np.array(vel_m_s[:2], dtype=np.float64)
        v0 = init_vel_var_m2_s2 if vel_m_s is None else vel_var_m2_s2
        self.cov = np.diag([pos_var_m2, v0])

    def forecast(self, dt_s: float) -> tuple[Array, Array, Array]:
        """(pos (2,), vel (2,), per-axis 2x2 covariance) ``dt_s`` after the last sample."""
        f = cv_transition(dt_s)
        return (
            self.pos + dt_s * self.vel,
            self.vel.copy(),
            f @ self.cov @ f.T + cv_noise(dt_s, self.q),
        )

    def update(
        self,
        t_s: float,
        pos_m: Array,
        vel_m_s: Array | None,
        pos_var_m2: float,
        vel_var_m2_s2: float,
    ) -> None:
        """Predict to ``t_s`` and fuse a position (and velocity) sample; Joseph form per axis."""
        pos, vel, cov = self.forecast(t_s - self.t_s)
        if vel_m_s is None:
            # Scalar measurement per axis: the 2x2 Joseph update written out.
            s = cov[0, 0] + pos_var_m2
            k0, k1 = cov[0, 0] / s, cov[1, 0] / s
            y = np.asarray(pos_m[:2], dtype=np.float64) - pos
            self.pos, self.vel = pos + k0 * y, vel + k1 * y
            i_kh = np.array([[1.0 - k0, 0.0], [-k1, 1.0]])
            k = np.array([[k0], [k1]])
            self.cov = i_kh @ cov @ i_kh.T + pos_var_m2 * (k @ k.T)
            self.t_s = t_s
            return
        x = np.stack([pos, vel])  # (2 states, 2 axes)
        r = np.diag([pos_var_m2, vel_var_m2_s2])
        z = np.stack([np.asarray(pos_m[:2]), np.asarray(vel_m_s[:2])]).astype(np.float64)
        k = cov @ np.linalg.inv(cov + r)  # H = I
        x = x + k @ (z - x)
        i_kh = np.eye(2) - k
        self.cov = i_kh @ cov @ i_kh.T + k @ r @ k.T
        self.pos, self.vel = x[0].copy(), x[1].copy()
        self.t_s = t_s

    @property
    def speed_m_s(self) -> float:
        return float(np.hypot(self.vel[0], self.vel[1]))

    @property
    def vel_var_m2_s2(self) -> float:
        return float(self.cov[1, 1])
