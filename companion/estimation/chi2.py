"""Chi-square distribution for integer degrees of freedom, in closed form (no scipy at run time).

The estimator needs only the gate ``ppf(prob, 3)`` and ``ppf(prob, 6)``, once, at start-up;
importing ``scipy.stats`` for it cost about 2 s of start-up (issue 12 §4).

With ``t = x / 2`` and ``a = k / 2``, the chi-square CDF with k degrees of freedom is the
regularised lower incomplete gamma function, ``F_k(x) = P(a, t)`` (Abramowitz & Stegun 26.4.19),
and the survival function is ``Q(a, t) = 1 - P(a, t)``. Integrating ``Gamma(a + 1, t)`` by parts
gives ``Q(a + 1, t) = Q(a, t) + t^a e^-t / Gamma(a + 1)`` (A&S 6.5.21, 6.5.22); starting it from
``Q(1, t) = e^-t`` (even k) or ``Q(1/2, t) = erfc(sqrt t)`` (odd k) gives, for k = 2m and
k = 2m + 1 (A&S 26.4.21, 26.4.4)::

    even k:  Q = e^-t sum_{j=0}^{m-1} t^j / j!
    odd k:   Q = erfc(sqrt t) + e^-t sum_{j=0}^{m-1} t^(j+1/2) / Gamma(j + 3/2)

so ``F_k(x) = 1 - Q``, i.e. ``1 - e^-t sum t^j / j!`` and ``erf(sqrt t) - e^-t sum t^(j+1/2) /
Gamma(j + 3/2)``. Every term is positive, so Q keeps its relative accuracy far into the upper
tail (the gate lives at 1 - 1e-4 and beyond). In the lower tail ``1 - Q`` cancels; there the
same identity continued to infinity is used instead: since ``e^t = sum_j t^j / j!`` and
``erf(sqrt t) = e^-t sum_{j>=0} t^(j+1/2) / Gamma(j + 3/2)`` (A&S 7.1.6), the finite sums above
are the heads of series whose tails are P itself::

    P(a, t) = e^-t sum_{n>=0} t^(a+n) / Gamma(a + n + 1)      (a = m or m + 1/2)

also all positive terms, each the previous times ``t / (a + n)``.

``ppf`` inverts whichever of P and Q is the smaller probability (``1 - prob`` is exact for
``prob >= 1/2``) with Newton's method on its logarithm, which is nearly linear in ``ln t`` (lower
tail: ``P ~ t^a``) or in ``t`` (upper tail: ``ln Q ~ -t``), kept inside a bracket that shrinks
every step and falls back to bisection when Newton leaves it. For dof <= 100 and prob from
1e-150 to 1 - 2^-53 it agrees with ``scipy.stats.chi2.ppf`` to about 4e-14 relative, and
``cdf(ppf(p))`` returns p to a few ulps (``tests/estimation/test_chi2.py``); beyond dof ~ 340
the start term goes through ``lgamma`` and the round trip degrades to ~1e-13 (1e-10 at 1e5).
"""

from __future__ import annotations

import math
import numbers

_EPS = 2.220446049250313e-16
_TINY = 2.2250738585072014e-308  # smallest normal float
_MAX_ITER = 200


def _check_dof(dof: object) -> int:
    if isinstance(dof, bool) or not isinstance(dof, numbers.Integral) or int(dof) < 1:
        raise ValueError(f"dof must be a positive integer, got {dof!r}")
    return int(dof)


def _check_x(x: float) -> float:
    if isinstance(x, bool) or not isinstance(x, numbers.Real) or math.isnan(x):
        raise ValueError(f"x must be a number, got {x!r}")
    return float(x)


def _term(a: float, t: float) -> float:
    """t^a e^-t / Gamma(a + 1) (t > 0), the term the recurrences start from.

    As a product while its factors are normal floats: each is then correct to an ulp or so,
    whereas exp of the log form carries the rounding of an argument of size ~t (1e-13 at
    t ~ 500). The log form is the fallback where the product would under- or overflow.
    """
    la = a * math.log(t)
    if a < 170.0 and abs(la) < 700.0 and t < 700.0:
        v = t**a * math.exp(-t) / math.gamma(a + 1.0)
        if v >= _TINY:  # a normal float: no digits lost to gradual underflow
            return v
    return math.exp(la - t - math.lgamma(a + 1.0))


def _upper_closed(k: int, t: float) -> float:
    """Q(k/2, t) from the finite sum (accurate for t >= k/2 - 1, where its terms grow with j)."""
    m = k // 2
    half = 0.5 if k % 2 else 0.0
    s = 0.0
    if m > 0:
        # Largest term first (j = m - 1), then down: term_{j-1} = term_j (j + half) / t.
        term = _term(m - 1 + half, t)
        for j in range(m - 1, -1, -1):
            s += term
            term *= (j + half) / t
    return s + (math.erfc(math.sqrt(t)) if k % 2 else 0.0)


def _lower_series(k: int, t: float) -> float:
    """P(k/2, t) from the convergent series (accurate for t <= k/2 + 1, where it converges fast)."""
    a = 0.5 * k
    term = _term(a, t)
    s = 0.0
    n = 1
    while term > _EPS * 0.25 * s:
        s += term
        term *= t / (a + n)
        n += 1
    return s


def _lower_upper(k: int, t: float) -> tuple[float, float]:
    """(P, Q) at t > 0, each from the form that is accurate for it."""
    if t <= 0.5 * k + 1.0:
        p = _lower_series(k, t)
        return p, 1.0 - p
    q = _upper_closed(k, t)
    return 1.0 - q, q


def _tails(x: float, dof: int) -> tuple[float, float]:
    """(P(X <= x), P(X > x)) after the argument checks, the infinite and non-positive x too."""
    k, v = _check_dof(dof), _check_x(x)
    if v <= 0.0:
        return 0.0, 1.0
    if math.isinf(v):
        return 1.0, 0.0
    return _lower_upper(k, 0.5 * v)


def cdf(x: float, dof: int) -> float:
    """P(X <= x) for X chi-square with ``dof`` degrees of freedom (0 for x <= 0)."""
    return _tails(x, dof)[0]


def sf(x: float, dof: int) -> float:
    """P(X > x), the survival function, with its relative accuracy in the upper tail."""
    return _tails(x, dof)[1]


def ppf(prob: float, dof: int) -> float:
    """The x with ``cdf(x, dof) == prob``: the chi-square quantile, prob in (0, 1), dof >= 1.

    Raises ``ValueError`` naming the argument and its value when prob is not a number strictly
    between 0 and 1 or dof is not a positive integer.
    """
    k = _check_dof(dof)
    real = isinstance(prob, numbers.Real) and not isinstance(prob, bool)
    if not (real and 0.0 < prob < 1.0):  # also refuses NaN
        raise ValueError(f"prob must be a number in (0, 1), got {prob!r}")
    p = float(prob)
    a = 0.5 * k
    upper = p > 0.5
    target = 1.0 - p if upper else p  # 1 - p is exact for p >= 1/2
    sign = -1.0 if upper else 1.0

    def h(t: float) -> tuple[float, float]:
        """(h, dh/dt) with h = +-ln(tail(t) / target) increasing in t; tail = Q or P."""
        lo_p, up_q = _lower_upper(k, t)
        tail = up_q if upper else lo_p
        if tail <= 0.0:  # underflow: t is far beyond the root, on the side h says
            return -sign * math.inf, 0.0
        dens_t = _term(a, t) * a / t  # density of t: t^(a-1) e^-t / Gamma(a)
        # ln(tail / target), not ln tail - ln target: at 1e-300 the logs' own ulp is 1e-13.
        return sign * math.log(tail / target), dens_t / tail

    # Newton in t on h (upper tail, ln Q ~ -t) or in u = ln t (lower tail, ln P ~ a ln t),
    # kept inside the bracket lo < root < hi, which every evaluation shrinks.
    t = max(a, 0.5)
    lo, hi = 0.0, math.inf
    for _ in range(_MAX_ITER):
        val, der = h(t)
        if val == 0.0:
            return 2.0 * t
        if val < 0.0:
            lo = t
        else:
            hi = t
        new = math.nan
        if der > 0.0 and math.isfinite(val):
            new = t - val / der if upper else t * math.exp(-val / (t * der))
            if abs(new - t) <= 4.0 * _EPS * t:  # converged (the step may round to t itself)
                return 2.0 * new
        if not lo < new < hi:  # Newton left the bracket (or could not step): bisect
            if math.isinf(hi):
                new = 2.0 * lo + 1.0
            elif lo == 0.0:  # towards 0 by decades: the lower-tail root can be ~1e-300
                new = 1e-10 * hi
            else:  # in ln t for the lower tail, in t for the upper one
                new = 0.5 * (lo + hi) if upper else math.sqrt(lo) * math.sqrt(hi)
            if not lo < new < hi:  # the bracket is down to adjacent floats
                return 2.0 * t
        t = new
    raise ArithmeticError(f"chi-square ppf did not converge for prob={prob!r}, dof={dof!r}")
