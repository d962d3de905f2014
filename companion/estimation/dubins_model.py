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


def arc_functions_vec(a: Array) -> tuple[Array, Array, Array, Array]:
    """``arc_functions`` on an array of angles."""
    small = np.abs(a) < _SERIES_BELOW
    safe = np.where(small, 1.0, a)
    sa, ca, h = np.sin(safe), np.cos(safe), np.sin(0.5 * safe)
    s, c = sa / safe, 2.0 * h * h / safe
    ds, dc = (ca - s) / safe, (sa - c) / safe
    a2 = a * a
    s = np.where(small, 1.0 - a2 / 6.0 + a2 * a2 / 120.0, s)
    c = np.where(small, a * (0.5 - a2 / 24.0 + a2 * a2 / 720.0), c)
    ds = np.where(small, a * (-1.0 / 3.0 + a2 / 30.0 - a2 * a2 / 840.0), ds)
    dc = np.where(small, 0.5 - a2 / 8.0 + a2 * a2 / 144.0, dc)
    return s, c, ds, dc


def control_columns(x: Array, s_s: Array, dt_s: float) -> Array:
    """(n, 7, 3): columns of F(x(s), dt - s) for (u1, u2, u3), one block per injection time s.

    Noise entering the controls at time s moves the state at dt as the flow from x(s) over
    dt - s moves it w.r.t. its controls; x(s) only matters through its heading theta + u3 s.
    """
    th, v, w = float(x[ITH]), float(x[IU1]), float(x[IU3])
    tau = dt_s - s_s
    s, c, ds, dc = arc_functions_vec(w * tau)
    ths = th + w * s_s
    ct, st = np.cos(ths), np.sin(ths)
    g = np.zeros((s_s.shape[0], STATE_DIM, 3))
    g[:, IZ1, 0] = tau * (ct * s - st * c)
    g[:, IZ2, 0] = tau * (st * s + ct * c)
    g[:, IU1, 0] = 1.0
    g[:, IZ3, 1] = tau
    g[:, IU2, 1] = 1.0
    g[:, IZ1, 2] = v * tau * tau * (ct * ds - st * dc)
    g[:, IZ2, 2] = v * tau * tau * (st * ds + ct * dc)
    g[:, ITH, 2] = tau
    g[:, IU3, 2] = 1.0
    return g


def quadrature_nodes(turn_rad: float) -> int:
    """Gauss-Legendre nodes for a step turning ``turn_rad``: 3 when straight, more on long arcs."""
    return min(3 + math.ceil(abs(turn_rad) / 0.5), 24)


_GL_CACHE: dict[int, tuple[Array, Array]] = {}


def _gauss_legendre(n: int) -> tuple[Array, Array]:
    if n not in _GL_CACHE:
        _GL_CACHE[n] = np.polynomial.legendre.leggauss(n)
    return _GL_CACHE[n]


def process_noise(x: Array, dt_s: float, q: tuple[float, float, float]) -> Array:
    """Discrete process noise Q(dt) of the continuous model in the module docstring.

    ``q = (q1, q2, q3)``: PSDs of the speed, climb-rate and turn-rate random walks
    (m^2/s^3, m^2/s^3, rad^2/s^3). ``x`` is the state at the start of the step; ``dt_s >= 0``.
    """
    if dt_s <= 0.0:
        return np.zeros((STATE_DIM, STATE_DIM))
    nodes, weights = _gauss_legendre(quadrature_nodes(float(x[IU3]) * dt_s))
    g = control_columns(x, 0.5 * dt_s * (nodes + 1.0), dt_s)
    wq = (0.5 * dt_s * weights)[:, None] * np.asarray(q, dtype=np.float64)[None, :]
    out = np.tensordot(g * wq[:, None, :], g, axes=([0, 2], [0, 2]))
    return 0.5 * (out + out.T)
