"""``TargetEstimator``: where the target will be at t + t* (paper §4.2 STEP 2, eq. 4.1).

It wraps one track (``target.model``: the IMM's ``ImmTrack`` by default, the Dubins EKF
``Track``, or a one-model ``ImmTrack`` for cv) and guards it against what real links deliver:
non-finite fields, duplicated and out-of-order samples, teleports (chi-square gate on the
innovation; after a sustained run of rejected samples that agree with each other, a reset on
that new track, as ArduPilot's EKF resets to GPS when its innovations stay outside the gate
past its retry time), and source reboots (time jumps backwards: a reset on a sustained run of
agreeing samples on the new time base, never on one). The newest time is that of the newest
sample used, so a refused sample (non-finite, gated, late) never moves it. Every refused sample
is counted by reason.

The EKF's forecasts run the paper's model over the whole horizon (one exact arc, covariance
F P F^T + Q(h)), with three guards found necessary on the benchmark
(``bench/bench_estimator.py``): turn and climb rates within noise of zero are shrunk (their
squared bias joins the variance), a target whose heading is unobservable is forecast standing
still with the constant-velocity filter's covariance, and Q is widened while the innovations
say a manoeuvre is under way.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion import validation
from companion.estimation import chi2, imm_forecast
from companion.estimation import dubins_model as dm
from companion.estimation.imm_models import DEFAULT_MODELS, ImmModel
from companion.estimation.imm_track import ImmTrack
from companion.estimation.prediction import TargetPrediction, shrink
from companion.estimation.track import Track, Tuning

Array = NDArray[np.float64]

PREDICT_BACK_S = 1.0

REJECTION_REASONS = (
    "non_finite",
    "duplicate",
    "out_of_order",
    "gate",
    "backwards_candidate",
    "reset_backwards",
    "reset_glitch",
)

TARGET_MODELS = ("imm", "ekf", "cv")
# The ``cv`` choice: one constant-velocity model, its acceleration PSD the one that predicts
# best over bench_estimator's paths at 10 s (a grid search, as the EKF's defaults were tuned).
CV_ONLY = (ImmModel("cv", "cv", q_accel_m2_s3=2.0, p_stay=1.0),)


class TargetEstimator:
    """The target's track and forecasts: ``model`` imm (``imm_track``, issue 12 §1), ekf (the
    EKF on the extended Dubins model of eq. 4.1, state (z1, z2, z3, theta, u1, u2, u3)) or cv
    (one constant-velocity model); the guards below are the same for all three.

    Parameters (SI units)
    ---------------------
    model : imm, ekf or cv (``TARGET_MODELS``).
    pos_std_m, alt_std_m : horizontal / vertical position noise of a sample (alt defaults to pos).
    vel_std_m_s, climb_std_m_s : horizontal / vertical velocity noise when velocity is sent.
    q_speed_m2_s3, q_climb_m2_s3, q_turn_rad2_s3 : PSDs of the u1, u2, u3 random walks (the
        EKF's; q_climb is also the imm and cv vertical filter's)
        (``dubins_model`` docstring).
    turn_hold_s : forecasts hold the estimated turn rate this long, then go straight (None: the
        paper's model, the turn is held for the whole horizon). Covariances always follow the
        paper's model, so the turn-rate uncertainty keeps growing the predicted covariance.
    turn_shrink_sigma, climb_shrink_sigma : forecasts shrink a rate w of standard deviation s
        to w (1 - k^2 s^2 / w^2)+ with k the given value (0: off): zero within k sigmas.
    q_adapt_max, q_adapt_tau_s : adaptive process noise: Q is scaled by (mean NIS / dof)^2 over
        about q_adapt_tau_s, clipped to [1, q_adapt_max] (1: off).
    speed_stop_m_s : below this speed the heading is treated as unobservable.
    gate_prob : chi-square gate probability: a sample is used if the Dubins EKF or the
        constant-velocity filter run beside it (``cv_seed``) passes it at this probability.
    glitch_reset_s, glitch_reset_samples : after rejected samples that agree with each other for
        at least this long and this many, reset on them.
    backwards_reset_s : a sample older than the newest used one by up to this is counted
        ``out_of_order`` (a reordered packet), by more ``backwards_candidate`` (a source reboot,
        or a replay). Either kind, like a gate-rejected one, only grows a candidate track: a
        reset needs the glitch rule's run (``reset_backwards`` when the run began behind).
    """

    def __init__(
        self,
        pos_std_m: float = 3.0,
        *,
        model: str = "imm",
        alt_std_m: float | None = None,
        vel_std_m_s: float = 0.5,
        climb_std_m_s: float | None = None,
        q_speed_m2_s3: float = 0.3,
        q_climb_m2_s3: float = 0.02,
        q_turn_rad2_s3: float = 3e-4,
        init_speed_std_m_s: float = 30.0,
        init_turn_std_rad_s: float = 0.1,
        turn_rate_max_rad_s: float = 1.0,
        turn_std_max_rad_s: float = 0.5,
        speed_max_m_s: float = 100.0,
        speed_stop_m_s: float = 0.5,
        zero_turn_std_rad_s: float = 0.01,
        turn_hold_s: float | None = None,
        turn_shrink_sigma: float = 1.0,
        climb_shrink_sigma: float = 2.0,
        q_adapt_max: float = 30.0,
        q_adapt_tau_s: float = 1.0,
        gate_prob: float = 0.9999,
        glitch_reset_s: float = 3.0,
        glitch_reset_samples: int = 5,
        backwards_reset_s: float = 5.0,
    ) -> None:
        pos = validation.positive("pos_std_m", pos_std_m)
        alt = pos if alt_std_m is None else validation.positive("alt_std_m", alt_std_m)
        vel = validation.positive("vel_std_m_s", vel_std_m_s)
        climb = (
            vel if climb_std_m_s is None else validation.positive("climb_std_m_s", climb_std_m_s)
        )
        prob = validation.finite("gate_prob", gate_prob)
        if not 0.5 < prob < 1.0:
            raise ValueError(f"gate_prob must be in (0.5, 1), got {gate_prob!r}")
        if turn_hold_s is not None:
            validation.positive("turn_hold_s", turn_hold_s)
        if int(glitch_reset_samples) != glitch_reset_samples or glitch_reset_samples < 2:
            raise ValueError(
                f"glitch_reset_samples must be an integer >= 2, got {glitch_reset_samples!r}"
            )
        if model not in TARGET_MODELS:
            raise ValueError(f"model must be one of {', '.join(TARGET_MODELS)}, got {model!r}")
        self.model = model
        self._tun = Tuning(
            pos_var_m2=pos**2,
            alt_var_m2=alt**2,
            vel_var_m2_s2=vel**2,
            climb_var_m2_s2=climb**2,
            q_speed=validation.positive("q_speed_m2_s3", q_speed_m2_s3),
            q_climb=validation.positive("q_climb_m2_s3", q_climb_m2_s3),
            q_turn=validation.positive("q_turn_rad2_s3", q_turn_rad2_s3),
            init_speed_std_m_s=validation.positive("init_speed_std_m_s", init_speed_std_m_s),
            init_turn_std_rad_s=validation.positive("init_turn_std_rad_s", init_turn_std_rad_s),
            turn_rate_max_rad_s=validation.positive("turn_rate_max_rad_s", turn_rate_max_rad_s),
            speed_max_m_s=validation.positive("speed_max_m_s", speed_max_m_s),
            turn_std_max_rad_s=validation.positive("turn_std_max_rad_s", turn_std_max_rad_s),
            speed_stop_m_s=validation.positive("speed_stop_m_s", speed_stop_m_s),
            zero_turn_std_rad_s=validation.positive("zero_turn_std_rad_s", zero_turn_std_rad_s),
            gate_chi2_pos=chi2.ppf(prob, 3),
            gate_chi2_pos_vel=chi2.ppf(prob, 6),
            turn_hold_s=turn_hold_s,
            turn_shrink_sigma=_non_negative("turn_shrink_sigma", turn_shrink_sigma),
            climb_shrink_sigma=_non_negative("climb_shrink_sigma", climb_shrink_sigma),
            q_adapt_max=_at_least_one("q_adapt_max", q_adapt_max),
            q_adapt_tau_s=validation.positive("q_adapt_tau_s", q_adapt_tau_s),
        )
        self._glitch_reset_s = validation.positive("glitch_reset_s", glitch_reset_s)
        self._glitch_reset_samples = int(glitch_reset_samples)
        self._backwards_reset_s = validation.positive("backwards_reset_s", backwards_reset_s)
        self._counts = dict.fromkeys(REJECTION_REASONS, 0)
        self.rejections: Mapping[str, int] = MappingProxyType(self._counts)
        self._track: Track | ImmTrack | None = None
        self._candidate: Track | ImmTrack | None = None

    def _new_track(self, t_s: float, pos: Array, vel: Array | None) -> Track | ImmTrack:
        if self.model == "ekf":
            return Track(self._tun, t_s, pos, vel)
        models = DEFAULT_MODELS if self.model == "imm" else CV_ONLY
        return ImmTrack(self._tun, models, t_s, pos, vel, drift=self.model == "imm")

    # -- state -----------------------------------------------------------------------------

    @property
    def initialised(self) -> bool:
        return self._track is not None

    @property
    def last_update_t_s(self) -> float | None:
        """Time of the newest sample the filter used (None before the first)."""
        return None if self._track is None else self._track.t_s

    @property
    def state(self) -> Array:
        """A copy of the EKF state (z1, z2, z3, theta, u1, u2, u3) at ``last_update_t_s``."""
        return np.array(self._ekf_track("state").ekf.x, dtype=np.float64)

    @property
    def covariance(self) -> Array:
        """A copy of the EKF covariance (7, 7) at ``last_update_t_s``."""
        return np.array(self._ekf_track("covariance").ekf.P, dtype=np.float64)

    def _ekf_track(self, what: str) -> Track:
        if not isinstance(self._track, Track):
            if self._track is None:
                raise ValueError(f"{what}: the estimator has no accepted sample yet")
            raise ValueError(f"{what}: only model 'ekf' has the Dubins state, not {self.model!r}")
        return self._track

    @property
    def process_noise_psd(self) -> tuple[float, float, float]:
        """(q_speed m^2/s^3, q_climb m^2/s^3, q_turn rad^2/s^3) of the u1, u2, u3 random walks."""
        return self._tun.q_speed, self._tun.q_climb, self._tun.q_turn

    def reset(self) -> None:
        """Forget the target (rejection counts are kept: they are link statistics)."""
        self._track = None
        self._candidate = None

    # -- update ----------------------------------------------------------------------------

    def update(
        self, t_s: float, pos_enu_m: ArrayLike, vel_enu_m_s: ArrayLike | None = None
    ) -> bool:
        """Fuse one target sample (vehicle time ``t_s``, ENU m, ENU m/s); True if it was used.

        Non-finite values are refused and counted; a wrong shape raises ``ValueError``.
        """
        pos = _as_vec3("pos_enu_m", pos_enu_m)
        vel = None if vel_enu_m_s is None else _as_vec3("vel_enu_m_s", vel_enu_m_s)
        try:
            t = float(t_s)
        except (TypeError, ValueError):
            raise ValueError(f"t_s must be a number, got {t_s!r}") from None
        if not (
            math.isfinite(t)
            and np.all(np.isfinite(pos))
            and (vel is None or np.all(np.isfinite(vel)))
        ):
            self._counts["non_finite"] += 1
            return False
        track = self._track
        if track is None:
            self._track = self._new_track(t, pos, vel)
            return True
        # The newest time is the main track's: a refused sample never moves it, so one forged or
        # late stamp cannot make the genuine stream look out of order.
        if t == track.t_s:
            self._counts["duplicate"] += 1
            return False
        if t > track.t_s:
            if track.try_update(t, pos, vel):
                self._candidate = None  # the current track and time base are alive
                return True
            reason = "gate"
        elif track.t_s - t <= self._backwards_reset_s:
            reason = "out_of_order"
        else:
            reason = "backwards_candidate"
        return self._follow_candidate(t, pos, vel, reason)

    def _follow_candidate(self, t: float, pos: Array, vel: Array | None, reason: str) -> bool:
        """Grow a second track on a refused sample (counted as ``reason`` unless it is adopted).

        One rule for a teleport (samples ahead of the track, gate-rejected) and a source reboot
        (samples behind it): ``glitch_reset_samples`` samples over ``glitch_reset_s`` that agree
        with each other, with no sample the current track accepts in between (ArduPilot's EKF
        resets to GPS only after its innovations stay outside the gate past its retry time).
        """
        cand = self._candidate
        if cand is not None and t <= cand.t_s and cand.t_s - t <= self._backwards_reset_s:
            if t == cand.t_s:
                reason = "duplicate"
            # Reordered within the candidate's own stream: it neither grows nor replaces it.
            self._counts[reason] += 1
            return False
        if cand is None or t < cand.t_s or not cand.try_update(t, pos, vel):
            self._candidate = self._new_track(t, pos, vel)
            self._counts[reason] += 1
            return False
        if cand.n_used >= self._glitch_reset_samples and t - cand.t_first_s >= self._glitch_reset_s:
            backwards = self._track is not None and cand.t_first_s < self._track.t_s
            self._track, self._candidate = cand, None
            self._counts["reset_backwards" if backwards else "reset_glitch"] += 1
            return True
        self._counts[reason] += 1
        return False

    # -- predict ---------------------------------------------------------------------------

    def predict(self, t_s: float) -> TargetPrediction:
        """The target at ``t_s`` (>= ``last_update_t_s``); the filter is not changed.

        Up to ``PREDICT_BACK_S`` before the last update is tolerated (a control step whose clock
        lags the sample's mapped time): the arc is run backwards, with no process noise.
        """
        track = self._track
        if track is None:
            raise ValueError(
                "predict: the estimator has no accepted sample yet (check initialised)"
            )
        t = validation.finite("t_s", t_s)
        if t < track.t_s - PREDICT_BACK_S:
            raise ValueError(f"t_s must be >= last_update_t_s ({track.t_s!r}), got {t_s!r}")
        if isinstance(track, ImmTrack):
            return imm_forecast.forecast(track, t)
        return forecast(track, t)

    def predict_mean(self, t_s: float) -> tuple[Array, Array]:
        """``predict(t_s)``'s (pos_enu_m, vel_enu_m_s) alone, bit for bit: an IMM track (imm,
        and cv as a bank of one) skips the covariance (``imm_forecast.forecast_mean``); the EKF
        (one model, not the default) forecasts in full rather than keep a second path."""
        track = self._track
        if isinstance(track, ImmTrack):
            t = validation.finite("t_s", t_s)
            if t >= track.t_s - PREDICT_BACK_S:
                return imm_forecast.forecast_mean(track, t)
        p = self.predict(t_s)  # every refusal as predict's
        return p.pos_enu_m, p.vel_enu_m_s


def forecast(track: Track, t_s: float) -> TargetPrediction:
    """Forecast of ``track`` at ``t_s``: the Dubins arc (turn held ``turn_hold_s``, then straight).

    While the heading is unobservable the horizontal part comes from the constant-velocity
    filter, whose covariance does not pretend to know the direction of motion.
    """
    tun = track.tun
    h = t_s - track.t_s
    x, p = track.ekf.x, track.ekf.P
    w_est = float(x[dm.IU3])
    # Turn and climb rates within a few sigmas of zero are mostly noise: forecast them shrunk
    # towards straight and level. The shrunk value is biased: its squared bias joins the
    # variance, so the forecast covariance stays a mean-square error about the forecast.
    x, p = x.copy(), p.copy()
    for i, k in ((dm.IU3, tun.turn_shrink_sigma), (dm.IU2, tun.climb_shrink_sigma)):
        shrunk = shrink(float(x[i]), float(p[i, i]), k)
        p[i, i] += (float(x[i]) - shrunk) ** 2
        x[i] = shrunk
    h1 = h if tun.turn_hold_s is None else min(h, tun.turn_hold_s)
    f1 = dm.jacobian(x, h1)
    x1 = dm.propagate(x, h1)
    p1 = f1 @ p @ f1.T + dm.process_noise(x, h1, track.ekf.q)
    if h1 < h:
        xs = x1.copy()
        xs[dm.IU3] = 0.0
        f2 = dm.jacobian(xs, h - h1)
        x1 = dm.propagate(xs, h - h1)
        p1 = f2 @ p1 @ f2.T + dm.process_noise(xs, h - h1, track.ekf.q)
    th, v = float(x1[dm.ITH]), float(x1[dm.IU1])
    c, s = math.cos(th), math.sin(th)
    jv = np.zeros((3, dm.STATE_DIM))
    jv[0, dm.ITH], jv[0, dm.IU1] = -v * s, c
    jv[1, dm.ITH], jv[1, dm.IU1] = v * c, s
    jv[2, dm.IU2] = 1.0
    pos = x1[:3].copy()
    vel = np.array([v * c, v * s, x1[dm.IU2]])
    pos_cov = p1[:3, :3].copy()
    # Second-order term the linearisation misses: a heading spread sigma^2 shortens the path
    # along its chord by about |d| delta^2 / 6 (delta growing linearly along it), which is left
    # out of the mean (the road may well be straight) but joins the mean-square error:
    # |d|^2 sigma^4 / 12, at most |d|^2.
    chord = pos[:2] - x[:2]
    d2 = float(chord @ chord)
    if d2 > 0.0:
        var_th = float(p1[dm.ITH, dm.ITH])
        u = chord / math.sqrt(d2)
        pos_cov[:2, :2] += min(d2 * var_th * var_th / 12.0, d2) * np.outer(u, u)
    vel_cov = jv @ p1 @ jv.T
    if not track.heading_known:
        # The constant-velocity filter does not see the target moving (else the heading would
        # have been seeded): forecast it standing still, with that filter's growing covariance.
        _, _, ccov = track.cv.forecast(t_s - track.cv.t_s)
        cpos, cvel = track.cv.pos, np.zeros(2)
        pos[:2], vel[:2] = cpos, cvel
        pos_cov[:2, :] = 0.0
        pos_cov[:, :2] = 0.0
        pos_cov[0, 0] = pos_cov[1, 1] = ccov[0, 0]
        vel_cov[:2, :] = 0.0
        vel_cov[:, :2] = 0.0
        vel_cov[0, 0] = vel_cov[1, 1] = ccov[1, 1]
    speed = float(np.hypot(vel[0], vel[1]))
    return TargetPrediction(
        t_s=t_s,
        pos_enu_m=pos,
        vel_enu_m_s=vel,
        pos_cov_m2=0.5 * (pos_cov + pos_cov.T),
        vel_cov_m2_s2=0.5 * (vel_cov + vel_cov.T),
        speed_m_s=speed,
        speed_std_m_s=math.sqrt(max(float(p1[dm.IU1, dm.IU1]), 0.0))
        if track.heading_known
        else math.sqrt(float(vel_cov[0, 0])),
        heading_rad=th,
        turn_rate_rad_s=w_est,
        heading_known=track.heading_known,
    )


def _non_negative(name: str, value: float) -> float:
    v = validation.finite(name, value)
    if v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def _at_least_one(name: str, value: float) -> float:
    v = validation.finite(name, value)
    if v < 1.0:
        raise ValueError(f"{name} must be >= 1, got {value!r}")
    return v


def _as_vec3(name: str, value: ArrayLike) -> Array:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 3 numbers (ENU), got {value!r}") from None
    if a.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got shape {a.shape}")
    return a
