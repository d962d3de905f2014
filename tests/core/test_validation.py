"""``finite_floats``, the 50 Hz step's vector check, gives ``finite_array``'s numbers and
refuses a vector it refuses with its message, naming the argument and its value (but for None,
which finite_array reads as NaN); and it refuses what is not a vector (a string, bytes, other
iterables, a scalar, a matrix), which finite_array may take."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.validation import finite_array, finite_floats

GOOD = [[1.0, -2.5, 3.0], (0, 1, 2), np.array([4.0, 5.0, 6.0]), np.array([7, 8, 9], dtype=np.int32)]
BAD = {
    "nan": [1.0, math.nan, 0.0],
    "inf": (math.inf, 0.0, 0.0),
    "array-inf": np.array([0.0, 0.0, -np.inf]),
    "text-entry": ["a", 1.0, 2.0],
    "none-entry": [None, 1.0, 2.0],
    "matrix": [[1.0, 2.0], [3.0, 4.0]],
    "str": "12",
    "bytes": b"ab",
    "generator": (x for x in (1.0, 2.0, 3.0)),
    "dict": {1.0: 0, 2.0: 0, 3.0: 0},
    "scalar": 3.0,
}


@pytest.mark.parametrize("value", GOOD, ids=repr)
def test_the_same_numbers_as_finite_array(value: object) -> None:
    got = finite_floats("vel_enu_m_s", value)  # type: ignore[arg-type]
    assert all(type(x) is float for x in got)
    assert got == finite_array("vel_enu_m_s", value).tolist()  # type: ignore[arg-type]


@pytest.mark.parametrize("value", BAD.values(), ids=BAD.keys())
def test_the_same_refusals_naming_the_argument(value: object) -> None:
    with pytest.raises(ValueError, match=r"^vel_enu_m_s must be") as got:
        finite_floats("vel_enu_m_s", value)  # type: ignore[arg-type]
    assert str(got.value).endswith(f"got {value!r}")
    if isinstance(value, list | tuple | np.ndarray) and np.asarray(value, dtype=object).ndim == 1:
        if None in value:
            return  # finite_array reads None as NaN: "must be finite"
        with pytest.raises(ValueError) as want:
            finite_array("vel_enu_m_s", value)  # type: ignore[arg-type]
        assert str(got.value) == str(want.value)
