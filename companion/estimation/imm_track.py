"""``ImmTrack``: an interacting-multiple-model target track, and its forecast (issue 12 §1).

Beyond the paper: §4.2 STEP 2 needs the target t* ahead, and eq. 4.1's one model forecasts a
target that changes what it does (S-curves, stop-and-go, corners) poorly. The bank of
``imm_models`` runs side by side with Blom and Bar-Shalom's interaction: each model starts its
step from the mix of all the models' estimates weighted by P(model i before | model j now), and
the model probabilities follow the samples' likelihoods. The vertical, which every model treats
alike, is one constant-velocity filter beside the bank.

The track offers what ``track.Track`` offers ``TargetEstimator`` (``t_s``, ``t_first_s``,
``n_used``, ``try_update``), so gating, the glitch and reboot resets, the counters and the
hostile-input checks are the estimator's, for every model. A sample is used when the model that
expects it best passes it through the chi-square gate (a manoeuvre the quiet models do not
expect is inside the agile models' gates); a refused sample leaves no trace.

Its forecast is ``imm_forecast``'s.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from companion.estimation.forecast_skill import ForecastSkill
from companion.estimation.imm_models import (
    DIM,
    IAE,
    IAN,
    IDENTITY,
    IE,
    IN,
    IVE,
    IVN,
    IW,
    IWD,
    PINNED_VAR,
    ImmModel,
    keep_mask,
    position_forecasts,
    transition,
    transition_matrix,
)
from companion.estimation.track import Tuning

Array = NDArray[np.float64]

_LOG_2PI = math.log(2.0 * math.pi)
# The drift forecast: the mixed position moving at its mean velocity over the last 30 s (a
# weaving road's direction), once the trail spans 5 s (before, the mixed velocity).
DRIFT_WINDOW_S = 30.0
DRIFT_MIN_S = 5.0
PROBABILITY_FLOOR = 1e-6  # no model is ever ruled out: it must be able to take over
INIT_ACCEL_STD_M_S2 = 2.0
INIT_TURN_ACCEL_STD_RAD_S2 = 0.01


@dataclass(frozen=True, slots=True)
class NowFloats:
    """The mixed estimate's figures every forecast reads (``ImmTrack.now_floats``): the
    horizontal position's and velocity's covariance traces, the velocity's (ee, en, nn), the
    turn rate's variance and mean, the vertical filter's state and covariance."""

    pos_trace_m2: float
    vel_cov_m2_s2: tuple[float, float, float]
    turn_var_rad2_s2: float
    turn_rate_rad_s: float
    up_m: float
    climb_m_s: float
    up_var_m2: float
    up_climb_cov_m2_s: float
    climb_var_m2_s2: float

    @property
    def vel_trace_m2_s2(self) -> float:
        return self.vel_cov_m2_s2[0] + self.vel_cov_m2_s2[2]


class ImmTrack:
    """An initialised IMM bank (horizontal) and a constant-velocity vertical filter."""

    def __init__(
        self,
        tun: Tuning,
        models: tuple[ImmModel, ...],
        t_s: float,
        pos_m: Array,
        vel_m_s: Array | None,
        drift: bool = False,
    ) -> None:
        self.tun = tun
        self.models = models
        self.t_s = t_s
        self.t_first_s = t_s
        self.n_used = 1
        m = len(models)
        self._pt = transition_matrix(models)
        self.mu = np.full(m, 1.0 / m)
        keep = np.array([keep_mask(mod) for mod in models])  # (m, DIM)
        self._keep = keep
        self._keep2 = keep[:, :, None] * keep[:, None, :]
        self._pin_diag = np.array([np.diag(PINNED_VAR * (1.0 - k)) for k in keep])
        x = np.zeros(DIM)
        x[IE], x[IN] = pos_m[0], pos_m[1]
        v0 = tun.init_speed_std_m_s**2
        p = np.diag(
            [
                tun.pos_var_m2,
                tun.pos_var_m2,
                v0,
                v0,
                tun.init_turn_std_rad_s**2,
                INIT_ACCEL_STD_M_S2**2,
                INIT_ACCEL_STD_M_S2**2,
                INIT_TURN_ACCEL_STD_RAD_S2**2,
            ]
        )
        if vel_m_s is not None:
            x[IVE], x[IVN] = vel_m_s[0], vel_m_s[1]
            p[IVE, IVE] = p[IVN, IVN] = tun.vel_var_m2_s2
        self.x = keep * x
        self.p = p * self._keep2 + self._pin_diag
        # Vertical (up, climb rate): white vertical acceleration of PSD q_climb.
        self.z = np.array([pos_m[2], 0.0 if vel_m_s is None else vel_m_s[2]])
        self.pz = np.diag([tun.alt_var_m2, v0 if vel_m_s is None else tun.climb_var_m2_s2])
        self.drift = drift
        self._trail: deque[tuple[float, float, float]] = deque()
        self.skill = ForecastSkill(m + 1 if drift else m)
        self._mixed_cov: Array | None = None  # caches of the state, dropped by an update
        self._probs: Array | None = None
        self._x_list: list[list[float]] | None = None
        self._p_list: list[list[list[float]]] | None = None
        self._now: NowFloats | None = None
        self._r2 = np.diag([tun.pos_var_m2, tun.pos_var_m2])
        self._r4 = np.diag([tun.pos_var_m2, tun.pos_var_m2, tun.vel_var_m2_s2, tun.vel_var_m2_s2])

    @property
    def mean(self) -> Array:
        """The probability-weighted horizontal state."""
        return np.asarray(self.mu @ self.x, dtype=np.float64)

    # -- one sample ----------------------------------------------------------------------------

    def _mixed_priors(self) -> tuple[Array, Array, Array]:
        """(c, x0, p0): the predicted model probabilities and each model's mixed start."""
        c = self.mu @ self._pt
        mix = self._pt * self.mu[:, None] / c[None, :]  # mix[i, j] = P(i before | j now)
        x0 = mix.T @ self.x
        dx = self.x[:, None, :] - x0[None, :, :]  # (i, j, DIM)
        p0 = np.einsum("ij,iab->jab", mix, self.p) + np.einsum("ij,ija,ijb->jab", mix, dx, dx)
        return c, x0, p0

    def _predict_bank(self, x0: Array, p0: Array, dt_s: float) -> tuple[Array, Array]:
        xs, fs, qs = zip(
            *(transition(mod, x0[j], dt_s) for j, mod in enumerate(self.models)), strict=True
        )
        f = np.array(fs)
        p = f @ p0 @ f.transpose(0, 2, 1) + np.array(qs)
        return np.array(xs) * self._keep, p * self._keep2 + self._pin_diag

    def try_update(self, t_s: float, pos_m: Array, vel_m_s: Array | None) -> bool:
        """Mix, predict every model to ``t_s``, gate, and fuse; False leaves no trace."""
        tun = self.tun
        dt = t_s - self.t_s
        if vel_m_s is None:
            nz, r = 2, self._r2
            zh = np.array([pos_m[0], pos_m[1]])
        else:
            nz, r = 4, self._r4
            zh = np.array([pos_m[0], pos_m[1], vel_m_s[0], vel_m_s[1]])
        c, x0, p0 = self._mixed_priors()
        xp, pp = self._predict_bank(x0, p0, dt)
        s = pp[:, :nz, :nz] + r
        y = zh - xp[:, :nz]
        sign, logdet = np.linalg.slogdet(s)
        if np.any(sign <= 0):
            return False
        s_inv = np.linalg.inv(s)
        d2 = np.einsum("ja,jab,jb->j", y, s_inv, y)
        zv, pzv, d2v, sv_inv, yv = self._vertical_prior(dt, pos_m, vel_m_s)
        gate = tun.gate_chi2_pos_vel if vel_m_s is not None else tun.gate_chi2_pos
        d2_best = float(np.min(d2)) + d2v
        if not d2_best <= gate:  # also refuses NaN
            return False
        k = pp[:, :, :nz] @ s_inv  # (m, DIM, nz)
        self.x = (xp + np.einsum("jab,jb->ja", k, y)) * self._keep
        i_kh = np.tile(IDENTITY, (len(self.models), 1, 1))
        i_kh[:, :, :nz] -= k
        pn = i_kh @ pp @ i_kh.transpose(0, 2, 1) + k @ r @ k.transpose(0, 2, 1)
        self.p = 0.5 * (pn + pn.transpose(0, 2, 1)) * self._keep2 + self._pin_diag
        logl = -0.5 * (d2 + logdet + nz * _LOG_2PI)
        mu = c * np.exp(logl - logl.max())
        mu = np.maximum(mu / mu.sum(), PROBABILITY_FLOOR)
        self.mu = mu / mu.sum()
        self._bound()
        kz = pzv[:, : len(yv)] @ sv_inv
        self.z = zv + kz @ yv
        i_kz = np.eye(2)
        i_kz[:, : len(yv)] -= kz
        rz = np.diag([tun.alt_var_m2, tun.climb_var_m2_s2])[: len(yv), : len(yv)]
        self.pz = i_kz @ pzv @ i_kz.T + kz @ rz @ kz.T
        self.t_s = t_s
        self.n_used += 1
        self._mixed_cov = self._probs = self._x_list = self._p_list = self._now = None
        mean = self.mean
        self.skill.score(t_s, mean[:2], mean[IVE : IVN + 1])
        if self.skill.due(t_s):
            hs = self.skill.horizons_s
            fcs = [position_forecasts(mod, self.x[j], hs) for j, mod in enumerate(self.models)]
            if self.drift:
                self._trail.append((t_s, float(mean[IE]), float(mean[IN])))
                while self._trail[0][0] < t_s - DRIFT_WINDOW_S:
                    self._trail.popleft()
                v = self.drift_velocity()
                fcs.append(mean[None, :2] + hs[:, None] * v[None, :])
            self.skill.file(t_s, np.stack(fcs, axis=1), self.probabilities())
        self._prepare_forecasts()
        return True

    def _prepare_forecasts(self) -> None:
        """Make now what every forecast reads until the next sample: the skill's weights for
        the new probabilities (a batched solve), the mixed covariance and its figures
        (``now_floats``), the states (and, with no record yet, the covariances) as floats.
        Else the first control step after a sample made them, 0.17-0.22 ms of its time in a hot
        loop (bench_step_kinds.py). The vehicle sample's path to its setpoint now holds them
        only when the target's datagram is read after the vehicle's in the same wake."""
        probs = self.probabilities()
        self.skill.weights_list(0.0, probs)
        self.mixed_covariance()
        self.now_floats()
        self.x_list()
        if self.skill.expected_mse_m2(0.0, probs) is None:
            self.p_list()

    def mixed_covariance(self) -> Array:
        """The bank's covariance about its probability-weighted mean (kept until an update)."""
        if self._mixed_cov is None:
            d = self.x - self.mean
            self._mixed_cov = np.asarray(
                np.einsum("j,jab->ab", self.mu, self.p) + np.einsum("j,ja,jb->ab", self.mu, d, d),
                dtype=np.float64,
            )
        return self._mixed_cov

    def now_floats(self) -> NowFloats:
        """What every forecast reads of the estimate now, as floats (kept until an update)."""
        if self._now is None:
            c, z, pz = self.mixed_covariance(), self.z, self.pz
            self._now = NowFloats(
                pos_trace_m2=float(c[IE, IE] + c[IN, IN]),
                vel_cov_m2_s2=(float(c[IVE, IVE]), float(c[IVE, IVN]), float(c[IVN, IVN])),
                turn_var_rad2_s2=float(c[IW, IW]),
                turn_rate_rad_s=float(self.mu @ self.x[:, IW]),
                up_m=float(z[0]),
                climb_m_s=float(z[1]),
                up_var_m2=float(pz[0, 0]),
                up_climb_cov_m2_s=float(pz[0, 1]),
                climb_var_m2_s2=float(pz[1, 1]),
            )
        return self._now

    def probabilities(self) -> Array:
        """The model probabilities, and 0 for the drift forecast (the IMM's own forecast)."""
        if self._probs is None:
            self._probs = np.append(self.mu, 0.0) if self.drift else self.mu.copy()
        return self._probs

    def x_list(self) -> list[list[float]]:
        """The models' states as lists (the scalar forecasts read them fastest)."""
        if self._x_list is None:
            self._x_list = self.x.tolist()
        return self._x_list

    def p_list(self) -> list[list[list[float]]]:
        """The models' covariances as lists (a young track's forecast reads them in floats)."""
        if self._p_list is None:
            self._p_list = self.p.tolist()
        return self._p_list

    def drift_velocity(self) -> Array:
        """The mean velocity over the trail (``DRIFT_WINDOW_S``), or the mixed one if short."""
        if self._trail and self._trail[-1][0] - self._trail[0][0] >= DRIFT_MIN_S:
            t1, e1, n1 = self._trail[-1]
            t0, e0, n0 = self._trail[0]
            return np.array([(e1 - e0) / (t1 - t0), (n1 - n0) / (t1 - t0)])
        return np.asarray(self.mean[IVE : IVN + 1], dtype=np.float64)

    def _vertical_prior(
        self, dt: float, pos_m: Array, vel_m_s: Array | None
    ) -> tuple[Array, Array, float, Array, Array]:
        """(prior mean, prior covariance, d2, S^-1, innovation) of the vertical filter."""
        tun = self.tun
        zv, pzv = vertical_forecast(self.z, self.pz, tun.q_climb, dt)
        if vel_m_s is None:
            yv: Array = np.array([pos_m[2] - zv[0]])
            sv = pzv[:1, :1] + tun.alt_var_m2
        else:
            yv = np.array([pos_m[2] - zv[0], vel_m_s[2] - zv[1]])
            sv = pzv + np.diag([tun.alt_var_m2, tun.climb_var_m2_s2])
        sv_inv = np.asarray(np.linalg.inv(sv), dtype=np.float64)  # S >= R: never singular
        d2 = float(yv @ sv_inv @ yv)
        return zv, pzv, d2 if math.isfinite(d2) else math.inf, sv_inv, yv

    def _bound(self) -> None:
        """Rates and speeds within the physical bounds (a glitch must not spin the track)."""
        tun = self.tun
        wmax = tun.turn_rate_max_rad_s
        np.clip(self.x[:, IW], -wmax, wmax, out=self.x[:, IW])
        np.clip(self.x[:, IWD], -wmax, wmax, out=self.x[:, IWD])
        np.clip(self.x[:, IAE : IAN + 1], -20.0, 20.0, out=self.x[:, IAE : IAN + 1])
        speed = np.hypot(self.x[:, IVE], self.x[:, IVN])
        over = speed > tun.speed_max_m_s
        if np.any(over):
            self.x[over, IVE : IVN + 1] *= (tun.speed_max_m_s / speed[over])[:, None]


def vertical_forecast(z: Array, pz: Array, q_climb: float, h_s: float) -> tuple[Array, Array]:
    """The vertical constant-velocity filter ``h_s`` ahead (no process noise backwards)."""
    hq = max(h_s, 0.0)
    f = np.array([[1.0, h_s], [0.0, 1.0]])
    q = q_climb * np.array([[hq**3 / 3.0, hq * hq / 2.0], [hq * hq / 2.0, hq]])
    return f @ z, f @ pz @ f.T + q
