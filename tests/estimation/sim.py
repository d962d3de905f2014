"""Truth and sample generators for the estimator tests (independent of the estimator's code)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np


def integrate(
    times_s: np.ndarray,
    speed: Callable[[float], float],
    turn_rate: Callable[[float], float],
    climb: Callable[[float], float] = lambda t: 0.0,
    heading0_rad: float = 0.0,
    start_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
    step_s: float = 0.01,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (n, 3), ENU velocities (n, 3), headings (n,) at increasing ``times_s``.

    Midpoint rule with ``step_s`` substeps on the speed / turn-rate / climb profiles.
    """
    pos = np.zeros((len(times_s), 3))
    vel = np.zeros((len(times_s), 3))
    hdg = np.zeros(len(times_s))
    p = np.array(start_m, dtype=float)
    th = heading0_rad
    t = 0.0
    for i, t_end in enumerate(times_s):
        while t < t_end - 1e-12:
            h = min(step_s, t_end - t)
            tm = t + 0.5 * h
            thm = th + 0.5 * h * turn_rate(t)
            v = speed(tm)
            p = p + h * np.array([v * math.cos(thm), v * math.sin(thm), climb(tm)])
            th += h * turn_rate(tm)
            t += h
        pos[i] = p
        v = speed(t)
        vel[i] = (v * math.cos(th), v * math.sin(th), climb(t))
        hdg[i] = th
    return pos, vel, hdg


def arc_position(t_s: float, speed: float, turn: float, heading0: float) -> np.ndarray:
    """Closed-form position on a constant-turn circle starting at the origin."""
    th = heading0 + turn * t_s
    r = speed / turn
    e = r * (math.sin(th) - math.sin(heading0))
    n = r * (math.cos(heading0) - math.cos(th))
    return np.array([e, n, 0.0])


class ConstantVelocityKf:
    """3D constant-velocity Kalman filter (white acceleration PSD ``q``): the baseline."""

    def __init__(self, q: float, pos_std_m: float) -> None:
        self.q, self.r = q, pos_std_m**2
        self.x: np.ndarray | None = None
        self.p = np.zeros((6, 6))
        self.t = 0.0

    def update(self, t: float, z: np.ndarray) -> None:
        if self.x is None:
            self.x = np.concatenate([z, np.zeros(3)])
            self.p = np.diag([self.r] * 3 + [900.0] * 3)
            self.t = t
            return
        dt = t - self.t
        f = np.eye(6)
        f[:3, 3:] = dt * np.eye(3)
        qd = np.zeros((6, 6))
        qd[:3, :3] = dt**3 / 3 * np.eye(3)
        qd[:3, 3:] = qd[3:, :3] = dt**2 / 2 * np.eye(3)
        qd[3:, 3:] = dt * np.eye(3)
        x = f @ self.x
        p = f @ self.p @ f.T + self.q * qd
        k = p[:, :3] @ np.linalg.inv(p[:3, :3] + self.r * np.eye(3))
        self.x = x + k @ (z - x[:3])
        i_kh = np.eye(6)
        i_kh[:, :3] -= k
        self.p = i_kh @ p @ i_kh.T + self.r * k @ k.T
        self.t = t

    def predict(self, t: float) -> np.ndarray:
        assert self.x is not None
        return self.x[:3] + (t - self.t) * self.x[3:]
