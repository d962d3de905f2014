"""Scalar fast path of :mod:`companion.guidance.dubins` (same extremal families, paper §3,
Lemma 3.13), in plain floats: a numpy call costs about a microsecond, and the families need
hundreds of them.  Units r_min = 1, speed = 1; returns the shortest candidate as
(length, ((sign, piece), (sign, piece), (sign, piece))).  The batch module is the reference; a
test checks that both agree.

The wrap of an angle, a candidate's total and the best-so-far bookkeeping are written out
inline: ~29 wraps and ~4 candidates per solve, a solve up to 8 times a step, and a Python call
costs more than the arithmetic. A total is 0.0 + the pieces, left to right: what ``sum`` gave
on CPython 3.11, bit for bit, and the same on every version (3.12's ``sum`` compensates its
rounding, which could move a total by an ulp and tip a near-tie)."""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi
_SNAP = 1e-12
# A CCC middle arc needs w^2 > this; a final left arc needs rho > 1 + this.
_TOL = 1e-9
# A straight piece may come out negative by rounding; more than this and the path does not exist
# (clipping it would fly a path that misses C, and just off gamma^- T jumps, Remark 3.12).
_NEG = 1e-12

# An angle wraps to [0, 2 pi): a %= TWO_PI, and 0 above this (an arc of 2 pi - 1e-12 is none).
_WRAP_MAX = TWO_PI - _SNAP

Pieces = tuple[tuple[float, float], ...]
Best = tuple[float, Pieces]


def shortest(x: float, y: float, theta: float, rho: float) -> Best:
    """Shortest extremal candidate from (x, y, theta) to the rho-circle."""
    best_len = math.inf
    best: Pieces = ()
    atan2, sqrt, cos, sin = math.atan2, math.sqrt, math.cos, math.sin
    nx, ny = -sin(theta), cos(theta)
    finals = (-1.0, 1.0) if rho > 1.0 + _TOL else (-1.0,)

    for s0 in (1.0, -1.0):
        c0x, c0y = x + s0 * nx, y + s0 * ny
        m = math.hypot(c0x, c0y)
        g0 = atan2(c0y, c0x)
        for s1 in finals:
            k = rho - s1
            # bang-singular-bang (line through O tangent to both circles)
            if k >= 1.0 and m >= 1.0:
                d_t = sqrt(k * k - 1.0)
                asn = math.asin(max(-1.0, min(1.0, s0 / m)))
                for beta in (g0 - asn, g0 - math.pi + asn):
                    lx, ly = cos(beta), sin(beta)
                    s_j = lx * c0x + ly * c0y
                    arc1 = (s0 * (beta - theta)) % TWO_PI
                    if arc1 > _WRAP_MAX:
                        arc1 = 0.0
                    for s_t in (-d_t, d_t):
                        straight = s_t - s_j
                        if straight < -_NEG or arc1 + straight >= best_len:
                            continue
                        c1x = s_t * lx - s1 * ly
                        c1y = s_t * ly + s1 * lx
                        arc3 = (s1 * (atan2(c1x, -c1y) - beta)) % TWO_PI
                        if arc3 > _WRAP_MAX:
                            arc3 = 0.0
                        if arc1 + straight + arc3 < best_len:
                            st = max(straight, 0.0)
                            best = ((s0, arc1), (0.0, st), (s1, arc3))
                            best_len = 0.0 + arc1 + st + arc3
            if s0 == -s1:
                # bang-bang
                if m > 0.0:
                    a = (k * k - 4.0 + m * m) / (2.0 * m)
                    h2 = k * k - a * a
                    if h2 >= 0.0:
                        h = sqrt(h2)
                        ux, uy = c0x / m, c0y / m
                        for sh in (1.0, -1.0):
                            c1x = a * ux - sh * h * uy
                            c1y = a * uy + sh * h * ux
                            psi = atan2(-s0 * (c0x - c1x), s0 * (c0y - c1y))
                            arc1 = (s0 * (psi - theta)) % TWO_PI
                            if arc1 > _WRAP_MAX:
                                arc1 = 0.0
                            arc2 = (s1 * (atan2(c1x, -c1y) - psi)) % TWO_PI
                            if arc2 > _WRAP_MAX:
                                arc2 = 0.0
                            if arc1 + arc2 < best_len:
                                best = ((s0, arc1), (s1, arc2))
                                best_len = 0.0 + arc1 + arc2
            else:
                best_len, best = _ccc(best_len, best, theta, c0x, c0y, m, g0, s0, k)
                # straight, then the final arc
                hx, hy = cos(theta), sin(theta)
                b = c0x * hx + c0y * hy
                disc = b * b - (c0x * c0x + c0y * c0y) + k * k
                if disc >= 0.0:
                    sq = sqrt(disc)
                    for t in (-b + sq, -b - sq):
                        if t < -_NEG or t >= best_len:
                            continue
                        c1x, c1y = c0x + t * hx, c0y + t * hy
                        arc = (s1 * (atan2(c1x, -c1y) - theta)) % TWO_PI
                        if arc > _WRAP_MAX:
                            arc = 0.0
                        if t + arc < best_len:
                            st = max(t, 0.0)
                            best = ((0.0, st), (s1, arc))
                            best_len = 0.0 + st + arc
        # start arc, then straight tangent to C at arrival
        if m > 0.0 and abs(s0 - rho) <= m:
            asn = math.asin(max(-1.0, min(1.0, (s0 - rho) / m)))
            for phi in (g0 - asn, g0 - math.pi + asn):
                hx, hy = cos(phi), sin(phi)
                straight = hx * (rho * hy - c0x) + hy * (-rho * hx - c0y)
                arc = (s0 * (phi - theta)) % TWO_PI
                if arc > _WRAP_MAX:
                    arc = 0.0
                if straight >= -_NEG and arc + straight < best_len:
                    st = max(straight, 0.0)
                    best = ((s0, arc), (0.0, st))
                    best_len = 0.0 + arc + st
    return best_len, best


def _ccc_candidate(
    best_len: float,
    best: Pieces,
    theta: float,
    c0x: float,
    c0y: float,
    cmx: float,
    cmy: float,
    c1x: float,
    c1y: float,
    s: float,
) -> Best:
    """The CCC candidate through these circle centres, if shorter than ``best_len``."""
    p1x, p1y = (c0x + cmx) / 2.0, (c0y + cmy) / 2.0
    p2x, p2y = (cmx + c1x) / 2.0, (cmy + c1y) / 2.0
    psi1 = math.atan2(-s * (c0x - p1x), s * (c0y - p1y))
    psi2 = math.atan2(-s * (c1x - p2x), s * (c1y - p2y))
    a1 = (s * (psi1 - theta)) % TWO_PI
    if a1 > _WRAP_MAX:
        a1 = 0.0
    a2 = (-s * (psi2 - psi1)) % TWO_PI
    if a2 > _WRAP_MAX:
        a2 = 0.0
    a3 = (s * (math.atan2(c1x, -c1y) - psi2)) % TWO_PI
    if a3 > _WRAP_MAX:
        a3 = 0.0
    if a1 + a2 + a3 < best_len:
        return 0.0 + a1 + a2 + a3, ((s, a1), (-s, a2), (s, a3))
    return best_len, best


def _ccc(
    best_len: float,
    best: Pieces,
    theta: float,
    c0x: float,
    c0y: float,
    m: float,
    g0: float,
    s: float,
    k: float,
) -> Best:
    """Bang-bang-bang, switching points on one line through O (see dubins._ccc), and the edge
    of the CCC domain (start and final circles 4 apart): the shortest of them and ``best``."""
    dk = k * k - m * m
    qb = -(32.0 * dk + 64.0 * (m * m - 1.0))
    disc = qb * qb - 768.0 * dk * dk
    if disc >= 0.0:
        sq = math.sqrt(disc)
        for big_w in ((-qb + sq) / 384.0, (-qb - sq) / 384.0):
            if not _TOL < big_w <= 1.0:
                continue
            w = math.sqrt(big_w)
            ta = (dk - 16.0 * big_w) / (8.0 * w)
            u_abs = math.sqrt(max(1.0 - big_w, 0.0))
            for tau in (1.0, -1.0):
                a = tau * ta
                for su in (1.0, -1.0):
                    u = su * u_abs
                    if abs(a * a + u * u - m * m) > 1e-7 * (1.0 + m * m):
                        continue
                    beta = g0 - math.atan2(u, a)
                    lx, ly = math.cos(beta), math.sin(beta)
                    p1 = a + tau * w
                    p2 = a + 3.0 * tau * w
                    cmx, cmy = 2.0 * p1 * lx - c0x, 2.0 * p1 * ly - c0y
                    c1x, c1y = 2.0 * p2 * lx - cmx, 2.0 * p2 * ly - cmy
                    best_len, best = _ccc_candidate(
                        best_len, best, theta, c0x, c0y, cmx, cmy, c1x, c1y, s
                    )
    if m > 0.0:
        a = (k * k - 16.0 + m * m) / (2.0 * m)
        h2 = k * k - a * a
        if h2 >= 0.0:
            h = math.sqrt(h2)
            ux, uy = c0x / m, c0y / m
            for sh in (1.0, -1.0):
                c1x = a * ux - sh * h * uy
                c1y = a * uy + sh * h * ux
                cmx, cmy = (c0x + c1x) / 2.0, (c0y + c1y) / 2.0
                best_len, best = _ccc_candidate(
                    best_len, best, theta, c0x, c0y, cmx, cmy, c1x, c1y, s
                )
    return best_len, best
