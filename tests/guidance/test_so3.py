"""SO(3) helpers: hat vs the cross product, exp vs its power series, Jl vs a quadrature."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.geometry.so3 import (
    exp_so3,
    hat,
    is_rotation,
    left_jacobian_so3,
    orthonormality_error,
    rodrigues_coefficients,
)

RNG = np.random.default_rng(20261212)


def _expm_series(k: np.ndarray, terms: int = 60) -> np.ndarray:
    out = np.eye(3)
    term = np.eye(3)
    for n in range(1, terms):
        term = term @ k / n
        out = out + term
    return out


def test_hat_is_cross_product_and_gives_the_papers_j_matrices() -> None:
    for _ in range(20):
        w, v = RNG.normal(size=3), RNG.normal(size=3)
        np.testing.assert_allclose(hat(w) @ v, np.cross(w, v), atol=1e-15)
    j1 = np.array([[0, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=float)
    j2 = np.array([[0, 0, 1], [0, 0, 0], [-1, 0, 0]], dtype=float)
    j3 = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 0]], dtype=float)
    np.testing.assert_array_equal(hat([1, 0, 0]), j1)
    np.testing.assert_array_equal(hat([0, 1, 0]), j2)
    np.testing.assert_array_equal(hat([0, 0, 1]), j3)
    # eq. 2.6: [J1, J2] = J3, [J2, J3] = J1, [J3, J1] = J2
    np.testing.assert_array_equal(j1 @ j2 - j2 @ j1, j3)
    np.testing.assert_array_equal(j2 @ j3 - j3 @ j2, j1)
    np.testing.assert_array_equal(j3 @ j1 - j1 @ j3, j2)


@pytest.mark.parametrize("scale", [1e-9, 1e-5, 1e-4, 2e-4, 0.3, 1.0, 3.0])
def test_exp_matches_the_power_series(scale: float) -> None:
    for _ in range(10):
        w = RNG.normal(size=3) * scale
        # the series itself rounds at about eps x its largest term, ~|w|^4 / 24
        atol = 2e-15 * max(1.0, float(w @ w) ** 2 / 24.0)
        np.testing.assert_allclose(exp_so3(w), _expm_series(hat(w)), atol=atol, rtol=0)


def test_exp_of_a_z_rotation_is_the_heading_matrix() -> None:
    th = 0.7
    expected = np.array(
        [[math.cos(th), -math.sin(th), 0], [math.sin(th), math.cos(th), 0], [0, 0, 1]]
    )
    np.testing.assert_allclose(exp_so3([0, 0, th]), expected, atol=1e-15)


@pytest.mark.parametrize("scale", [1e-6, 1e-4, 0.5, 2.5])
def test_left_jacobian_is_the_integral_of_exp(scale: float) -> None:
    w = RNG.normal(size=3) * scale
    s = np.linspace(0.0, 1.0, 201)
    vals = np.array([exp_so3(si * w) for si in s])
    # composite Simpson on 200 intervals
    weights = np.ones_like(s)
    weights[1:-1:2], weights[2:-1:2] = 4.0, 2.0
    integral = np.tensordot(weights, vals, axes=1) / (3.0 * 200)
    np.testing.assert_allclose(left_jacobian_so3(w), integral, atol=1e-10)


@pytest.mark.parametrize("t", [1e-8, 1e-4, 2e-4, 1e-2, 0.4999, 0.5, 0.5001, 1.0, 3.0])
def test_rodrigues_coefficients_agree_with_high_precision(t: float) -> None:
    from fractions import Fraction

    # exact Taylor sums in rationals, 40 terms: independent of the float formulas
    x = Fraction(t)
    sin_over_t = sum(
        Fraction((-1) ** k, math.factorial(2 * k + 1)) * x ** (2 * k) for k in range(40)
    )
    one_minus_cos = sum(
        Fraction((-1) ** k, math.factorial(2 * k + 2)) * x ** (2 * k) for k in range(40)
    )
    t_minus_sin = sum(
        Fraction((-1) ** k, math.factorial(2 * k + 3)) * x ** (2 * k) for k in range(40)
    )
    exact = [float(sin_over_t), float(one_minus_cos), float(t_minus_sin)]
    np.testing.assert_allclose(rodrigues_coefficients(t), exact, rtol=5e-15, atol=0)


def test_exp_products_stay_orthonormal() -> None:
    r = np.eye(3)
    for _ in range(2000):
        r = r @ exp_so3(RNG.normal(size=3))
    assert orthonormality_error(r) < 1e-12
    assert is_rotation(r, 1e-12)


def test_is_rotation_rejects_non_rotations() -> None:
    assert is_rotation(np.eye(3))
    assert not is_rotation(np.diag([1.0, 1.0, -1.0]))  # a reflection
    assert not is_rotation(np.eye(3) * (1 + 1e-6), tol=1e-9)
    assert is_rotation(np.eye(3) * (1 + 1e-6), tol=1e-5)
    assert not is_rotation(np.eye(2))
    assert not is_rotation([[np.nan, 0, 0], [0, 1, 0], [0, 0, 1]])
    assert not is_rotation("not a matrix")


@pytest.mark.parametrize("bad", [[1.0, 2.0], [np.nan, 0, 0], [np.inf, 0, 0], "abc"])
def test_bad_rotation_vectors_name_the_argument(bad: object) -> None:
    with pytest.raises(ValueError, match="w"):
        exp_so3(bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="w"):
        hat(bad)  # type: ignore[arg-type]
