"""The IMM models' forecast covariance on the (e, n, ve, vn) block, in scalars (issue 12 §4).

A young track's forecast (``imm_forecast``, before the skill record) mixes the models' full
covariances F P F^T + Q; the prediction reads only their position and velocity block. Here each
model's F comes as its four rows over that block, sparse ``(column, entry)`` pairs in the
closed forms of ``imm_models.transition`` (``cta``'s product of arcs is taken from it whole),
and Q as its 4 x 4 block. In floats: a numpy 8 x 8 product per model, built afresh each
step, cost the daemon ~0.5 ms a step cold (docs/benchmarks.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from companion.estimation.dubins_model import arc_functions
from companion.estimation.imm_models import (
    IAE,
    IAN,
    IE,
    IN,
    IVE,
    IVN,
    IW,
    ImmModel,
    accel_time_s,
    transition,
)

Rows = list[list[tuple[int, float]]]  # F's rows e, n, ve, vn: (column, entry) pairs
Block = list[list[float]]  # 4 x 4, in the order e, n, ve, vn
Mean = tuple[float, float, float, float]


def _cv(x: Sequence[float], h_s: float, qa: float) -> tuple[Mean, Rows, Block]:
    """Constant velocity over ``h_s`` (any sign) with white acceleration of PSD ``qa``."""
    p, c, v = qa * h_s**3 / 3.0, qa * h_s * h_s / 2.0, qa * h_s
    rows = [[(IE, 1.0), (IVE, h_s)], [(IN, 1.0), (IVN, h_s)], [(IVE, 1.0)], [(IVN, 1.0)]]
    q = [[p, 0.0, c, 0.0], [0.0, p, 0.0, c], [c, 0.0, v, 0.0], [0.0, c, 0.0, v]]
    mean = (x[IE] + h_s * x[IVE], x[IN] + h_s * x[IVN], x[IVE], x[IVN])
    return mean, rows, q


def _stop(model: ImmModel, x: Sequence[float], h_s: float) -> tuple[Mean, Rows, Block]:
    """``transition``'s stop model: an Ornstein-Uhlenbeck velocity and its integral."""
    tau, sig2 = model.stop_tau_s, model.stop_speed_std_m_s**2
    e = math.exp(-h_s / tau)
    g = tau * (1.0 - e)
    p = sig2 * tau * (2.0 * h_s - tau * (3.0 - 4.0 * e + e * e))
    c = sig2 * tau * (1.0 - e) ** 2
    v = sig2 * (1.0 - e * e)
    rows = [[(IE, 1.0), (IVE, g)], [(IN, 1.0), (IVN, g)], [(IVE, e)], [(IVN, e)]]
    q = [[p, 0.0, c, 0.0], [0.0, p, 0.0, c], [c, 0.0, v, 0.0], [0.0, c, 0.0, v]]
    mean = (x[IE] + g * x[IVE], x[IN] + g * x[IVN], e * x[IVE], e * x[IVN])
    return mean, rows, q


def _ca(model: ImmModel, x: Sequence[float], h_s: float) -> tuple[Mean, Rows, Block]:
    """``transition``'s ca model: white jerk while it accelerates, white acceleration after."""
    ta = accel_time_s(model, x, h_s)
    rest = h_s - ta
    reach = 0.5 * ta * ta + ta * rest
    qj = model.q_accel_m2_s3
    qa = qj * model.accel_hold_s**2
    b00, b01, b11 = qj * ta**5 / 20.0, qj * ta**4 / 8.0, qj * ta**3 / 3.0
    p = b00 + 2.0 * rest * b01 + rest * rest * b11 + qa * rest**3 / 3.0
    c = b01 + rest * b11 + qa * rest * rest / 2.0
    v = b11 + qa * rest
    rows = [
        [(IE, 1.0), (IVE, h_s), (IAE, reach)],
        [(IN, 1.0), (IVN, h_s), (IAN, reach)],
        [(IVE, 1.0), (IAE, ta)],
        [(IVN, 1.0), (IAN, ta)],
    ]
    q = [[p, 0.0, c, 0.0], [0.0, p, 0.0, c], [c, 0.0, v, 0.0], [0.0, c, 0.0, v]]
    ae, an = x[IAE], x[IAN]
    mean = (
        x[IE] + h_s * x[IVE] + reach * ae,
        x[IN] + h_s * x[IVN] + reach * an,
        x[IVE] + ta * ae,
        x[IVN] + ta * an,
    )
    return mean, rows, q


def _ct(model: ImmModel, x: Sequence[float], h_s: float) -> tuple[Mean, Rows, Block]:
    """``transition``'s ct model: one arc at the turn rate (``_arc``), the turn rate's random
    walk across the final track (``_turn_noise``)."""
    ve, vn, w = x[IVE], x[IVN], x[IW]
    d = h_s
    s, c, ds, dc = arc_functions(w * d)
    ca, sa = math.cos(w * d), math.sin(w * d)
    rows = [
        [(IE, 1.0), (IVE, d * s), (IVN, -d * c), (IW, d * d * (ds * ve - dc * vn))],
        [(IN, 1.0), (IVE, d * c), (IVN, d * s), (IW, d * d * (dc * ve + ds * vn))],
        [(IVE, ca), (IVN, -sa), (IW, d * (-sa * ve - ca * vn))],
        [(IVE, sa), (IVN, ca), (IW, d * (ca * ve - sa * vn))],
    ]
    mean = (
        x[IE] + d * (s * ve - c * vn),
        x[IN] + d * (c * ve + s * vn),
        ca * ve - sa * vn,
        sa * ve + ca * vn,
    )
    _, _, q = _cv(x, h_s, model.q_accel_m2_s3)
    ne, nn = -mean[3], mean[2]
    qt = model.q_turn_rad2_s3
    for k, scale in ((0, qt * h_s**5 / 20.0), (2, qt * h_s**3 / 3.0)):
        q[k][k] += scale * ne * ne
        q[k][k + 1] += scale * ne * nn
        q[k + 1][k] += scale * ne * nn
        q[k + 1][k + 1] += scale * nn * nn
    return mean, rows, q


def _dense(model: ImmModel, x: Sequence[float], h_s: float) -> tuple[Mean, Rows, Block]:
    """Any model through ``transition`` itself (``cta``: its ramp is a product of arcs)."""
    out, f, q = transition(model, np.array(x, dtype=np.float64), h_s)
    rows = [[(j, v) for j, v in enumerate(row) if v != 0.0] for row in f[:4].tolist()]
    mean = (float(out[IE]), float(out[IN]), float(out[IVE]), float(out[IVN]))
    return mean, rows, q[:4, :4].tolist()


def block_forecast(model: ImmModel, x: Sequence[float], h_s: float) -> tuple[Mean, Rows, Block]:
    """(mean, F's rows, Q's block) on (e, n, ve, vn) of ``transition(model, x, h_s)``; h_s < 0:
    back at the state's velocity with no process noise (``imm_forecast._straight``)."""
    if h_s < 0.0:
        return _cv(x, h_s, 0.0)
    kind = model.kind
    if kind == "cv":
        return _cv(x, h_s, model.q_accel_m2_s3)
    if kind == "ct":
        return _ct(model, x, h_s)
    if kind == "stop":
        return _stop(model, x, h_s)
    if kind == "ca":
        return _ca(model, x, h_s)
    return _dense(model, x, h_s)


def block_covariance(rows: Rows, p: Sequence[Sequence[float]], q: Block) -> Block:
    """(F P F^T + Q) on the block, from F's sparse rows and the full covariance ``p``."""
    fp = []  # F's rows times P
    for row in rows:
        (a, fa), *more = row
        acc = [fa * v for v in p[a]]
        for a, fa in more:
            acc = [u + fa * v for u, v in zip(acc, p[a], strict=True)]
        fp.append(acc)
    out = [[0.0] * 4 for _ in range(4)]
    for r in range(4):
        fpr, out_r = fp[r], out[r]
        for s in range(r, 4):
            acc_rs = q[r][s]
            for b, fb in rows[s]:
                acc_rs += fb * fpr[b]
            out_r[s] = out[s][r] = acc_rs
    return out
