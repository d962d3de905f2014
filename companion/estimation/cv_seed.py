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

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


class HorizontalCv:
    """East/North constant-velocity filter in scalars (this runs on every sample).

    ``pos``/``vel`` are the (2,) East/North estimates; ``cov`` is the per-axis 2x2 covariance
    of (position, velocity), the same for both axes.
    """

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
        self._pe, self._pn = float(pos_m[0]), float(pos_m[1])
        self._ve, self._vn = (0.0, 0.0)
        if vel_m_s is not None:
            self._ve, self._vn = float(vel_m_s[0]), float(vel_m_s[1])
        self._p00, self._p01 = pos_var_m2, 0.0
        self._p11 = init_vel_var_m2_s2 if vel_m_s is None else vel_var_m2_s2

    def _prior(self, dt_s: float) -> tuple[float, float, float, float, float, float, float]:
        """(pe, pn, ve, vn, p00, p01, p11) propagated by ``dt_s``: F P F^T + Q per axis."""
        d, q = dt_s, self.q
        p00 = self._p00 + 2 * d * self._p01 + d * d * self._p11 + q * abs(d) ** 3 / 3.0
        p01 = self._p01 + d * self._p11 + q * d * abs(d) / 2.0
        p11 = self._p11 + q * abs(d)
        return self._pe + d * self._ve, self._pn + d * self._vn, self._ve, self._vn, p00, p01, p11

    @property
    def pos(self) -> Array:
        return np.array([self._pe, self._pn])

    @property
    def vel(self) -> Array:
        return np.array([self._ve, self._vn])

    @property
    def cov(self) -> Array:
        return np.array([[self._p00, self._p01], [self._p01, self._p11]])

    def forecast(self, dt_s: float) -> tuple[Array, Array, Array]:
        """(pos (2,), vel (2,), per-axis 2x2 covariance) ``dt_s`` after the last sample."""
        pe, pn, ve, vn, p00, p01, p11 = self._prior(dt_s)
        return np.array([pe, pn]), np.array([ve, vn]), np.array([[p00, p01], [p01, p11]])

    def innovation_d2(
        self,
        t_s: float,
        pos_m: Array,
        vel_m_s: Array | None,
        pos_var_m2: float,
        vel_var_m2_s2: float,
    ) -> float:
        """Squared Mahalanobis distance of a horizontal sample against the prior at ``t_s``."""
        pe, pn, ve, vn, p00, p01, p11 = self._prior(t_s - self.t_s)
        ye, yn = float(pos_m[0]) - pe, float(pos_m[1]) - pn
        if vel_m_s is None:
            return (ye * ye + yn * yn) / (p00 + pos_var_m2)
        s00, s01, s11 = p00 + pos_var_m2, p01, p11 + vel_var_m2_s2
        det = s00 * s11 - s01 * s01
        d2 = 0.0
        for y0, y1 in ((ye, float(vel_m_s[0]) - ve), (yn, float(vel_m_s[1]) - vn)):
            d2 += (s11 * y0 * y0 - 2 * s01 * y0 * y1 + s00 * y1 * y1) / det
        return d2

    def update(
        self,
        t_s: float,
        pos_m: Array,
        vel_m_s: Array | None,
        pos_var_m2: float,
        vel_var_m2_s2: float,
    ) -> None:
        """Predict to ``t_s`` and fuse a position (and velocity) sample; Joseph form per axis."""
        pe, pn, ve, vn, p00, p01, p11 = self._prior(t_s - self.t_s)
        ye, yn = float(pos_m[0]) - pe, float(pos_m[1]) - pn
        if vel_m_s is None:
            s = p00 + pos_var_m2
            k0, k1 = p00 / s, p01 / s
            self._pe, self._pn = pe + k0 * ye, pn + k0 * yn
            self._ve, self._vn = ve + k1 * ye, vn + k1 * yn
            # Joseph form (I - K H) P (I - K H)^T + K R K^T with H = [1, 0].
            a = 1.0 - k0
            self._p00 = a * a * p00 + k0 * k0 * pos_var_m2
            self._p01 = a * (p01 - k1 * p00) + k0 * k1 * pos_var_m2
            self._p11 = p11 - 2 * k1 * p01 + k1 * k1 * p00 + k1 * k1 * pos_var_m2
        else:
            pr = np.array([[p00, p01], [p01, p11]])
            r = np.diag([pos_var_m2, vel_var_m2_s2])
            k = pr @ np.linalg.inv(pr + r)  # H = I
            i_k = np.eye(2) - k
            post = i_k @ pr @ i_k.T + k @ r @ k.T
            y = np.array([[ye, yn], [float(vel_m_s[0]) - ve, float(vel_m_s[1]) - vn]])
            x = np.array([[pe, pn], [ve, vn]]) + k @ y
            self._pe, self._pn, self._ve, self._vn = x[0, 0], x[0, 1], x[1, 0], x[1, 1]
            self._p00, self._p01 = float(post[0, 0]), float(0.5 * (post[0, 1] + post[1, 0]))
            self._p11 = float(post[1, 1])
        self.t_s = t_s

    @property
    def speed_m_s(self) -> float:
        return math.hypot(self._ve, self._vn)

    @property
    def vel_var_m2_s2(self) -> float:
        return self._p11
