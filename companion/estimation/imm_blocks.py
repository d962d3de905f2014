"""The IMM models' forecast covariance on the (e, n, ve, vn) block, in scalars (issue 12 §4).

A young track's forecast (``imm_forecast``, before the skill record) mixes the models' full
covariances F P F^T + Q; the prediction reads only their position and velocity block. Here each
model's F comes as its four rows over that block, sparse ``(column, entry)`` pairs in the
closed forms of ``imm_models.transition`` (``cta``'s product of arcs is taken from it whole),
and Q as its 4 x 4 block, in floats. A trade (docs/benchmarks.md, four target paths, seven
models used): 1.2-1.3 x the numpy path's cost in a hot loop, 0.75-0.85 x as the daemon runs it,
the first thing after an 18 ms sleep, where numpy's many small calls cost most. The forecast
reads six entries of each block (``READ_ENTRIES``); ``block_covariance_read`` computes only
those, the same floats: the young track's mixture in 0.45 x the time in a hot loop.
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
    ca_noise,
    stop_terms,
    transition,
    white_accel_noise,
)

Rows = list[list[tuple[int, float]]]  # F's rows e, n, ve, vn: (column, entry) pairs
Block = list[list[float]]  # 4 x 4, in the order e, n, ve, vn
Mean = tuple[float, float, float, float]


def _axes(pos_var: float, pos_vel: float, vel_var: float) -> Block:
    """The block of two axes alike and uncorrelated (e with ve, n with vn)."""
    return [
        [pos_var, 0.0, pos_vel, 0.0],
        [0.0, pos_var, 0.0, pos_vel],
        [pos_vel, 0.0, vel_var, 0.0],
        [0.0, pos_vel, 0.0, vel_var],
    ]


def _cv(x: Sequence[float], h_s: float, q_accel_m2_s3: float) -> tuple[Mean, Rows, Block]:
    """Constant velocity over ``h_s`` (any sign) with white acceleration of that PSD."""
    rows = [[(IE, 1.0), (IVE, h_s)], [(IN, 1.0), (IVN, h_s)], [(IVE, 1.0)], [(IVN, 1.0)]]
    mean = (x[IE] + h_s * x[IVE], x[IN] + h_s * x[IVN], x[IVE], x[IVN])
    return mean, rows, _axes(*white_accel_noise(q_accel_m2_s3, h_s))


def _stop(model: ImmModel, x: Sequence[float], h_s: float) -> tuple[Mean, Rows, Block]:
    """``transition``'s stop model: an Ornstein-Uhlenbeck velocity and its integral."""
    e, g, pos_var, pos_vel, vel_var = stop_terms(model, h_s)
    rows = [[(IE, 1.0), (IVE, g)], [(IN, 1.0), (IVN, g)], [(IVE, e)], [(IVN, e)]]
    mean = (x[IE] + g * x[IVE], x[IN] + g * x[IVN], e * x[IVE], e * x[IVN])
    return mean, rows, _axes(pos_var, pos_vel, vel_var)


def _ca(model: ImmModel, x: Sequence[float], h_s: float) -> tuple[Mean, Rows, Block]:
    """``transition``'s ca model: white jerk while it accelerates, white acceleration after."""
    ta = accel_time_s(model, x, h_s)
    rest = h_s - ta
    reach = 0.5 * ta * ta + ta * rest
    pos_var, pos_vel, vel_var, _, _, _ = ca_noise(model, ta, rest)
    rows = [
        [(IE, 1.0), (IVE, h_s), (IAE, reach)],
        [(IN, 1.0), (IVN, h_s), (IAN, reach)],
        [(IVE, 1.0), (IAE, ta)],
        [(IVN, 1.0), (IAN, ta)],
    ]
    ae, an = x[IAE], x[IAN]
    mean = (
        x[IE] + h_s * x[IVE] + reach * ae,
        x[IN] + h_s * x[IVN] + reach * an,
        x[IVE] + ta * ae,
        x[IVN] + ta * an,
    )
    return mean, rows, _axes(pos_var, pos_vel, vel_var)


def _ct(model: ImmModel, x: Sequence[float], h_s: float) -> tuple[Mean, Rows, Block]:
    """``transition``'s ct model: one arc at the turn rate (``_arc``), the turn rate's random
    walk across the final track (``_turn_noise``)."""
    ve, vn, w = x[IVE], x[IVN], x[IW]
    d = h_s
    sinc, cosc, dsinc, dcosc = arc_functions(w * d)  # sin(a) / a, (1 - cos a) / a, d/da
    ca, sa = math.cos(w * d), math.sin(w * d)
    rows = [
        [(IE, 1.0), (IVE, d * sinc), (IVN, -d * cosc), (IW, d * d * (dsinc * ve - dcosc * vn))],
        [(IN, 1.0), (IVE, d * cosc), (IVN, d * sinc), (IW, d * d * (dcosc * ve + dsinc * vn))],
        [(IVE, ca), (IVN, -sa), (IW, d * (-sa * ve - ca * vn))],
        [(IVE, sa), (IVN, ca), (IW, d * (ca * ve - sa * vn))],
    ]
    mean = (
        x[IE] + d * (sinc * ve - cosc * vn),
        x[IN] + d * (cosc * ve + sinc * vn),
        ca * ve - sa * vn,
        sa * ve + ca * vn,
    )
    q = _axes(*white_accel_noise(model.q_accel_m2_s3, h_s))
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
    back at the state's velocity with no process noise, as the forecast runs behind a track."""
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


# The (row, column) entries of the block a forecast reads: the position's ee, en, nn and the
# velocity's ee, en, nn (never the position-velocity cross terms).
READ_ENTRIES = ((0, 0), (0, 1), (1, 1), (2, 2), (2, 3), (3, 3))


def block_covariance_read(
    rows: Rows, p: Sequence[Sequence[float]], q: Block
) -> tuple[float, float, float, float, float, float]:
    """``block_covariance``'s ``READ_ENTRIES``, bit for bit, computing only those: each is
    q[r][s] plus, over F's row s, f_sb (F P)[r][b], each (F P)[r][b] summed over F's row r from
    0.0, in the orders ``block_covariance`` adds them. The cross terms, and the columns of F P no
    read entry needs, are skipped: about half the products."""
    out = []
    for r, s in READ_ENTRIES:
        row_r = rows[r]
        acc_rs = q[r][s]
        for b, fb in rows[s]:
            fp_rb = 0.0
            for a, fa in row_r:
                fp_rb = fp_rb + fa * p[a][b]
            acc_rs += fb * fp_rb
        out.append(acc_rs)
    ee, en, nn, vee, ven, vnn = out
    return ee, en, nn, vee, ven, vnn


def block_covariance(rows: Rows, p: Sequence[Sequence[float]], q: Block) -> Block:
    """(F P F^T + Q) on the block, from F's sparse rows and the full covariance ``p``."""
    fp = []  # F's rows times P
    for row in rows:
        acc = [0.0] * len(p)
        for a, fa in row:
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
