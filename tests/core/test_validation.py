"""``finite_floats``, the 50 Hz step's vector check, gives ``finite_array``'s numbers and
refuses what it refuses, naming the argument and its value (with the same message but for None,
which finite_array reads as NaN)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.validation import finite_array, finite_floats

GOOD = [[1.0, -2.5, 3.0], (0, 1, 2), np.array([4.0, 5.0, 6.0]), np.array([7, 8, 9], dtype=np.int32)]
BAD = [
    [1.0, math.nan, 0.0],
    (math.inf, 0.0, 0.0),
    np.array([0.0, 0.0, -np.inf]),
    ["a", 1.0, 2.0],
    [None, 1.0, 2.0],
    [[1.0, 2.0], [3.0, 4.0]],
]


@pytest.mark.parametrize("value", GOOD, ids=repr)
def test_the_same_numbers_as_finite_array(value: object) -> None:
    got = finite_floats("vel_enu_m_s", value)  # type: ignore[arg-type]
    assert all(type(x) is float for x in got)
    assert got == finite_array("vel_enu_m_s", value).tolist()  # type: ignore[arg-type]


@pytest.mark.parametrize("value", BAD, ids=repr)
def test_the_same_refusals_naming_the_argument(value: object) -> None:
    with pytest.raises(ValueError, match=r"^vel_enu_m_s must be") as got:
        finite_floats("vel_enu_m_s", value)  # type: ignore[arg-type]
    assert str(got.value).endswith(f"got {value!r}")
    if np.asarray(value, dtype=object).ndim == 1 and None not in value:  # type: ignore[operator]
        # (finite_array takes a matrix whole, and None as NaN: "must be finite")
        with pytest.raises(ValueError) as want:
            finite_array("vel_enu_m_s", value)  # type: ignore[arg-type]
        assert str(got.value) == str(want.value)
