"""The target's extended Dubins model (paper §4.2, eq. 4.1): exact flow, Jacobian, process noise.

State ``x = (z1, z2, z3, theta, u1, u2, u3)``: ENU position (m), heading from East CCW (rad),
horizontal speed (m/s), climb rate (m/s), turn rate (rad/s). Between samples the controls are
held (the paper's local model du_i/dt = 0), so a step is an exact circular arc (a straight line
when u3 = 0) plus a linear climb.

Continuous-time noise model (the one ``process_noise`` discretises)::

    du1/dt = w1,  du2/dt = w2,  du3/dt = w3,   w white, E[w w^T] = diag(q1, q2, q3) delta(t)

with q1 (m^2/s^3) the along-track acceleration PSD, q2 (m^2/s^3) the vertical acceleration PSD
and q3 (rad^2/s^3) the turn-acceleration PSD. Its discrete covariance over a step is the Van Loan
integral ``Q = int_0^dt Phi(dt, s) G Qc G^T Phi(dt, s)^T ds`` of the model linearised about the
nominal arc; ``Phi(dt, s) G`` is the exact Jacobian of the remaining flow w.r.t. the controls, and
the integral is done by Gauss-Legendre quadrature (exact on straight segments, where the integrand
is a polynomial of degree 4).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

STATE_DIM = 7
IZ1, IZ2, IZ3, ITH, IU1, IU2, IU3 = range(STATE_DIM)

# Below this |a| = |u3 dt| the arc functions use their Taylor series: the truncation error
# a^6/5040 is under 1e-16 and the closed forms would lose digits to cancellation.
_SERIES_BELOW = 1e-2


def arc_functions(a: float) -> tuple[float, float, float, float]:
    """``(S, C, dS/da, dC/da)`` with ``S = sin(a)/a`` and ``C = (1 - cos a)/a``, finite at a = 0.

    A step of length dt at speed v and turn rate w moves the target by
    ``v dt R(theta) (S(a), C(a))`` with ``a = w dt`` (eq. 4.1 integrated with constant controls).
    """
    if abs(a) < _SERIES_BELOW:
        a2 = a * a
        s = 1.0 - a2 / 6.0 + a2 * a2 / 120.0
        c = a * (0.5 - a2 / 24.0 + a2 * a2 / 720.0)
        ds = a * (-1.0 / 3.0 + a2 / 30.0 - a2 * a2 / 840.0)
        dc = 0.5 - a2 / 8.0 + a2 * a2 / 144.0
        return s, c, ds, dc
    sa, ca = math.sin(a), math.cos(a)
    s = sa / a
    # 1 - cos a = 2 sin^2(a/2): no cancellation for small a.
    h = math.sin(0.5 * a)
    c = 2.0 * h * h / a
    ds = (ca - s) / a
    dc = (sa - c) / a
    return s, c, ds, dc


def wrap_angle(theta_rad: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    w = math.remainder(theta_rad, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


def propagate(x: Array, dt_s: float) -> Array:
    """Exact flow of eq. 4.1 with constant controls over ``dt_s`` (any sign); heading is wrapped."""
    th, v, w = float(x[ITH]), float(x[IU1]), float(x[IU3])
    s, c, _, _ = arc_functions(w * dt_s)
    ct, st = math.cos(th), math.sin(th)
    out = x.copy()
    out[IZ1] += v * dt_s * (ct * s - st * c)
    out[IZ2] += v * dt_s * (st * s + ct * c)
    out[IZ3] += x[IU2] * dt_s
    out[ITH] = wrap_angle(th + w * dt_s)
    return out


def jacobian(x: Array, dt_s: float) -> Array:
    """F = d propagate(x, dt) / dx, in closed form (checked against finite differences in tests)."""
    th, v, w = float(x[ITH]), float(x[IU1]), float(x[IU3])
    s, c, ds, dc = arc_functions(w * dt_s)
    ct, st = math.cos(th), math.sin(th)
    de = v * dt_s * (ct * s - st * c)
    dn = v * dt_s * (st * s + ct * c)
    f = np.eye(STATE_DIM)
    f[IZ1, ITH] = -dn
    f[IZ2, ITH] = de
    f[IZ1, IU1] = dt_s * (ct * s - st * c)
    f[IZ2, IU1] = dt_s * (st * s + ct * c)
    f[IZ1, IU3] = v * dt_s * dt_s * (ct * ds - st * dc)
    f[IZ2, IU3] = v * dt_s * dt_s * (st * ds + ct * dc)
    f[IZ3, IU2] = dt_s
    f[ITH, IU3] = dt_s
    return f


def quadrature_nodes(turn_rad: float) -> int:
    """Gauss-Legendre nodes for a step turning ``turn_rad``: 3 when straight, more on long arcs."""
    return min(3 + math.ceil(abs(turn_rad) / 0.5), 24)


_GL_CACHE: dict[int, list[tuple[float, float]]] = {}


def _gauss_legendre(n: int) -> list[tuple[float, float]]:
    """(node, weight) pairs of the n-point Gauss-Legendre rule on [-1, 1]."""
    if n not in _GL_CACHE:
        nodes, weights = np.polynomial.legendre.leggauss(n)
        _GL_CACHE[n] = list(zip(nodes.tolist(), weights.tolist(), strict=True))
    return _GL_CACHE[n]


def process_noise(x: Array, dt_s: float, q: tuple[float, float, float]) -> Array:
    """Discrete process noise Q(dt) of the continuous model in the module docstring.

    ``q = (q1, q2, q3)``: PSDs of the speed, climb-rate and turn-rate random walks
    (m^2/s^3, m^2/s^3, rad^2/s^3). ``x`` is the state at the start of the step; ``dt_s >= 0``.

    Noise entering the controls at time s moves the state at dt as the flow from x(s) over
    tau = dt - s moves it w.r.t. its controls (the u1, u2, u3 columns of ``jacobian``); x(s)
    matters only through its heading theta + u3 s. Summed over Gauss-Legendre nodes in s.
    """
    if dt_s <= 0.0:
        return np.zeros((STATE_DIM, STATE_DIM))
    th, v, w = float(x[ITH]), float(x[IU1]), float(x[IU3])
    q1, q2, q3 = q
    rule = _gauss_legendre(quadrature_nodes(w * dt_s))
    # Accumulators for the non-zero entries of Q (upper triangle).
    e11 = e12 = e22 = e1t = e2t = e1v = e2v = e1w = e2w = 0.0
    e33 = e3z = ezz = ett = etw = eww = evv = 0.0
    for node, weight in rule:
        s_s = 0.5 * dt_s * (node + 1.0)
        tau = dt_s - s_s
        wt = 0.5 * dt_s * weight
        sa, ca, dsa, dca = arc_functions(w * tau)
        ths = th + w * s_s
        ct, st = math.cos(ths), math.sin(ths)
        a1, b1 = tau * (ct * sa - st * ca), tau * (st * sa + ct * ca)  # d pos / d u1
        k = v * tau * tau
        a3, b3 = k * (ct * dsa - st * dca), k * (st * dsa + ct * dca)  # d pos / d u3
        w1, w2, w3 = wt * q1, wt * q2, wt * q3
        e11 += w1 * a1 * a1 + w3 * a3 * a3
        e12 += w1 * a1 * b1 + w3 * a3 * b3
        e22 += w1 * b1 * b1 + w3 * b3 * b3
        e1v += w1 * a1
        e2v += w1 * b1
        evv += w1
        e33 += w2 * tau * tau
        e3z += w2 * tau
        ezz += w2
        e1t += w3 * a3 * tau
        e2t += w3 * b3 * tau
        e1w += w3 * a3
        e2w += w3 * b3
        ett += w3 * tau * tau
        etw += w3 * tau
        eww += w3
    # Rows/columns in state order (z1, z2, z3, theta, u1, u2, u3).
    return np.array(
        [
            [e11, e12, 0.0, e1t, e1v, 0.0, e1w],
            [e12, e22, 0.0, e2t, e2v, 0.0, e2w],
            [0.0, 0.0, e33, 0.0, 0.0, e3z, 0.0],
            [e1t, e2t, 0.0, ett, 0.0, 0.0, etw],
            [e1v, e2v, 0.0, 0.0, evv, 0.0, 0.0],
            [0.0, 0.0, e3z, 0.0, 0.0, ezz, 0.0],
            [e1w, e2w, 0.0, etw, 0.0, 0.0, eww],
        ]
    )
