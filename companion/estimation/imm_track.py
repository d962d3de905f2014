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

The forecast mixes the models' forecasts with the weights ``forecast_skill`` gives at that
horizon; it never takes the most probable model alone.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from numpy.typing import NDArray

from companion.estimation.forecast_skill import ForecastSkill
from companion.estimation.imm_models import (
    DIM,
    DRIFT_MODEL,
    IAE,
    IAN,
    IE,
    IN,
    IVE,
    IVN,
    IW,
    IWD,
    PINNED_VAR,
    ImmModel,
    keep_mask,
    mean_forecast,
    position_forecasts,
    transition,
    transition_matrix,
)
from companion.estimation.prediction import TargetPrediction, shrink
from companion.estimation.track import Tuning

Array = NDArray[np.float64]

_LOG_2PI = math.log(2.0 * math.pi)
DRIFT_WINDOW_S = 30.0
DRIFT_MIN_S = 5.0
PROBABILITY_FLOOR = 1e-6  # no model is ever ruled out: it must be able to take over
INIT_ACCEL_STD_M_S2 = 2.0
INIT_TURN_ACCEL_STD_RAD_S2 = 0.01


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
        i_kh = np.tile(np.eye(DIM), (len(self.models), 1, 1))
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
        self._mixed_cov = self._probs = self._x_list = None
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
        return True

    def mixed_covariance(self) -> Array:
        """The bank's covariance about its probability-weighted mean (kept until an update)."""
        if self._mixed_cov is None:
            d = self.x - self.mean
            self._mixed_cov = np.asarray(
                np.einsum("j,jab->ab", self.mu, self.p) + np.einsum("j,ja,jb->ab", self.mu, d, d),
                dtype=np.float64,
            )
        return self._mixed_cov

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


def _straight(x: Array, h_s: float) -> tuple[Array, Array, Array]:
    """(mean, F, Q = 0) at constant velocity over ``h_s`` (backwards for h_s < 0)."""
    f = np.eye(DIM)
    f[IE, IVE] = f[IN, IVN] = h_s
    return f @ x, f, np.zeros((DIM, DIM))


def forecast(track: ImmTrack, t_s: float) -> TargetPrediction:
    """The models' forecasts at ``t_s`` mixed with the weights they earned at that horizon.

    Where the horizon has a record (``_forecast_from_record``) the covariance is the record's
    squared error; before it, the mixture's, sum_j |w_j| (P_j + d_j d_j^T) / sum_j |w_j| with
    d_j the model's offset from the mixed mean. Either is floored by eq. 4.1's random walks
    (``_floor_m2``). Behind the track (``PREDICT_BACK_S``) the models run back at their
    velocity, with no process noise.
    """
    h = t_s - track.t_s
    hq = max(h, 0.0)
    probs = track.probabilities()
    wts = track.skill.weights(hq, probs)
    mse = track.skill.expected_mse_m2(hq, probs)
    if mse is not None:
        return _forecast_from_record(track, t_s, h, wts, mse)
    used = np.flatnonzero(np.abs(wts) > 1e-4)
    wu = wts[used] / wts[used].sum()
    m = len(track.models)
    parts = []
    for j in used:
        if j == m:  # the drift forecast: the mixed state moving at the trail's mean velocity
            xd = track.mean
            xd[IVE : IVN + 1] = track.drift_velocity()
            xd[IW:] = 0.0
            parts.append(transition(DRIFT_MODEL, xd, hq) if h >= 0.0 else _straight(xd, h))
        elif h >= 0.0:
            parts.append(transition(track.models[j], track.x[j], h))
        else:
            parts.append(_straight(track.x[j], h))
    xs, fs, qs = zip(*parts, strict=True)
    xa = np.array(xs)
    f = np.array(fs)
    p_used = np.array([track.p[j] if j < m else track.mixed_covariance() for j in used])
    pa = f @ p_used @ f.transpose(0, 2, 1) + np.array(qs)
    xm = wu @ xa
    d = xa - xm
    aw = np.abs(wu) / np.abs(wu).sum()
    pm = np.einsum("j,jab->ab", aw, pa) + np.einsum("j,ja,jb->ab", aw, d, d)
    ph = pm[IE : IN + 1, IE : IN + 1]
    floor = _floor_m2(track, track.mixed_covariance(), float(xm[IVE]), float(xm[IVN]), hq)
    pee, pen, pnn = float(ph[0, 0]), float(ph[0, 1]), float(ph[1, 1])
    lam_min = 0.5 * (pee + pnn) - math.hypot(0.5 * (pee - pnn), pen)
    if lam_min < floor:
        ph += (floor - lam_min) * np.eye(2)
    pee, pen, pnn = float(ph[0, 0]), 0.5 * float(ph[0, 1] + ph[1, 0]), float(ph[1, 1])
    vel = (float(pm[IVE, IVE]), 0.5 * float(pm[IVE, IVN] + pm[IVN, IVE]), float(pm[IVN, IVN]))
    mean = (float(xm[IE]), float(xm[IN]), float(xm[IVE]), float(xm[IVN]))
    return _prediction(track, t_s, mean, (pee, pen, pnn), vel, h)


def _forecast_from_record(
    track: ImmTrack, t_s: float, h_s: float, wts: Array, mse_m2: float
) -> TargetPrediction:
    """The fast path, where the horizon has a record: the models' means alone, mixed, and the
    record's squared error (plus the estimate's own variance) as an isotropic covariance,
    floored as the full path is. The velocity's covariance is the estimate's, grown by the
    floor's walk. Behind the track every model runs back at its velocity."""
    e = n = ve = vn = tot = 0.0
    rows = track.x_list()
    for j, wj in enumerate(wts.tolist()):
        if abs(wj) <= 1e-4:
            continue
        if j == len(track.models):  # the drift forecast
            xd = track.mean
            vde, vdn = (float(v) for v in track.drift_velocity())
            fe, fn, fve, fvn = xd[IE] + h_s * vde, xd[IN] + h_s * vdn, vde, vdn
        elif h_s < 0.0:  # behind the track: back at the model's velocity
            xj = rows[j]
            fe, fn, fve, fvn = xj[IE] + h_s * xj[IVE], xj[IN] + h_s * xj[IVN], xj[IVE], xj[IVN]
        else:
            fe, fn, fve, fvn = mean_forecast(track.models[j], rows[j], h_s)
        e += wj * fe
        n += wj * fn
        ve += wj * fve
        vn += wj * fvn
        tot += wj
    e, n, ve, vn = e / tot, n / tot, ve / tot, vn / tot
    hq = max(h_s, 0.0)
    now = track.mixed_covariance()
    var = 0.5 * (mse_m2 + float(now[IE, IE] + now[IN, IN]))
    var = max(var, _floor_m2(track, now, ve, vn, hq))
    grow = track.tun.q_speed * hq
    pv = (float(now[IVE, IVE]) + grow, float(now[IVE, IVN]), float(now[IVN, IVN]) + grow)
    return _prediction(track, t_s, (e, n, ve, vn), (var, 0.0, var), pv, h_s)


def _floor_m2(track: ImmTrack, now: Array, ve: float, vn: float, h_s: float) -> float:
    """Per-axis variance floor: eq. 4.1's random walks from the estimate (the EKF's q_speed
    along the track, q_turn across it). A record is of a target that was seen; a target unseen
    for long must still be held (target.max_predict_std_m) as soon as with the EKF."""
    tun = track.tun
    v_var = 0.5 * float(now[IVE, IVE] + now[IVN, IVN])
    floor = 0.5 * float(now[IE, IE] + now[IN, IN]) + v_var * h_s * h_s
    return floor + tun.q_speed * h_s**3 / 3.0 + (ve * ve + vn * vn) * tun.q_turn * h_s**5 / 20.0


def _vertical(track: ImmTrack, h_s: float) -> tuple[float, float, float, float]:
    """(up, climb, their variances) ``h_s`` ahead: the vertical filter's forecast, a climb rate
    within noise of zero shrunk towards level flight as the EKF does (``climb_shrink_sigma``),
    its squared bias joining the variance; no process noise backwards."""
    u, c = float(track.z[0]), float(track.z[1])
    puu, puc, pcc = float(track.pz[0, 0]), float(track.pz[0, 1]), float(track.pz[1, 1])
    shrunk = shrink(c, pcc, track.tun.climb_shrink_sigma)
    pcc += (c - shrunk) ** 2
    hq = max(h_s, 0.0)
    q = track.tun.q_climb
    up = u + h_s * shrunk
    var_up = puu + 2.0 * h_s * puc + h_s * h_s * pcc + q * hq**3 / 3.0
    return up, shrunk, var_up, pcc + q * hq


def _prediction(
    track: ImmTrack,
    t_s: float,
    mean: tuple[float, float, float, float],
    pos_h: tuple[float, float, float],
    vel_h: tuple[float, float, float],
    h_s: float,
) -> TargetPrediction:
    """The prediction from the horizontal (e, n, ve, vn), its position and velocity
    covariances (ee, en, nn) and the vertical filter ``h_s`` ahead."""
    e, n, ve, vn = mean
    up, climb, var_up, var_climb = _vertical(track, h_s)
    pee, pen, pnn = pos_h
    vee, ven, vnn = vel_h
    speed = math.hypot(ve, vn)
    if speed > 0.0:
        ue, un = ve / speed, vn / speed
        speed_var = ue * ue * vee + 2.0 * ue * un * ven + un * un * vnn
    else:
        speed_var = vee + vnn
    speed_std = math.sqrt(max(speed_var, 0.0))
    return TargetPrediction(
        t_s=t_s,
        pos_enu_m=np.array([e, n, up]),
        vel_enu_m_s=np.array([ve, vn, climb]),
        pos_cov_m2=np.array([[pee, pen, 0.0], [pen, pnn, 0.0], [0.0, 0.0, var_up]]),
        vel_cov_m2_s2=np.array([[vee, ven, 0.0], [ven, vnn, 0.0], [0.0, 0.0, var_climb]]),
        speed_m_s=speed,
        speed_std_m_s=speed_std,
        heading_rad=math.atan2(vn, ve),
        turn_rate_rad_s=float(track.mu @ track.x[:, IW]),
        heading_known=speed > max(track.tun.speed_stop_m_s, 2.0 * speed_std),
    )
