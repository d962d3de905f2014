"""One EKF track on the extended Dubins model (paper §4.2, eq. 4.1).

``DubinsEkf`` is a minimal extended Kalman filter: ``predict_dt`` propagates the state with the
exact arc of eq. 4.1 and the covariance with F P F^T + Q(dt) (F and Q rebuilt at the state before
the step), and ``update`` is the Joseph-form update as filterpy's
``ExtendedKalmanFilter.update`` computes it (filterpy was the base class until importing it,
and scipy with it, cost seconds of start-up; ``tests/estimation/test_track_ekf.py`` keeps
filterpy as the oracle). ``Track`` adds what a real target needs around it: the heading seed
from a constant-velocity filter while the target is (nearly) stationary, bounds on the
unobservable turn rate and heading, and the innovation gate.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from companion.estimation import dubins_model as dm
from companion.estimation.cv_seed import HorizontalCv

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Tuning:
    """Every knob of the estimator, SI units (see ``TargetEstimator`` for the meaning)."""

    pos_var_m2: float
    alt_var_m2: float
    vel_var_m2_s2: float
    climb_var_m2_s2: float
    q_speed: float
    q_climb: float
    q_turn: float
    init_speed_std_m_s: float
    init_turn_std_rad_s: float
    turn_rate_max_rad_s: float
    speed_max_m_s: float
    turn_std_max_rad_s: float
    speed_stop_m_s: float
    zero_turn_std_rad_s: float
    gate_chi2_pos: float
    gate_chi2_pos_vel: float
    turn_hold_s: float | None
    turn_shrink_sigma: float
    climb_shrink_sigma: float
    q_adapt_max: float
    q_adapt_tau_s: float


class DubinsEkf:
    """EKF predicting with the exact flow of eq. 4.1 and Q(dt) from its noise model.

    ``x`` (7,) and ``P`` (7, 7) are the state and covariance; ``F`` and ``Q`` those of the last
    predict; ``y``, ``S`` and ``K`` the residual, innovation covariance and gain of the last
    update (as filterpy names them).
    """

    def __init__(self, q: tuple[float, float, float]) -> None:
        n = dm.STATE_DIM
        self.q = q
        self.x: Array = np.zeros(n)
        self.P: Array = np.eye(n)
        self.F: Array = np.eye(n)
        self.Q: Array = np.eye(n)
        self.y: Array = np.zeros(3)
        self.S: Array = np.zeros((3, 3))
        self.K: Array = np.zeros((n, 3))
        self._I = np.eye(n)

    def predict_dt(self, dt_s: float, q_scale: float = 1.0) -> None:
        """Propagate over ``dt_s``: F, Q built at the current state, x = f(x), P = F P F^T + Q."""
        self.F = dm.jacobian(self.x, dt_s)
        self.Q = dm.process_noise(self.x, dt_s, self.q) * q_scale
        self.x = dm.propagate(self.x, dt_s)
        self.P = self.F @ self.P @ self.F.T + self.Q

    def update(
        self,
        z: Array,
        h_jacobian: Callable[[Array], Array],
        h_x: Callable[[Array], Array],
        R: Array,
    ) -> None:
        """Fuse ``z`` with measurement function ``h_x``, its Jacobian and noise ``R``.

        filterpy's ``ExtendedKalmanFilter.update`` step for step: S = H P H^T + R,
        K = P H^T S^-1, x += K (z - h(x)), and the Joseph form
        P = (I - K H) P (I - K H)^T + K R K^T, which stays symmetric positive semi-definite
        for any gain.
        """
        h = h_jacobian(self.x)
        pht = self.P @ h.T
        self.S = h @ pht + R
        self.K = pht @ np.linalg.inv(self.S)
        self.y = z - h_x(self.x)
        self.x = self.x + self.K @ self.y
        i_kh = self._I - self.K @ h
        self.P = i_kh @ self.P @ i_kh.T + self.K @ R @ self.K.T


def measurement(x: Array, with_vel: bool) -> Array:
    """h(x): ENU position, and ENU velocity (u1 cos theta, u1 sin theta, u2) when measured."""
    if not with_vel:
        return x[:3].copy()
    th, v = x[dm.ITH], x[dm.IU1]
    return np.array([x[0], x[1], x[2], v * math.cos(th), v * math.sin(th), x[dm.IU2]])


def measurement_jacobian(x: Array, with_vel: bool) -> Array:
    """dh/dx for ``measurement``."""
    h = np.zeros((6 if with_vel else 3, dm.STATE_DIM))
    h[0, 0] = h[1, 1] = h[2, 2] = 1.0
    if with_vel:
        th, v = x[dm.ITH], x[dm.IU1]
        c, s = math.cos(th), math.sin(th)
        h[3, dm.ITH], h[3, dm.IU1] = -v * s, c
        h[4, dm.ITH], h[4, dm.IU1] = v * c, s
        h[5, dm.IU2] = 1.0
    return h


_H_POS = np.eye(3, dm.STATE_DIM)


def _h_pos_vel(x: Array) -> Array:
    return measurement(x, True)


def _jac_pos_vel(x: Array) -> Array:
    return measurement_jacobian(x, True)


def bound_variances(p: Array, caps: dict[int, float]) -> Array:
    """Scale rows/columns so that ``p[i, i] <= caps[i]``; D P D keeps P positive definite."""
    d = np.ones(p.shape[0])
    for i, cap in caps.items():
        if p[i, i] > cap:
            d[i] = math.sqrt(cap / p[i, i])
    return p * np.outer(d, d)


class Track:
    """An initialised Dubins EKF plus its constant-velocity heading seed."""

    def __init__(self, tun: Tuning, t_s: float, pos_m: Array, vel_m_s: Array | None) -> None:
        self.tun = tun
        self.ekf = DubinsEkf((tun.q_speed, tun.q_climb, tun.q_turn))
        self.t_s = t_s
        self.n_used = 1
        self.t_first_s = t_s
        self.cv = HorizontalCv(
            t_s,
            pos_m,
            vel_m_s,
            tun.pos_var_m2,
            tun.vel_var_m2_s2,
            tun.init_speed_std_m_s**2,
            tun.q_speed,
        )
        x = np.zeros(dm.STATE_DIM)
        x[:3] = pos_m
        p = np.diag(
            [
                tun.pos_var_m2,
                tun.pos_var_m2,
                tun.alt_var_m2,
                math.pi**2,
                tun.init_speed_std_m_s**2,
                tun.init_speed_std_m_s**2,
                tun.init_turn_std_rad_s**2,
            ]
        )
        self.heading_known = False
        self._r3 = np.diag([tun.pos_var_m2, tun.pos_var_m2, tun.alt_var_m2])
        v, c = tun.vel_var_m2_s2, tun.climb_var_m2_s2
        self._r6 = np.diag([tun.pos_var_m2, tun.pos_var_m2, tun.alt_var_m2, v, v, c])
        self._caps = {
            dm.ITH: math.pi**2,
            dm.IU3: tun.turn_std_max_rad_s**2,
            dm.IU1: tun.init_speed_std_m_s**2,
            dm.IU2: tun.init_speed_std_m_s**2,
        }
        self.nis_avg = 1.0  # running mean of NIS / dof, drives the adaptive Q scale
        self.q_scale = 1.0
        if vel_m_s is not None:
            x[dm.IU2] = vel_m_s[2]
            p[dm.IU2, dm.IU2] = tun.climb_var_m2_s2
        self.ekf.x, self.ekf.P = x, p
        if vel_m_s is not None:
            self._seed_heading(vel_m_s[:2], tun.vel_var_m2_s2)

    # -- one sample ---------------------------------------------------------------------------

    def try_update(self, t_s: float, pos_m: Array, vel_m_s: Array | None) -> bool:
        """Propagate to ``t_s``, gate the sample, and fuse it if it passes; False leaves no trace.

        The EKF's predict is run once (F and Q rebuilt at the current state); a refused
        sample restores the state and covariance from before it.
        """
        with_vel = vel_m_s is not None
        x0, p0 = self.ekf.x.copy(), self.ekf.P.copy()
        self.ekf.predict_dt(t_s - self.t_s, q_scale=self.q_scale)
        z = pos_m if vel_m_s is None else np.concatenate([pos_m, vel_m_s])
        d2 = self._d2_ekf(z, with_vel) if self.heading_known else self._d2_cv(t_s, pos_m, vel_m_s)
        gate = self.tun.gate_chi2_pos_vel if with_vel else self.tun.gate_chi2_pos
        # Either model may vouch for a sample: a manoeuvre the Dubins prior does not expect yet
        # (a start right after a heading seed) is still inside the constant-velocity gate.
        if d2 > gate and (not self.heading_known or self._d2_cv(t_s, pos_m, vel_m_s) > gate):
            self.ekf.x, self.ekf.P = x0, p0
            return False
        self._note_innovation(t_s - self.t_s, d2, 6 if with_vel else 3)
        if with_vel:
            self.ekf.update(z, _jac_pos_vel, _h_pos_vel, R=self._r6)
        else:
            self.ekf.update(z, lambda _x: _H_POS, lambda x: x[:3], R=self._r3)
        self.cv.update(t_s, pos_m, vel_m_s, self.tun.pos_var_m2, self.tun.vel_var_m2_s2)
        self.t_s = t_s
        self.n_used += 1
        self._regularise()
        return True

    def _d2_ekf(self, z: Array, with_vel: bool) -> float:
        """Squared Mahalanobis distance of ``z`` against the EKF's (propagated) prior."""
        x, p = self.ekf.x, self.ekf.P
        if not with_vel:  # H = [I 0]
            y = z - x[:3]
            return _mahalanobis2(y, p[:3, :3] + self._r3)
        h = measurement_jacobian(x, True)
        y = z - measurement(x, True)
        return _mahalanobis2(y, h @ p @ h.T + self._r6)

    def _d2_cv(self, t_s: float, pos_m: Array, vel_m_s: Array | None) -> float:
        """The same distance judged by the constant-velocity filter (vertical: the EKF's).

        While the heading is unknown this is the gate: the Dubins linearisation at u1 ~ 0
        cannot see a start in a new direction.
        """
        x, p, t = self.ekf.x, self.ekf.P, self.tun
        d2 = self.cv.innovation_d2(t_s, pos_m, vel_m_s, t.pos_var_m2, t.vel_var_m2_s2)
        if vel_m_s is None:
            return d2 + float((pos_m[2] - x[dm.IZ3]) ** 2 / (p[dm.IZ3, dm.IZ3] + t.alt_var_m2))
        idx = [dm.IZ3, dm.IU2]
        yv = np.array([pos_m[2] - x[dm.IZ3], vel_m_s[2] - x[dm.IU2]])
        sv = p[np.ix_(idx, idx)] + np.diag([t.alt_var_m2, t.climb_var_m2_s2])
        return d2 + _mahalanobis2(yv, sv)

    def _note_innovation(self, dt_s: float, d2: float, dof: int) -> None:
        """Adaptive process noise: Q scaled by (recent mean NIS / dof)^2, clipped to [1, max].

        A model-consistent target gives NIS / dof ~ 1 (no change); a manoeuvre the random
        walks do not cover shows as a run of large innovations and widens Q until it is
        absorbed. Squared, so that a manoeuvre is caught within a second or two.
        """
        t = self.tun
        if t.q_adapt_max <= 1.0:
            return
        a = 1.0 - math.exp(-max(dt_s, 0.0) / t.q_adapt_tau_s)
        self.nis_avg += a * (min(d2 / dof, 10.0) - self.nis_avg)
        self.q_scale = min(max(self.nis_avg, 1.0) ** 2, t.q_adapt_max)

    def _regularise(self) -> None:
        """Keep the state physical and the unobservable parts bounded (u1 ~ 0: no heading)."""
        t = self.tun
        x = self.ekf.x
        if self.heading_known and x[dm.IU1] < -t.speed_stop_m_s:
            # Moving backwards along theta is the same motion as forwards along theta + pi.
            x[dm.ITH] += math.pi
            x[dm.IU1] = -x[dm.IU1]
            j = np.ones(dm.STATE_DIM)
            j[dm.IU1] = -1.0
            self.ekf.P = self.ekf.P * np.outer(j, j)
        if abs(x[dm.IU1]) < t.speed_stop_m_s:
            self.heading_known = False
        if not self.heading_known:
            cv_speed = self.cv.speed_m_s
            cv_std = math.sqrt(self.cv.vel_var_m2_s2)
            if cv_speed > max(2.0 * t.speed_stop_m_s, 3.0 * cv_std):
                self._seed_heading(self.cv.vel, self.cv.vel_var_m2_s2)
            else:
                # Pseudo-measurement u3 = 0: a stopped target does not spin its heading.
                h = np.zeros((1, dm.STATE_DIM))
                h[0, dm.IU3] = 1.0
                self.ekf.update(
                    np.zeros(1),
                    lambda _x: h,
                    lambda xx: xx[dm.IU3 : dm.IU3 + 1],
                    R=np.array([[t.zero_turn_std_rad_s**2]]),
                )
        x = self.ekf.x
        x[dm.ITH] = dm.wrap_angle(float(x[dm.ITH]))
        x[dm.IU3] = min(max(x[dm.IU3], -t.turn_rate_max_rad_s), t.turn_rate_max_rad_s)
        x[dm.IU1] = min(x[dm.IU1], t.speed_max_m_s)
        p = self.ekf.P
        caps = self._caps
        if any(p[i, i] > cap for i, cap in caps.items()):
            p = bound_variances(p, caps)
        self.ekf.P = 0.5 * (p + p.T)

    def _seed_heading(self, vel_h_m_s: Array, vel_var_m2_s2: float) -> None:
        """Set (theta, u1, u3) from a horizontal velocity (polar transform of its covariance)."""
        t = self.tun
        speed = float(np.hypot(vel_h_m_s[0], vel_h_m_s[1]))
        if speed < t.speed_stop_m_s:
            return
        x, p = self.ekf.x, self.ekf.P
        x[dm.ITH] = math.atan2(vel_h_m_s[1], vel_h_m_s[0])
        x[dm.IU1] = speed
        x[dm.IU3] = 0.0
        for i in (dm.ITH, dm.IU1, dm.IU3):
            p[i, :] = 0.0
            p[:, i] = 0.0
        p[dm.ITH, dm.ITH] = min(vel_var_m2_s2 / speed**2, math.pi**2)
        p[dm.IU1, dm.IU1] = vel_var_m2_s2
        p[dm.IU3, dm.IU3] = t.init_turn_std_rad_s**2
        self.heading_known = True


def _mahalanobis2(y: Array, s: Array) -> float:
    """y^T S^-1 y; inf (the sample is gated out) when S is singular or the result not finite:
    a finite but absurd sample (3.4e38 m/s, found by fuzzing) must be refused, not raise."""
    try:
        d2 = float(y @ np.linalg.solve(s, y))
    except np.linalg.LinAlgError:
        return math.inf
    return d2 if math.isfinite(d2) else math.inf
