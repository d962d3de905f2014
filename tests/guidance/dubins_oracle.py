"""Independent minimum-time oracle: min over arrival points phi of a point-to-point Dubins length.

Units r = 1, V = 1.  The arrival set on the rho-circle (counter-clockwise) is the configurations
(rho sin phi, -rho cos phi, phi).  The method is unrelated to the planner's (closed-form extremal
families): the six-word Dubins length (LaValle's alpha/beta form, as in OMPL's
``DubinsStateSpace``) is sampled densely in phi, then each good sampled minimum is refined by a
grid zoom (17 samples, spacing / 4 per level, down to 1e-11 rad), which converges on the kinks
(arrival along a tangent, end of a word's domain) as on smooth minima.  Vectorised over states.

Why not OMPL's own ``distance`` for the refinement: OMPL 2.x accepts a word whose straight length
squared is down to -1e-7 (taking the straight as 0) and snaps arcs within 1e-7 of 0, so near the
end of a word's domain -- exactly where bang-bang optima sit -- it returns lengths of paths that
miss the goal by ~1e-6 and are up to ~1e-7 shorter than any real path.  This evaluator is OMPL's
algorithm with a rounding-level tolerance (1e-12) instead; :class:`OmplDubins` is kept to
cross-check it (tests).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from ompl import base as ob

Array = NDArray[np.float64]
TWO_PI = 2.0 * math.pi
# A word is used where its straight length squared is >= -1e-12 (taken as 0), or its CCC cosine
# within 1e-12 of [-1, 1]: an exact boundary value (a bang-bang optimum has straight length 0)
# comes out of the formulas a rounding error below 0.  OMPL's -1e-7 is far wider (see above).
_ROUND = 1e-12


def _mod(a: Array) -> Array:
    m = np.mod(a, TWO_PI)
    return np.where(m > TWO_PI - 1e-12, 0.0, m)


def dubins_length(x0: Array, y0: Array, t0: Array, x1: Array, y1: Array, t1: Array) -> Array:
    """Shortest Dubins length (turning radius 1); a word is used only where it exists (to
    rounding)."""
    dx, dy = x1 - x0, y1 - y0
    d = np.hypot(dx, dy)
    th = np.arctan2(dy, dx)
    a = _mod(t0 - th)
    b = _mod(t1 - th)
    sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
    cab = ca * cb + sa * sb
    best = np.full(np.broadcast(x0, x1).shape, np.inf)
    with np.errstate(invalid="ignore"):
        # LSL
        p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sa - sb)
        w = np.arctan2(cb - ca, d + sa - sb)
        best = np.minimum(
            best,
            np.where(
                p2 >= -_ROUND, _mod(w - a) + np.sqrt(np.maximum(p2, 0.0)) + _mod(b - w), np.inf
            ),
        )
        # RSR
        p2 = 2.0 + d * d - 2.0 * cab + 2.0 * d * (sb - sa)
        w = np.arctan2(ca - cb, d - sa + sb)
        best = np.minimum(
            best,
            np.where(
                p2 >= -_ROUND, _mod(a - w) + np.sqrt(np.maximum(p2, 0.0)) + _mod(w - b), np.inf
            ),
        )
        # LSR
        p2 = -2.0 + d * d + 2.0 * cab + 2.0 * d * (sa + sb)
        p = np.sqrt(np.maximum(p2, 0.0))
        w = np.arctan2(-ca - cb, d + sa + sb) - np.arctan2(-2.0, p)
        best = np.minimum(best, np.where(p2 >= -_ROUND, _mod(w - a) + p + _mod(w - b), np.inf))
        # RSL
        p2 = d * d - 2.0 + 2.0 * cab - 2.0 * d * (sa + sb)
        p = np.sqrt(np.maximum(p2, 0.0))
        w = np.arctan2(ca + cb, d - sa - sb) - np.arctan2(2.0, p)
        best = np.minimum(best, np.where(p2 >= -_ROUND, _mod(a - w) + p + _mod(b - w), np.inf))
        # RLR
        c = (6.0 - d * d + 2.0 * cab + 2.0 * d * (sa - sb)) / 8.0
        p = TWO_PI - np.arccos(np.clip(c, -1.0, 1.0))
        w = np.arctan2(ca - cb, d - sa + sb)
        t = _mod(a - w + 0.5 * p)
        q = _mod(a - b - t + p)
        best = np.minimum(best, np.where(np.abs(c) <= 1.0 + _ROUND, t + p + q, np.inf))
        # LRL
        c = (6.0 - d * d + 2.0 * cab - 2.0 * d * (sa - sb)) / 8.0
        p = TWO_PI - np.arccos(np.clip(c, -1.0, 1.0))
        w = np.arctan2(cb - ca, d + sa - sb)
        t = _mod(w - a + 0.5 * p)
        q = _mod(b - a - t + p)
        best = np.minimum(best, np.where(np.abs(c) <= 1.0 + _ROUND, t + p + q, np.inf))
    same = (d < 1e-15) & (np.abs(np.angle(np.exp(1j * (t1 - t0)))) < 1e-15)
    return np.where(same, 0.0, best)


def to_circle(x: Array, y: Array, theta: Array, rho: float, phi: Array) -> Array:
    """Dubins length from each state (column) to each arrival point phi (same shape)."""
    return dubins_length(x, y, theta, rho * np.sin(phi), -rho * np.cos(phi), phi)


def min_time(
    x: Array,
    y: Array,
    theta: Array,
    rho: float,
    seeds: Array | None = None,
    chunk: int = 256,
) -> tuple[Array, Array]:
    """(minimum times, arrival phi) for states (N,), in chunks to bound memory.

    ``seeds`` (N,), optional: one more arrival point per state whose Dubins length is computed
    by this module's evaluator and taken into the minimum.  Within ~1e-9 r of C the minimum
    sits in a dip of the length along phi narrower than any affordable sampling; seeding with
    the planner's arrival point checks the planner's value independently there (a feasible
    path of that length exists) while the search over all phi still fails the comparison if
    anything shorter exists where it looks."""
    x, y, theta = (np.ravel(np.asarray(v, dtype=np.float64)) for v in (x, y, theta))
    out = [
        _min_time(x[i : i + chunk], y[i : i + chunk], theta[i : i + chunk], rho)
        for i in range(0, x.shape[0], chunk)
    ]
    best = np.concatenate([o[0] for o in out])
    best_phi = np.concatenate([o[1] for o in out])
    if seeds is not None:
        seeds = np.ravel(np.asarray(seeds, dtype=np.float64))
        v = to_circle(x, y, theta, rho, seeds)
        better = v < best
        best = np.where(better, v, best)
        best_phi = np.where(better, np.mod(seeds, TWO_PI), best_phi)
    return best, best_phi


def _min_time(
    x: Array,
    y: Array,
    theta: Array,
    rho: float,
    samples: int = 1440,
    refine: int = 3,
    margin: float = 0.1,
) -> tuple[Array, Array]:
    """(minimum times, arrival phi) for states (N,): dense sampling, then grid zoom."""
    x, y, theta = (np.asarray(v, dtype=np.float64)[:, None] for v in (x, y, theta))
    step = TWO_PI / samples
    phis = np.arange(samples) * step
    f = to_circle(x, y, theta, rho, phis[None, :])
    is_min = (f <= np.roll(f, 1, axis=1)) & (f <= np.roll(f, -1, axis=1)) & np.isfinite(f)
    order = np.argsort(np.where(is_min, f, np.inf), axis=1)[:, :refine]
    rows = np.arange(f.shape[0])[:, None]
    cand_f = np.where(is_min[rows, order], f[rows, order], np.inf)
    worth = cand_f <= cand_f[:, :1] + margin
    best = np.min(f, axis=1)
    best_phi = phis[np.argmin(f, axis=1)]
    # zoom on the (state, minimum) pairs worth refining only
    rows_w, cols_w = np.nonzero(worth)
    xs, ys, ts = x[rows_w, 0][:, None], y[rows_w, 0][:, None], theta[rows_w, 0][:, None]
    centre = phis[order[rows_w, cols_w]]
    ks = np.arange(-8, 9)[None, :]
    h = step / 4.0
    while h > 1e-11:
        grid = centre[:, None] + ks * h
        v = to_circle(xs, ys, ts, rho, grid)
        centre = grid[np.arange(grid.shape[0]), np.argmin(v, axis=1)]
        h /= 4.0
    v = to_circle(xs[:, 0], ys[:, 0], ts[:, 0], rho, centre)
    refined = np.full(worth.shape, np.inf)
    refined[rows_w, cols_w] = v
    at = np.zeros(worth.shape)
    at[rows_w, cols_w] = centre
    j = np.argmin(refined, axis=1)
    r_best = refined[np.arange(refined.shape[0]), j]
    better = r_best < best
    best = np.where(better, r_best, best)
    best_phi = np.where(better, at[np.arange(at.shape[0]), j], best_phi)
    return best, np.mod(best_phi, TWO_PI)


class OmplDubins:
    """OMPL's ``DubinsStateSpace`` (turning radius 1): distance and the miss of its own path."""

    def __init__(self) -> None:
        self.space = ob.DubinsStateSpace(1.0)
        self._a = self.space.allocState()
        self._b = self.space.allocState()
        self._e = self.space.allocState()

    def distance(
        self, x0: float, y0: float, t0: float, x1: float, y1: float, t1: float
    ) -> tuple[float, float]:
        """(OMPL distance, how far OMPL's own path ends from the goal)."""
        a, b, e = self._a, self._b, self._e
        a.setX(x0)
        a.setY(y0)
        a.setYaw(t0)
        b.setX(x1)
        b.setY(y1)
        b.setYaw(t1)
        d = float(self.space.distance(a, b))
        self.space.interpolate(a, b, 1.0 - 1e-13, e)
        miss = math.hypot(e.getX() - x1, e.getY() - y1)
        miss += abs(math.remainder(e.getYaw() - t1, TWO_PI))
        return d, miss
