"""Rotations on SO(3): skew matrix, exponential map, left Jacobian, orthonormality check.

Paper §2.2, eq. 2.5: R' = R Omega with Omega = hat(u) = u1 J1 + u2 J2 + u3 J3. Holding the body
rates u constant over a step h, R(t + h) = R(t) exp(h hat(u)) exactly, and
X(t + h) = X(t) + V R(t) Jl(h u) h e1 with Jl the left Jacobian of SO(3); multiplying by exact
exponentials keeps R on SO(3) to rounding instead of drifting off as summed increments do.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.validation import finite_array

# Below this angle (rad) (t - sin t) / t^3 uses its Taylor series (truncation error < 2e-16
# there); the closed form loses digits to cancellation at small angles.
_SERIES_ANGLE_RAD = 0.5


def hat(w: ArrayLike) -> NDArray[np.float64]:
    """Skew matrix of ``w`` (3,): hat(w) @ v == cross(w, v); hat(e_i) = J_i of paper §2.2."""
    v = finite_array("w", w, (3,))
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]], dtype=np.float64)


def rodrigues_coefficients(angle_rad: float) -> tuple[float, float, float]:
    """(sin t / t, (1 - cos t) / t^2, (t - sin t) / t^3) at t = ``angle_rad`` >= 0, to rounding.

    (1 - cos t) / t^2 is evaluated as sinc(t/2)^2 / 2, which has no cancellation.
    """
    t = angle_rad
    half = 0.5 * t
    sinc_half = 1.0 - half * half / 6.0 if half < 1e-4 else math.sin(half) / half
    a = 1.0 - t * t / 6.0 if t < 1e-4 else math.sin(t) / t
    b = 0.5 * sinc_half * sinc_half
    if t < _SERIES_ANGLE_RAD:
        t2 = t * t
        c = 1.0 / 6.0 + t2 * (
            -1.0 / 120.0
            + t2
            * (1.0 / 5040.0 + t2 * (-1.0 / 362880.0 + t2 * (1.0 / 39916800.0 - t2 / 6227020800.0)))
        )
    else:
        c = (t - math.sin(t)) / (t * t * t)
    return a, b, c


def exp_so3(w: ArrayLike) -> NDArray[np.float64]:
    """Rotation exp(hat(w)) for a rotation vector ``w`` (3,) in rad (Rodrigues' formula)."""
    v = finite_array("w", w, (3,))
    a, b, _ = rodrigues_coefficients(math.sqrt(float(v @ v)))
    k = hat(v)
    return np.eye(3) + a * k + b * (k @ k)


def left_jacobian_so3(w: ArrayLike) -> NDArray[np.float64]:
    """Left Jacobian Jl(w) = integral_0^1 exp(s hat(w)) ds, so X' = R e1 integrates exactly."""
    v = finite_array("w", w, (3,))
    _, b, c = rodrigues_coefficients(math.sqrt(float(v @ v)))
    k = hat(v)
    return np.eye(3) + b * k + c * (k @ k)


def is_rotation(r: ArrayLike, tol: float = 1e-9) -> bool:
    """True if ``r`` is a finite 3x3 matrix with max|r^T r - I| <= ``tol`` and det(r) > 0."""
    try:
        m = np.asarray(r, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    if m.shape != (3, 3) or not np.all(np.isfinite(m)):
        return False
    err = float(np.max(np.abs(m.T @ m - np.eye(3))))
    return err <= tol and float(np.linalg.det(m)) > 0.0


def orthonormality_error(r: ArrayLike) -> float:
    """max|r^T r - I| of a 3x3 matrix ``r``: how far rounding has pushed it off SO(3)."""
    m = finite_array("r", r, (3, 3))
    return float(np.max(np.abs(m.T @ m - np.eye(3))))
