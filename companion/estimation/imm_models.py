"""The IMM's motion models on one horizontal state (issue 12 §1; the track is ``imm_track``).

State ``x = (e, n, ve, vn, w, ae, an, wd)``: ENU position (m), velocity (m/s), turn rate
(rad/s), acceleration (m/s^2) and turn acceleration (rad/s^2). Each kind uses part of it and
holds the rest at zero (``PINNED``), so the models can be mixed state for state:

- ``cv``: near-constant velocity, white acceleration of PSD q_accel per axis;
- ``ct``: coordinated turn, the turn rate a random walk (eq. 4.1's model in Cartesian form);
- ``cta``: a turn whose rate ramps (a weaving road), the ramp held at most ``ramp_s``;
- ``stop``: a stopping or stopped target, the velocity decaying as exp(-t / tau);
- ``ca``: near-constant acceleration (braking, pulling away), for at most ``accel_hold_s``
  in a forecast; it brakes to rest, never into reverse.

``transition`` gives a model's mean, Jacobian and process noise over any step, from one filter
step to a whole forecast: the turn-rate random walk then adds |v|^2 q h^5 / 20 across the
track (q h^3 / 3 to the velocity's direction), which keeps a long forecast's covariance honest.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from companion.estimation.dubins_model import arc_functions

Array = NDArray[np.float64]

DIM = 8
IE, IN, IVE, IVN, IW, IAE, IAN, IWD = range(DIM)
ModelKind = Literal["cv", "ct", "cta", "stop", "ca"]
PINNED: dict[str, tuple[int, ...]] = {
    "cv": (IW, IAE, IAN, IWD),
    "ct": (IAE, IAN, IWD),
    "cta": (IAE, IAN),
    "stop": (IW, IAE, IAN, IWD),
    "ca": (IW, IWD),
}
PINNED_VAR = 1e-8  # a pinned state is held at zero this firmly
IDENTITY = np.eye(DIM)  # copied, not rebuilt: np.eye's wrapper is 5x a copy (per transition)
IDENTITY.setflags(write=False)
RAMP_STEP_S = 1.0  # a turn-rate ramp is flown in arcs this long (midpoint rate)


@dataclass(frozen=True)
class ImmModel:
    """One model of the bank (SI units; see the module docstring for the kinds).

    q_accel_m2_s3: white-acceleration PSD per axis (``ca``: white jerk, m^2/s^5; ``stop``:
    unused, its noise is the velocity's spread);
    q_turn_rad2_s3: the turn rate's random walk (``ct``, ``cta``); q_turn_accel_rad2_s5: the
    turn acceleration's (``cta``); ramp_s: how long a ``cta`` forecast ramps its turn rate;
    accel_hold_s: how long a ``ca`` forecast accelerates;
    stop_tau_s, stop_speed_std_m_s: the ``stop`` model's velocity decay time and the speed
    spread it keeps; p_stay: the Markov probability of staying in this model per sample.
    """

    name: str
    kind: ModelKind
    q_accel_m2_s3: float
    p_stay: float
    q_turn_rad2_s3: float = 0.0
    q_turn_accel_rad2_s5: float = 0.0
    ramp_s: float = 5.0
    stop_tau_s: float = 2.0
    stop_speed_std_m_s: float = 0.3
    accel_hold_s: float = 5.0


# Tuned once for all targets on bench_estimator's five path families (seeds 0-7), checked on
# others (seeds 100-119): see docs/benchmarks.md.
DEFAULT_MODELS = (
    ImmModel("cv", "cv", q_accel_m2_s3=0.02, p_stay=0.995),
    ImmModel("turn", "ct", q_accel_m2_s3=0.1, q_turn_rad2_s3=2e-4, p_stay=0.995),
    ImmModel("manoeuvre", "ct", q_accel_m2_s3=1.0, q_turn_rad2_s3=5e-3, p_stay=0.99),
    ImmModel("stopped", "stop", q_accel_m2_s3=0.0, p_stay=0.99),
    ImmModel("agile", "cv", q_accel_m2_s3=5.0, p_stay=0.99),
    ImmModel("accelerating", "ca", q_accel_m2_s3=1.0, p_stay=0.99),
    ImmModel(
        "weaving",
        "cta",
        q_accel_m2_s3=0.1,
        q_turn_rad2_s3=2e-4,
        q_turn_accel_rad2_s5=1e-4,
        p_stay=0.99,
    ),
)

# The forecast at the trail's mean velocity (``imm_track``): its noise is a slow cruise's.
DRIFT_MODEL = ImmModel("drift", "cv", q_accel_m2_s3=0.1, p_stay=1.0)


def transition_matrix(models: tuple[ImmModel, ...]) -> Array:
    """Markov switching per sample: stay with p_stay, else move to any other model alike."""
    m = len(models)
    if m == 1:
        return np.ones((1, 1))
    pt = np.empty((m, m))
    for i, mod in enumerate(models):
        pt[i, :] = (1.0 - mod.p_stay) / (m - 1)
        pt[i, i] = mod.p_stay
    return pt


def keep_mask(model: ImmModel) -> Array:
    """1 for the states the model uses, 0 for the pinned ones."""
    keep = np.ones(DIM)
    keep[list(PINNED[model.kind])] = 0.0
    return keep


def transition(model: ImmModel, x: Array, h_s: float) -> tuple[Array, Array, Array]:
    """(mean, Jacobian F, process noise Q) of ``model`` over ``h_s`` >= 0 from ``x``.

    Pinned states come out as they went in (zero); the caller pins the covariance.
    """
    out = x.copy()
    q = np.zeros((DIM, DIM))
    kind = model.kind
    if kind == "ca":
        return _transition_ca(model, x, h_s)
    pos_var, pos_vel, vel_var = white_accel_noise(model.q_accel_m2_s3, h_s)
    q[IE, IE] = q[IN, IN] = pos_var
    q[IE, IVE] = q[IVE, IE] = q[IN, IVN] = q[IVN, IN] = pos_vel
    q[IVE, IVE] = q[IVN, IVN] = vel_var
    if kind in ("ct", "cta"):
        f = IDENTITY.copy()
        ramp = min(h_s, model.ramp_s) if kind == "cta" else 0.0
        n = math.ceil(ramp / RAMP_STEP_S)
        for _ in range(n):
            f = _arc(out, ramp / n, float(out[IWD])) @ f
        if h_s > ramp:
            f = _arc(out, h_s - ramp, 0.0) @ f
        _turn_noise(q, out, model, h_s, ramp)
        return out, f, q
    f = IDENTITY.copy()
    ve, vn = float(x[IVE]), float(x[IVN])
    if kind == "cv":
        f[IE, IVE] = f[IN, IVN] = h_s
        out[IE] += h_s * ve
        out[IN] += h_s * vn
        return out, f, q
    e, g, pos_var, pos_vel, vel_var = stop_terms(model, h_s)
    f[IE, IVE] = f[IN, IVN] = g
    f[IVE, IVE] = f[IVN, IVN] = e
    out[IE] += g * ve
    out[IN] += g * vn
    out[IVE], out[IVN] = e * ve, e * vn
    q[:] = 0.0
    q[IE, IE] = q[IN, IN] = pos_var
    q[IE, IVE] = q[IVE, IE] = q[IN, IVN] = q[IVN, IN] = pos_vel
    q[IVE, IVE] = q[IVN, IVN] = vel_var
    return out, f, q


def white_accel_noise(q_accel_m2_s3: float, h_s: float) -> tuple[float, float, float]:
    """(position variance, position-velocity covariance, velocity variance) per axis of a
    white acceleration of PSD ``q_accel_m2_s3`` over ``h_s``."""
    qa = q_accel_m2_s3
    return qa * h_s**3 / 3.0, qa * h_s * h_s / 2.0, qa * h_s


def stop_terms(model: ImmModel, h_s: float) -> tuple[float, float, float, float, float]:
    """The ``stop`` model over ``h_s``: (velocity decay e^(-h / tau), position reach
    tau (1 - e^(-h / tau)), and per axis the position variance, position-velocity covariance
    and velocity variance). The velocity is an Ornstein-Uhlenbeck process of time constant tau
    and stationary spread sigma, the position its integral: the pair's exact discrete
    covariance."""
    tau, sig2 = model.stop_tau_s, model.stop_speed_std_m_s**2
    e = math.exp(-h_s / tau)
    g = tau * (1.0 - e)
    pos_var = sig2 * tau * (2.0 * h_s - tau * (3.0 - 4.0 * e + e * e))
    return e, g, pos_var, sig2 * tau * (1.0 - e) ** 2, sig2 * (1.0 - e * e)


def accel_time_s(model: ImmModel, x: Sequence[float] | Array, h_s: float) -> float:
    """How long of ``h_s`` a ``ca`` model's acceleration acts: at most ``accel_hold_s``, and
    braking only until the speed it opposes is gone (the target stops; it does not reverse)."""
    ae, an = float(x[IAE]), float(x[IAN])
    a2 = ae * ae + an * an
    t = min(h_s, model.accel_hold_s)
    if a2 > 0.0:
        along = (ae * float(x[IVE]) + an * float(x[IVN])) / a2  # -time to stop when braking
        if along < 0.0:
            t = min(t, -along)
    return t


def ca_noise(
    model: ImmModel, accel_s: float, cruise_s: float
) -> tuple[float, float, float, float, float, float]:
    """Per axis, the ``ca`` model's noise on (position, velocity, acceleration): (pos var,
    pos-vel, vel var, pos-acc, vel-acc, acc var). G B G^T + the cruise's: B the white jerk's
    (PSD q_accel) over ``accel_s``, G = [[1, cruise, 0], [0, 1, 0], [0, 0, 1]] carrying it
    through the cruise of ``cruise_s``, during which the acceleration's spread q_accel
    accel_hold_s^2 acts as a white acceleration."""
    ta, rest = accel_s, cruise_s
    qj = model.q_accel_m2_s3
    b00, b01, b02 = qj * ta**5 / 20.0, qj * ta**4 / 8.0, qj * ta**3 / 6.0
    b11, b12, b22 = qj * ta**3 / 3.0, qj * ta * ta / 2.0, qj * ta
    c_pp, c_pv, c_vv = white_accel_noise(qj * model.accel_hold_s**2, rest)
    pos_var = b00 + 2.0 * rest * b01 + rest * rest * b11 + c_pp
    return pos_var, b01 + rest * b11 + c_pv, b11 + c_vv, b02 + rest * b12, b12, b22


def _transition_ca(model: ImmModel, x: Array, h_s: float) -> tuple[Array, Array, Array]:
    """``ca``: constant acceleration for ``accel_time_s``, then constant velocity; white jerk of
    PSD q_accel while it accelerates, the matching white acceleration after (``ca_noise``)."""
    ta = accel_time_s(model, x, h_s)
    rest = h_s - ta
    f = IDENTITY.copy()
    out = x.copy()
    reach = 0.5 * ta * ta + ta * rest
    q = np.zeros((DIM, DIM))
    pos_var, pos_vel, vel_var, pos_acc, vel_acc, acc_var = ca_noise(model, ta, rest)
    for ip, iv, ia in ((IE, IVE, IAE), (IN, IVN, IAN)):
        f[ip, iv], f[ip, ia], f[iv, ia] = h_s, reach, ta
        out[ip] += h_s * x[iv] + reach * x[ia]
        out[iv] += ta * x[ia]
        q[ip, ip], q[iv, iv], q[ia, ia] = pos_var, vel_var, acc_var
        q[ip, iv] = q[iv, ip] = pos_vel
        q[ip, ia] = q[ia, ip] = pos_acc
        q[iv, ia] = q[ia, iv] = vel_acc
    return out, f, q


def _turn_noise(q: Array, out: Array, model: ImmModel, h_s: float, ramp_s: float) -> None:
    """Add the turn rate's (and turn acceleration's) random walks to ``q``, across the track."""
    qt = model.q_turn_rad2_s3
    ne, nn = -float(out[IVN]), float(out[IVE])  # (-vn, ve): across the final track
    qp, qv = qt * h_s**5 / 20.0, qt * h_s**3 / 3.0
    q[IE, IE] += qp * ne * ne
    q[IE, IN] += qp * ne * nn
    q[IN, IE] += qp * ne * nn
    q[IN, IN] += qp * nn * nn
    q[IVE, IVE] += qv * ne * ne
    q[IVE, IVN] += qv * ne * nn
    q[IVN, IVE] += qv * ne * nn
    q[IVN, IVN] += qv * nn * nn
    q[IW, IW] = qt * h_s
    if model.kind == "cta":
        qj = model.q_turn_accel_rad2_s5
        q[IW, IW] += qj * ramp_s**3 / 3.0
        q[IW, IWD] = q[IWD, IW] = qj * ramp_s * ramp_s / 2.0
        q[IWD, IWD] = qj * h_s


def _arc(x: Array, d_s: float, turn_accel: float) -> Array:
    """Advance ``x`` in place along the arc of ``d_s`` at its midpoint turn rate (the rate
    ramping by ``turn_accel``); returns the step's Jacobian."""
    ve, vn, w0 = float(x[IVE]), float(x[IVN]), float(x[IW])
    a = (w0 + 0.5 * turn_accel * d_s) * d_s
    s, c, ds, dc = arc_functions(a)
    ca, sa = math.cos(a), math.sin(a)
    f = IDENTITY.copy()
    f[IE, IVE], f[IE, IVN] = d_s * s, -d_s * c
    f[IN, IVE], f[IN, IVN] = d_s * c, d_s * s
    f[IVE, IVE], f[IVE, IVN] = ca, -sa
    f[IVN, IVE], f[IVN, IVN] = sa, ca
    f[IE, IW] = d_s * d_s * (ds * ve - dc * vn)
    f[IN, IW] = d_s * d_s * (dc * ve + ds * vn)
    f[IVE, IW] = d_s * (-sa * ve - ca * vn)
    f[IVN, IW] = d_s * (ca * ve - sa * vn)
    if turn_accel != 0.0:
        f[:IW, IWD] = 0.5 * d_s * f[:IW, IW]
        f[IW, IWD] = d_s
    x[IE] += d_s * (s * ve - c * vn)
    x[IN] += d_s * (c * ve + s * vn)
    x[IVE], x[IVN] = ca * ve - sa * vn, sa * ve + ca * vn
    x[IW] = w0 + turn_accel * d_s
    return f


def _arc_mean(
    e: float, n: float, ve: float, vn: float, w: float, d_s: float
) -> tuple[float, float, float, float]:
    """``_arc``'s mean only: (e, n, ve, vn) after ``d_s`` at turn rate ``w``."""
    s, c, _, _ = arc_functions(w * d_s)
    ca, sa = math.cos(w * d_s), math.sin(w * d_s)
    return (
        e + d_s * (s * ve - c * vn),
        n + d_s * (c * ve + s * vn),
        ca * ve - sa * vn,
        sa * ve + ca * vn,
    )


def mean_forecast(
    model: ImmModel, x: Sequence[float] | Array, h_s: float
) -> tuple[float, float, float, float]:
    """``transition``'s mean (e, n, ve, vn) alone, in scalars (the forecast's fast path; ``x``
    a list is fastest)."""
    e, n, ve, vn, w = x[IE], x[IN], x[IVE], x[IVN], x[IW]
    kind = model.kind
    if kind == "cv" or (kind == "ct" and w == 0.0):
        return e + h_s * ve, n + h_s * vn, ve, vn
    if kind == "ct":
        return _arc_mean(e, n, ve, vn, w, h_s)
    if kind == "stop":
        dec = math.exp(-h_s / model.stop_tau_s)
        g = model.stop_tau_s * (1.0 - dec)
        return e + g * ve, n + g * vn, dec * ve, dec * vn
    if kind == "ca":
        ae, an = x[IAE], x[IAN]
        ta = accel_time_s(model, x, h_s)
        reach = 0.5 * ta * ta + ta * (h_s - ta)
        return e + h_s * ve + reach * ae, n + h_s * vn + reach * an, ve + ta * ae, vn + ta * an
    wd = x[IWD]  # cta: the ramp in arcs, then the final rate held
    ramp = min(h_s, model.ramp_s)
    k = math.ceil(ramp / RAMP_STEP_S)
    for _ in range(k):
        d = ramp / k
        e, n, ve, vn = _arc_mean(e, n, ve, vn, w + 0.5 * wd * d, d)
        w += wd * d
    if h_s > ramp:
        e, n, ve, vn = _arc_mean(e, n, ve, vn, w, h_s - ramp)
    return e, n, ve, vn


def position_forecasts(model: ImmModel, x: Array, horizons_s: Array) -> Array:
    """The model's mean horizontal position at each horizon, (len(horizons_s), 2)."""
    xl = x.tolist()
    return np.array([mean_forecast(model, xl, float(h))[:2] for h in horizons_s])
