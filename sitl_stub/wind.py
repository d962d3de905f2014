"""Wind: steady plus horizontal Ornstein-Uhlenbeck gusts, deterministic for a seed.

Gusts are first-order Gauss-Markov per horizontal axis (a Dryden-like longitudinal spectrum
with correlation time gust_tau_s), sampled exactly on a fixed grid and interpolated linearly, so
the value at a time does not depend on when or how often it is asked for.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sitl_stub.scenario import WindSpec

FloatArray = NDArray[np.float64]


class OUProcess:
    """Stationary Ornstein-Uhlenbeck process(es) on a grid, extended lazily.

    x_{k+1} = mean + (x_k - mean) rho + std sqrt(1 - rho^2) xi_k, rho = exp(-dt / tau): the
    exact transition, so the grid spacing changes nothing but the interpolation.
    """

    def __init__(
        self,
        mean: FloatArray,
        std: float,
        tau_s: float,
        rng: np.random.Generator,
        grid_dt_s: float | None = None,
    ) -> None:
        if not (math.isfinite(std) and std >= 0.0):
            raise ValueError(f"std must be finite and >= 0, got {std!r}")
        if not (math.isfinite(tau_s) and tau_s > 0.0):
            raise ValueError(f"tau_s must be finite and > 0, got {tau_s!r}")
        self.mean = np.atleast_1d(np.asarray(mean, dtype=float))
        self.std = std
        self.tau_s = tau_s
        self.dt_s = grid_dt_s if grid_dt_s is not None else min(0.1, tau_s / 20.0)
        self._rho = math.exp(-self.dt_s / tau_s)
        self._rng = rng
        self._chunk = 1024
        first = self.mean + std * rng.standard_normal(self.mean.shape)
        self._buf = np.empty((self._chunk, self.mean.size))
        self._buf[0] = first
        self._n = 1

    def _extend(self, n_needed: int) -> None:
        gain = self.std * math.sqrt(1.0 - self._rho**2)
        while self._n < n_needed:
            if self._n + self._chunk > self._buf.shape[0]:
                grown = np.empty((2 * self._buf.shape[0] + self._chunk, self.mean.size))
                grown[: self._n] = self._buf[: self._n]
                self._buf = grown
            noise = self._rng.standard_normal((self._chunk, self.mean.size)) * gain
            out = self._buf[self._n : self._n + self._chunk]
            x = self._buf[self._n - 1] - self.mean
            for i in range(self._chunk):
                x = x * self._rho + noise[i]
                out[i] = x
            out += self.mean
            self._n += self._chunk

    def grid_values(self, n: int) -> FloatArray:
        """The first ``n`` grid samples, shape (n, dim)."""
        self._extend(n)
        return self._buf[:n]

    def value(self, t_s: float) -> FloatArray:
        """Linear interpolation of the grid at ``t_s`` >= 0."""
        if not (math.isfinite(t_s) and t_s >= 0.0):
            raise ValueError(f"t_s must be finite and >= 0, got {t_s!r}")
        k = int(t_s // self.dt_s)
        frac = t_s / self.dt_s - k
        self._extend(k + 2)
        out: FloatArray = (1.0 - frac) * self._buf[k] + frac * self._buf[k + 1]
        return out


class Wind:
    """Steady wind + gusts; ``sample(t_s)`` is the ENU air velocity (m/s), vertical 0."""

    def __init__(self, spec: WindSpec, rng: np.random.Generator) -> None:
        self.spec = spec
        self._steady = np.array([spec.east_m_s, spec.north_m_s, 0.0])
        self._gusts: OUProcess | None = None
        if spec.gust_std_m_s > 0.0:
            self._gusts = OUProcess(np.zeros(2), spec.gust_std_m_s, spec.gust_tau_s, rng)

    def sample(self, t_s: float) -> FloatArray:
        if not (math.isfinite(t_s) and t_s >= 0.0):
            raise ValueError(f"t_s must be finite and >= 0, got {t_s!r}")
        if self._gusts is None:
            return self._steady.copy()
        g = self._gusts.value(t_s)
        return self._steady + np.array([g[0], g[1], 0.0])
