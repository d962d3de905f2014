"""The closed-form chi-square quantile equals scipy's (the test-time oracle) and inverts its CDF."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats  # type: ignore[import-untyped]

from companion.estimation import chi2

PROBS = [
    1e-150,  # dof 1: x ~ 1.6e-300, still a normal float
    1e-100,
    1e-12,
    1e-6,
    1e-3,
    0.01,
    0.05,
    0.1,
    0.25,
    math.nextafter(0.5, 0.0),
    0.5,
    math.nextafter(0.5, 1.0),
    0.75,
    0.9,
    0.95,
    0.99,
    0.999,
    0.9999,
    0.99999,
    0.9999999,
    1.0 - 1e-12,
    1.0 - 2.0**-53,
]


@pytest.mark.parametrize("dof", [*range(1, 11), 15, 30, 100])
def test_ppf_matches_scipy_and_round_trips(dof: int) -> None:
    rng = np.random.default_rng(dof)
    probs = PROBS + list(rng.uniform(0.0, 1.0, 40)) + list(1.0 - 10.0 ** -rng.uniform(1, 15, 20))
    for p in probs:
        x = chi2.ppf(p, dof)
        ref = float(scipy.stats.chi2.ppf(p, dof))
        assert x == pytest.approx(ref, rel=1e-12, abs=0.0), (p, dof)
        # Round trip on whichever tail is the smaller one (1 - p is exact for p >= 1/2).
        if p <= 0.5:
            assert chi2.cdf(x, dof) == pytest.approx(p, rel=1e-14, abs=0.0), (p, dof)
        else:
            assert chi2.sf(x, dof) == pytest.approx(1.0 - p, rel=1e-14, abs=0.0), (p, dof)
            assert chi2.cdf(x, dof) == pytest.approx(p, rel=0.0, abs=4e-16), (p, dof)


@pytest.mark.parametrize("dof", [1, 2, 3, 6, 7, 40])
def test_cdf_and_sf_match_scipy(dof: int) -> None:
    for x in [1e-200, 1e-8, 0.01, 0.5, 1.0, 3.0, dof, 2.0 * dof, 20.0, 60.0, 200.0]:
        assert chi2.cdf(x, dof) == pytest.approx(scipy.stats.chi2.cdf(x, dof), rel=1e-13)
        assert chi2.sf(x, dof) == pytest.approx(scipy.stats.chi2.sf(x, dof), rel=1e-13)


def test_known_closed_forms() -> None:
    # k = 2: F = 1 - e^(-x/2), so x = -2 ln(1 - p); k = 1: F = erf(sqrt(x/2)).
    for p in (1e-9, 0.3, 0.9, 0.9999, 0.9999999):
        assert chi2.ppf(p, 2) == pytest.approx(-2.0 * math.log1p(-p), rel=1e-14)
        assert math.erf(math.sqrt(chi2.ppf(p, 1) / 2.0)) == pytest.approx(p, rel=1e-14)
    assert chi2.cdf(0.0, 3) == 0.0 and chi2.cdf(-1.0, 3) == 0.0 and chi2.cdf(math.inf, 3) == 1.0
    assert chi2.sf(0.0, 3) == 1.0 and chi2.sf(math.inf, 3) == 0.0


def test_the_estimator_gates() -> None:
    assert chi2.ppf(0.9999, 3) == pytest.approx(21.107513466160444, rel=1e-14)
    assert chi2.ppf(0.9999, 6) == pytest.approx(27.85634123601417, rel=1e-14)


@pytest.mark.parametrize("prob", [0.0, 1.0, -0.1, 1.5, math.nan, math.inf, "0.5", None, True])
def test_ppf_refuses_a_bad_prob(prob: object) -> None:
    with pytest.raises(ValueError, match=r"prob must be a number in \(0, 1\), got "):
        chi2.ppf(prob, 3)  # type: ignore[arg-type]


@pytest.mark.parametrize("dof", [0, -3, 2.5, 3.0, True, "3", None, math.nan])
def test_refuses_a_bad_dof(dof: object) -> None:
    msg = f"dof must be a positive integer, got {dof!r}"
    with pytest.raises(ValueError, match=msg.replace("(", r"\(").replace(")", r"\)")):
        chi2.ppf(0.5, dof)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="dof must be a positive integer"):
        chi2.cdf(1.0, dof)  # type: ignore[arg-type]


def test_accepts_numpy_integers_and_refuses_a_nan_x() -> None:
    assert chi2.ppf(0.9, np.int64(4)) == chi2.ppf(0.9, 4)
    with pytest.raises(ValueError, match="x must be a number, got nan"):
        chi2.cdf(math.nan, 3)
    with pytest.raises(ValueError, match="x must be a number, got 'a'"):
        chi2.sf("a", 3)  # type: ignore[arg-type]
