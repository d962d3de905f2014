"""Extremal candidate paths to a counter-clockwise circle, in units r_min = 1, speed = 1 (paper §3).

Problem (P) of §3 with a free arrival point: reach a point of the circle of radius ``rho >= 1``
(centre at the origin) with the circle's counter-clockwise tangent heading.  With the arrival
point free, the transversality condition of the PMP makes the constant of the adjoint
``p_theta = c - p_y x + p_x y`` vanish, so the switching function is ``p_theta = lambda x q``:
switchings (inflection points) and straight (singular) segments lie on one oriented line through
the centre of C (Lemma 3.13), a straight segment runs along it in the direction of lambda.

Optimal paths have at most three pieces (Dubins), so a minimiser is one of the finite set of
extremal shapes below, each solved in closed form:

* ``csc``  bang-singular-bang: the line through O tangent to the start circle and to a final
  circle tangent to C (externally for a final right turn, internally for a final left turn);
* ``ccc``  bang-bang-bang with both switching points on one line through O (a quadratic in w^2);
* ``cc``   bang-bang: a final circle tangent to both C and the start circle of the other side;
* ``ccc4`` the end of the CCC domain (start and final circles 4 apart);
* ``sc`` / ``cs`` straight-then-arc / arc-then-straight-tangent (degenerate words, kept as
  cheap insurance; they are valid paths and can only lower the minimum to the true one).

Every candidate is a flyable path (arcs of radius 1, straight pieces), so the minimum over
candidates is never below the true minimum time, and equals it because the minimiser is among
them (checked against an independent Dubins-to-circle oracle, tests/guidance).  Arrays of
shape (N,) in, arrays of candidates (F, N) out.  A final left arc needs ``rho > 1``: for
rho = 1 the final left circle is C itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
Mask = NDArray[np.bool_]

TWO_PI = 2.0 * np.pi
# An arc within this of a full turn is a zero arc: it is the same configuration, and keeping the
# 2 pi would add a spurious lap to a path that is exact to rounding.
_SNAP = 1e-12
# A CCC middle arc needs w^2 > this; a final left arc needs rho > 1 + this.
_TOL = 1e-9
# A straight piece may come out negative by rounding; more than this and the path does not exist
# (clipping it would fly a path that misses C, and just off gamma^- T jumps, Remark 3.12).
_NEG = 1e-12


@dataclass(frozen=True)
class Candidates:
    """Candidate paths, one row per family: ``length[f, i]`` (inf where the family has no
    solution), and for each of the three pieces the turn sign (+1 left, -1 right, 0 straight)
    ``sign[f, k, i]`` and the length ``piece[f, k, i]``."""

    length: Array
    sign: Array
    piece: Array


def wrap(angle: Array) -> Array:
    """Angle in [0, 2 pi), with angles a rounding error below 2 pi taken as 0."""
    a = np.mod(angle, TWO_PI)
    return np.where(a > TWO_PI - _SNAP, 0.0, a)


def _heading_from_normal(nx: Array, ny: Array) -> Array:
    # left normal n = (-sin psi, cos psi)
    return np.arctan2(-nx, ny)


def _arrival_heading(cx: Array, cy: Array) -> Array:
    # a final circle centre is K e with e = (sin phi, -cos phi) the outward normal at arrival
    return np.arctan2(cx, -cy)


class _Collector:
    def __init__(self, n: int, lengths_only: bool) -> None:
        self.n = n
        self.lengths_only = lengths_only
        self.length: list[Array] = []
        self.sign: list[Array] = []
        self.piece: list[Array] = []

    def add(
        self,
        valid: Mask,
        signs: tuple[float, float, float],
        pieces: tuple[Array | float, Array | float, Array | float],
    ) -> None:
        ok = valid
        total: Array | float = 0.0
        for q in pieces:
            if not isinstance(q, float):
                ok = ok & (q >= -_NEG)  # NaN compares False: refused too
                total = total + np.maximum(q, 0.0)
            else:
                total = total + q
        self.length.append(np.where(ok, total, np.inf))
        if self.lengths_only:
            return
        p = [np.broadcast_to(np.asarray(q, dtype=np.float64), (self.n,)) for q in pieces]
        p = [np.where(ok, np.maximum(q, 0.0), 0.0) for q in p]
        self.sign.append(np.broadcast_to(np.array(signs, dtype=np.float64)[:, None], (3, self.n)))
        self.piece.append(np.stack(p))

    def result(self) -> Candidates:
        if self.lengths_only:
            empty = np.zeros((0, 3, self.n))
            return Candidates(length=np.stack(self.length), sign=empty, piece=empty)
        return Candidates(
            length=np.stack(self.length), sign=np.stack(self.sign), piece=np.stack(self.piece)
        )


def _safe_sqrt(v: Array) -> Array:
    return np.sqrt(np.maximum(v, 0.0))


def shortest_lengths(x: Array, y: Array, theta: Array, rho: float, chunk: int = 4096) -> Array:
    """The minimum over the candidates of their lengths (the minimum time), in chunks."""
    out = np.empty(x.shape[0])
    for i in range(0, x.shape[0], chunk):
        sl = slice(i, i + chunk)
        out[sl] = np.min(candidates(x[sl], y[sl], theta[sl], rho, lengths_only=True).length, axis=0)
    return out


def candidates(
    x: Array, y: Array, theta: Array, rho: float, lengths_only: bool = False
) -> Candidates:
    """All extremal candidate paths from (x, y, theta) to the rho-circle (normalised units);
    with ``lengths_only`` the pieces are not kept (``sign`` and ``piece`` are empty)."""
    n = x.shape[0]
    out = _Collector(n, lengths_only)
    sin_t, cos_t = np.sin(theta), np.cos(theta)
    nx, ny = -sin_t, cos_t  # left normal of the start heading
    finals = [-1.0] + ([1.0] if rho > 1.0 + _TOL else [])
    with np.errstate(invalid="ignore", divide="ignore"):
        for s0 in (1.0, -1.0):
            c0x, c0y = x + s0 * nx, y + s0 * ny  # start circle of side s0
            m = np.hypot(c0x, c0y)
            g0 = np.arctan2(c0y, c0x)
            for s1 in finals:
                k = rho - s1
                _csc(out, theta, c0x, c0y, m, g0, s0, s1, k)
                if s0 == -s1:
                    _cc(out, theta, c0x, c0y, m, s0, s1, k)
                else:
                    _ccc(out, theta, c0x, c0y, m, g0, s0, k)
                    _ccc4(out, theta, c0x, c0y, m, s0, k)
                    _sc(out, x, y, theta, c0x, c0y, s1, k)
            _cs(out, x, y, theta, c0x, c0y, m, g0, s0, rho)
    return out.result()


def _csc(
    out: _Collector,
    theta: Array,
    c0x: Array,
    c0y: Array,
    m: Array,
    g0: Array,
    s0: float,
    s1: float,
    k: float,
) -> None:
    """Bang-singular-bang: the straight piece on a line through O (Lemma 3.13), direction beta,
    tangent to the start circle (cross(lambda, c0) = s0) and to a final circle tangent to C."""
    if k < 1.0:
        return
    d_t = np.sqrt(k * k - 1.0)
    asn = np.arcsin(np.clip(s0 / m, -1.0, 1.0))
    valid_m = m >= 1.0
    for beta in (g0 - asn, g0 - np.pi + asn):
        lx, ly = np.cos(beta), np.sin(beta)
        s_j = lx * c0x + ly * c0y
        arc1 = wrap(s0 * (beta - theta))
        for s_t in (-d_t, d_t):
            c1x = s_t * lx + s1 * (-ly)
            c1y = s_t * ly + s1 * lx
            phi = _arrival_heading(c1x, c1y)
            arc3 = wrap(s1 * (phi - beta))
            out.add(valid_m, (s0, 0.0, s1), (arc1, s_t - s_j, arc3))


def _cc(
    out: _Collector,
    theta: Array,
    c0x: Array,
    c0y: Array,
    m: Array,
    s0: float,
    s1: float,
    k: float,
) -> None:
    """Bang-bang: final circle of side s1 (centre at distance k from O) tangent to the start
    circle of the other side; the single switching point defines the line through O."""
    a = (k * k - 4.0 + m * m) / (2.0 * m)
    h2 = k * k - a * a
    h = _safe_sqrt(h2)
    ux, uy = c0x / m, c0y / m
    valid = (m > 0.0) & (h2 >= 0.0)
    for sh in (1.0, -1.0):
        c1x = a * ux - sh * h * uy
        c1y = a * uy + sh * h * ux
        psi = _heading_from_normal(s0 * (c0x - c1x) / 2.0, s0 * (c0y - c1y) / 2.0)
        arc1 = wrap(s0 * (psi - theta))
        arc2 = wrap(s1 * (_arrival_heading(c1x, c1y) - psi))
        out.add(valid, (s0, s1, 0.0), (arc1, arc2, 0.0))


def _ccc_path(
    out: _Collector,
    theta: Array,
    c0x: Array,
    c0y: Array,
    cmx: Array,
    cmy: Array,
    c1x: Array,
    c1y: Array,
    s: float,
    valid: Mask,
) -> None:
    p1x, p1y = (c0x + cmx) / 2.0, (c0y + cmy) / 2.0
    p2x, p2y = (cmx + c1x) / 2.0, (cmy + c1y) / 2.0
    psi1 = _heading_from_normal(s * (c0x - p1x), s * (c0y - p1y))
    psi2 = _heading_from_normal(s * (c1x - p2x), s * (c1y - p2y))
    arc1 = wrap(s * (psi1 - theta))
    arc2 = wrap(-s * (psi2 - psi1))
    arc3 = wrap(s * (_arrival_heading(c1x, c1y) - psi2))
    out.add(valid, (s, -s, s), (arc1, arc2, arc3))


def _ccc(
    out: _Collector,
    theta: Array,
    c0x: Array,
    c0y: Array,
    m: Array,
    g0: Array,
    s: float,
    k: float,
) -> None:
    """Bang-bang-bang with both switching points on one line through O (Lemma 3.13).

    In the frame of the line (direction beta) the start centre is (a, u), |u| < 1; the switching
    points are (a + tau w, 0) and (a + 3 tau w, 0) with w = sqrt(1 - u^2), the final centre is
    (a + 4 tau w, u), and |final centre| = k gives
    192 W^2 - (32 (k^2 - m^2) + 64 (m^2 - 1)) W + (k^2 - m^2)^2 = 0 for W = w^2."""
    dk = k * k - m * m
    qa = 192.0
    qb = -(32.0 * dk + 64.0 * (m * m - 1.0))
    qc = dk * dk
    disc = qb * qb - 4.0 * qa * qc
    sq = _safe_sqrt(disc)
    for big_w in ((-qb + sq) / (2.0 * qa), (-qb - sq) / (2.0 * qa)):
        ok_w = (disc >= 0.0) & (big_w > _TOL) & (big_w <= 1.0)
        w = _safe_sqrt(big_w)
        ta = (dk - 16.0 * big_w) / (8.0 * w)  # tau * a
        u_abs = _safe_sqrt(1.0 - big_w)
        for tau in (1.0, -1.0):
            a = tau * ta
            for su in (1.0, -1.0):
                u = su * u_abs
                consistent = np.abs(a * a + u * u - m * m) <= 1e-7 * (1.0 + m * m)
                beta = g0 - np.arctan2(u, a)
                lx, ly = np.cos(beta), np.sin(beta)
                p1 = a + tau * w
                p2 = a + 3.0 * tau * w
                cmx, cmy = 2.0 * p1 * lx - c0x, 2.0 * p1 * ly - c0y
                c1x, c1y = 2.0 * p2 * lx - cmx, 2.0 * p2 * ly - cmy
                _ccc_path(out, theta, c0x, c0y, cmx, cmy, c1x, c1y, s, ok_w & consistent)


def _ccc4(
    out: _Collector, theta: Array, c0x: Array, c0y: Array, m: Array, s: float, k: float
) -> None:
    """Edge of the CCC domain: start and final circles 4 apart, middle circle between them."""
    a = (k * k - 16.0 + m * m) / (2.0 * m)
    h2 = k * k - a * a
    h = _safe_sqrt(h2)
    ux, uy = c0x / m, c0y / m
    valid = (m > 0.0) & (h2 >= 0.0)
    for sh in (1.0, -1.0):
        c1x = a * ux - sh * h * uy
        c1y = a * uy + sh * h * ux
        cmx, cmy = (c0x + c1x) / 2.0, (c0y + c1y) / 2.0
        _ccc_path(out, theta, c0x, c0y, cmx, cmy, c1x, c1y, s, valid)


def _sc(
    out: _Collector,
    x: Array,
    y: Array,
    theta: Array,
    c0x: Array,
    c0y: Array,
    s1: float,
    k: float,
) -> None:
    """Straight along the start heading, then the final arc: |c_{s1} + t h| = k."""
    hx, hy = np.cos(theta), np.sin(theta)
    b = c0x * hx + c0y * hy
    disc = b * b - (c0x * c0x + c0y * c0y) + k * k
    sq = _safe_sqrt(disc)
    for t in (-b + sq, -b - sq):
        c1x, c1y = c0x + t * hx, c0y + t * hy
        arc = wrap(s1 * (_arrival_heading(c1x, c1y) - theta))
        out.add(disc >= 0.0, (0.0, s1, 0.0), (t, arc, 0.0))


def _cs(
    out: _Collector,
    x: Array,
    y: Array,
    theta: Array,
    c0x: Array,
    c0y: Array,
    m: Array,
    g0: Array,
    s0: float,
    rho: float,
) -> None:
    """Start arc, then a straight piece tangent to C at arrival: cross(h_phi, c0) = s0 - rho."""
    asn = np.arcsin(np.clip((s0 - rho) / m, -1.0, 1.0))
    valid = np.abs(s0 - rho) <= m
    for phi in (g0 - asn, g0 - np.pi + asn):
        hx, hy = np.cos(phi), np.sin(phi)
        ax, ay = rho * hy, -rho * hx
        straight = hx * (ax - c0x) + hy * (ay - c0y)
        out.add(valid, (s0, 0.0, 0.0), (wrap(s0 * (phi - theta)), straight, 0.0))
