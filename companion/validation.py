"""Argument checks shared by the pure core: every refusal names the argument and its value."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

Direction = Literal["ccw", "cw"]


def finite(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise ``ValueError`` naming ``name`` if it is not finite."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return v


def positive(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise ``ValueError`` unless it is finite and > 0."""
    v = finite(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return v


def finite_array(
    name: str, value: ArrayLike, shape: tuple[int, ...] | None = None
) -> NDArray[np.float64]:
    """``value`` as a float64 array; ``ValueError`` on a wrong shape or a non-finite entry."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers, got {value!r}") from None
    if shape is not None and a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return a


def finite_floats(name: str, value: ArrayLike) -> list[float]:
    """A vector (a list, tuple or 1-D array) as floats, refused as ``finite_array`` refuses it,
    naming ``name`` and the value (None as "an array of numbers", where finite_array reads it
    as NaN); a string, bytes or any other iterable too. For a 50 Hz step: on a 3-vector 1.2 us
    against finite_array's 1.9, and none of numpy's reduction wrappers touched."""
    if isinstance(value, str | bytes | bytearray) or not isinstance(value, Sequence | np.ndarray):
        raise ValueError(f"{name} must be an array of numbers, got {value!r}")
    try:
        out = [float(x) for x in value]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers, got {value!r}") from None
    for x in out:
        if not math.isfinite(x):
            raise ValueError(f"{name} must be finite, got {value!r}")
    return out


def direction_sign(direction: str) -> float:
    """+1.0 for a counter-clockwise circle (the paper's C), -1.0 for clockwise (its mirror)."""
    if direction == "ccw":
        return 1.0
    if direction == "cw":
        return -1.0
    raise ValueError(f"direction must be 'ccw' or 'cw', got {direction!r}")


def circle_radius(radius_m: float, circle_radius_m: float | None) -> float:
    """The orbit radius R: ``radius_m`` (the paper's case) unless a wider circle is asked for."""
    r = positive("radius_m", radius_m)
    if circle_radius_m is None:
        return r
    big_r = positive("circle_radius_m", circle_radius_m)
    if big_r < r:
        raise ValueError(
            f"circle_radius_m must be >= radius_m ({r!r}, the minimum turning radius), "
            f"got {circle_radius_m!r}"
        )
    return big_r
