"""The IMM track's forecast (issue 12 §1): ``forecast(track, t_s)`` -> ``TargetPrediction``.

It mixes the models' forecasts, and a drift forecast (the mixed position at its mean velocity
over the last 30 s), with the weights ``forecast_skill`` gives at that horizon; it never takes
the most probable model alone. Where the horizon has a record, the covariance is the record's
squared error; before it, the mixture's. Either is floored by eq. 4.1's random walks.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from companion.estimation.imm_blocks import block_covariance_read, block_forecast
from companion.estimation.imm_models import DRIFT_MODEL, IE, IN, IVE, IVN, IW, mean_forecast
from companion.estimation.imm_track import ImmTrack
from companion.estimation.prediction import TargetPrediction, shrink

Array = NDArray[np.float64]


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
    wl = track.skill.weights_list(hq, probs)
    mse = track.skill.expected_mse_m2(hq, probs)
    if mse is not None:
        return _forecast_from_record(track, t_s, h, wl, mse)
    mean = _mixed_mean(track, h, wl)  # as forecast_mean has it
    ph, vel = _mixture_block(track, h, wl, mean)
    now = track.now_floats()
    floor = _floor_m2(
        track, now.pos_trace_m2, now.vel_trace_m2_s2, now.turn_var_rad2_s2, mean[2], mean[3], hq
    )
    pee, pen, pnn = ph
    lam_min = 0.5 * (pee + pnn) - math.hypot(0.5 * (pee - pnn), pen)
    if lam_min < floor:
        pee += floor - lam_min
        pnn += floor - lam_min
    return _prediction(track, t_s, mean, (pee, pen, pnn), vel, h)


def _mixture_block(
    track: ImmTrack, h_s: float, wts: list[float], mean: tuple[float, float, float, float]
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """The mixture's (ee, en, nn) position and velocity covariances ``h_s`` ahead: over the
    weights above 1e-4, sum_j |w_j| (P_j + d_j d_j^T) / sum_j |w_j|, each model's P_j its
    forecast F P F^T + Q on the (e, n, ve, vn) block (``imm_blocks``; only the entries read)
    and d_j its mean's offset from ``mean``, the mixed one."""
    m = len(track.models)
    states = track.x_list()
    p_ee = p_en = p_nn = v_ee = v_en = v_nn = tot = 0.0
    for j, wj in enumerate(wts):
        if abs(wj) <= 1e-4:
            continue
        if j == m:  # the drift forecast: the mixed state moving at the trail's mean velocity
            xd = track.mean
            xd[IVE : IVN + 1] = track.drift_velocity()
            xd[IW:] = 0.0
            fc, f_rows, q = block_forecast(DRIFT_MODEL, xd.tolist(), h_s)
            p: list[list[float]] = track.mixed_covariance().tolist()
        else:
            fc, f_rows, q = block_forecast(track.models[j], states[j], h_s)
            p = track.p_list()[j]
        ee, en, nn, vee, ven, vnn = block_covariance_read(f_rows, p, q)
        de, dn, dve, dvn = fc[0] - mean[0], fc[1] - mean[1], fc[2] - mean[2], fc[3] - mean[3]
        aw = abs(wj)
        p_ee += aw * (ee + de * de)
        p_en += aw * (en + de * dn)
        p_nn += aw * (nn + dn * dn)
        v_ee += aw * (vee + dve * dve)
        v_en += aw * (ven + dve * dvn)
        v_nn += aw * (vnn + dvn * dvn)
        tot += aw
    return (p_ee / tot, p_en / tot, p_nn / tot), (v_ee / tot, v_en / tot, v_nn / tot)


def _forecast_from_record(
    track: ImmTrack, t_s: float, h_s: float, wts: list[float], mse_m2: float
) -> TargetPrediction:
    """The fast path, where the horizon has a record: the models' means alone, mixed, and the
    record's squared error (plus the estimate's own variance) as an isotropic covariance,
    floored as the full path is. The velocity's covariance is the estimate's, grown by the
    floor's walk."""
    e, n, ve, vn = _mixed_mean(track, h_s, wts)
    hq = max(h_s, 0.0)
    now = track.now_floats()
    var = 0.5 * (mse_m2 + now.pos_trace_m2)
    var = max(
        var,
        _floor_m2(track, now.pos_trace_m2, now.vel_trace_m2_s2, now.turn_var_rad2_s2, ve, vn, hq),
    )
    grow = track.tun.q_speed * hq
    vee, ven, vnn = now.vel_cov_m2_s2
    pv = (vee + grow, ven, vnn + grow)
    return _prediction(track, t_s, (e, n, ve, vn), (var, 0.0, var), pv, h_s)


def forecast_mean(track: ImmTrack, t_s: float) -> tuple[Array, Array]:
    """``forecast(track, t_s)``'s position and velocity alone, bit for bit, without its
    covariance: what the tracker reads of a forecast ahead (t + t*, the centre's acceleration).
    Before a track has a record, the covariance is a mixture of every used model's F P F^T + Q
    (``imm_blocks``), several times the cost of the means."""
    h = t_s - track.t_s
    wts = track.skill.weights_list(max(h, 0.0), track.probabilities())
    e, n, ve, vn = _mixed_mean(track, h, wts)
    up, climb, _, _ = _vertical(track, h)
    return np.array([e, n, up]), np.array([ve, vn, climb])


def _mixed_mean(track: ImmTrack, h_s: float, wts: list[float]) -> tuple[float, float, float, float]:
    """(e, n, ve, vn) ``h_s`` ahead: the models' means (and the drift forecast's) mixed with the
    weights above 1e-4, renormalised. Behind the track every model runs back at its velocity."""
    e = n = ve = vn = tot = 0.0
    rows = track.x_list()
    for j, wj in enumerate(wts):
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
    return e / tot, n / tot, ve / tot, vn / tot


def _floor_m2(
    track: ImmTrack,
    pos_trace_m2: float,
    vel_trace_m2_s2: float,
    turn_var_rad2_s2: float,
    ve: float,
    vn: float,
    h_s: float,
) -> float:
    """Per-axis variance floor: eq. 4.1's random walks from the estimate (the EKF's q_speed
    along the track, q_turn across it) and the mixture's turn-rate variance across it. A record
    is of a target that was seen; a target unseen for long must still be held
    (target.max_predict_std_m) as soon as with the EKF. Conventions differ on purpose: the
    estimate's own variance and the turn-rate term enter as per-axis shares (half the trace:
    consistent, NEES 3.13 of 3 on eq. 4.1's target), the random walks whole, as the floor that
    times HOLDING was tuned (a per-axis share would halve them)."""
    tun = track.tun
    v_var = 0.5 * vel_trace_m2_s2
    floor = 0.5 * pos_trace_m2 + v_var * h_s * h_s
    speed2 = ve * ve + vn * vn
    # the turn rate's own uncertainty (the models' spread in it included), across the track
    floor += 0.5 * speed2 * turn_var_rad2_s2 * h_s**4 / 4.0
    return floor + tun.q_speed * h_s**3 / 3.0 + speed2 * tun.q_turn * h_s**5 / 20.0


def _vertical(track: ImmTrack, h_s: float) -> tuple[float, float, float, float]:
    """(up, climb, their variances) ``h_s`` ahead: the vertical filter's forecast, a climb rate
    within noise of zero shrunk towards level flight as the EKF does (``climb_shrink_sigma``),
    its squared bias joining the variance; no process noise backwards."""
    now = track.now_floats()
    u, c = now.up_m, now.climb_m_s
    puu, puc, pcc = now.up_var_m2, now.up_climb_cov_m2_s, now.climb_var_m2_s2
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
        turn_rate_rad_s=track.now_floats().turn_rate_rad_s,
        heading_known=speed > max(track.tun.speed_stop_m_s, 2.0 * speed_std),
    )
