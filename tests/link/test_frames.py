"""Frames and geodesy: round trips and the conventions of docs/design.md "Conventions"."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest

from companion.geometry import frames as F
from companion.geometry.geodesy import LocalFrame

RNG = np.random.default_rng(6)


def test_ned_enu_round_trip_and_axes() -> None:
    v = RNG.normal(size=3) * 100
    assert np.allclose(F.enu_to_ned(F.ned_to_enu(v)), v)
    # north 1, east 2, down 3 -> east 2, north 1, up -3
    assert np.allclose(F.ned_to_enu([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])


@pytest.mark.parametrize(
    ("yaw_ned", "heading"),
    [(0.0, math.pi / 2), (math.pi / 2, 0.0), (math.pi, -math.pi / 2), (-math.pi / 2, math.pi)],
)
def test_heading_from_yaw(yaw_ned: float, heading: float) -> None:
    assert F.yaw_ned_to_heading(yaw_ned) == pytest.approx(heading)
    assert F.wrap_pi(F.heading_to_yaw_ned(heading) - yaw_ned) == pytest.approx(0.0, abs=1e-12)


def test_wrap_pi_range() -> None:
    for a in np.linspace(-20, 20, 401):
        w = F.wrap_pi(float(a))
        assert -math.pi < w <= math.pi
        assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
        assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)
    assert F.wrap_pi(-math.pi) == pytest.approx(math.pi)


def test_body_rates_flu_frd() -> None:
    assert np.allclose(F.flu_to_frd([0.1, 0.2, 0.3]), [0.1, -0.2, -0.3])
    w = RNG.normal(size=3)
    assert np.allclose(F.frd_to_flu(F.flu_to_frd(w)), w)


def test_heading_rate_is_the_euler_yaw_rate_of_the_body_rates() -> None:
    # An attitude moving along random Euler angle rates: its body rates (R^T dR/dt, central
    # differences) through the closed form give minus the yaw angle's own rate.
    h = 1e-6
    for _ in range(200):
        a0 = RNG.uniform([-1.2, -1.3, -3.0], [1.2, 1.3, 3.0])
        rates = RNG.normal(size=3)

        def at(t: float, a0: np.ndarray = a0, rates: np.ndarray = rates) -> np.ndarray:
            roll, pitch, yaw = a0 + rates * t
            return F.quat_to_matrix(F.euler_ned_to_quat(roll, pitch, yaw))

        omega = at(0.0).T @ (at(h) - at(-h)) / (2.0 * h)  # skew: [[0,-r,q],[r,0,-p],[-q,p,0]]
        q, r = omega[0, 2], omega[1, 0]
        got = F.heading_rate_from_body_rates(a0[0], a0[1], q, r)
        assert got == pytest.approx(-rates[2], abs=1e-6 / math.cos(a0[1]))
    # a coordinated level turn to the right: yaw rate r, heading falls at r
    assert F.heading_rate_from_body_rates(0.0, 0.0, 0.0, 0.25) == -0.25
    assert F.heading_rate_from_body_rates(0.3, math.pi / 2, 1.0, 1.0) == 0.0  # yaw undefined


def _random_quat() -> np.ndarray:
    q = RNG.normal(size=4)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def test_quaternion_matrix_round_trip() -> None:
    for _ in range(50):
        q = _random_quat()
        r = F.quat_to_matrix(q)
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)
        assert np.allclose(F.matrix_to_quat(r), q, atol=1e-12)
        b2e = F.quat_ned_frd_to_body_to_enu(q)
        assert np.linalg.det(b2e) == pytest.approx(1.0)
        assert np.allclose(F.body_to_enu_to_quat_ned_frd(b2e), q, atol=1e-12)


def test_euler_round_trip() -> None:
    for roll, pitch, yaw in RNG.uniform([-3, -1.5, -3], [3, 1.5, 3], size=(30, 3)):
        got = F.quat_to_euler_ned(F.euler_ned_to_quat(roll, pitch, yaw))
        assert np.allclose(got, (roll, pitch, yaw), atol=1e-9)


def test_attitude_to_enu_axes_meaning() -> None:
    # Level, nose north-east (yaw 45 deg): body x points (e, n) = (cos45, sin45), body z up.
    r = F.quat_ned_frd_to_body_to_enu(F.euler_ned_to_quat(0.0, 0.0, math.pi / 4))
    assert np.allclose(r[:, 0], [math.sqrt(0.5), math.sqrt(0.5), 0.0])
    assert np.allclose(r[:, 2], [0.0, 0.0, 1.0])
    # Right wing down (roll > 0, FRD): the FLU left axis (y) points up.
    r = F.quat_ned_frd_to_body_to_enu(F.euler_ned_to_quat(0.5, 0.0, 0.0))
    assert r[2, 1] == pytest.approx(math.sin(0.5))
    # Nose up (pitch > 0): body x has a positive up component.
    r = F.quat_ned_frd_to_body_to_enu(F.euler_ned_to_quat(0.0, 0.3, 0.0))
    assert r[2, 0] == pytest.approx(math.sin(0.3))


def test_euler_closed_form_is_the_quaternion_route() -> None:
    # decode's ATTITUDE path (issue 12 §4): the same matrix as Euler -> quaternion -> matrix.
    for roll, pitch, yaw in RNG.uniform([-3.2, -1.6, -3.2], [3.2, 1.6, 3.2], size=(2000, 3)):
        want = F.quat_ned_frd_to_body_to_enu(F.euler_ned_to_quat(roll, pitch, yaw))
        assert np.abs(F.euler_ned_to_body_to_enu(roll, pitch, yaw) - want).max() < 1e-14


def test_quaternion_zero_refused() -> None:
    with pytest.raises(ValueError, match="q_wxyz"):
        F.quat_to_matrix([0.0, 0.0, 0.0, 0.0])


def test_geodesy_round_trip_far_from_origin() -> None:
    lf = LocalFrame(47.4, 8.5, 450.0)
    for p in RNG.uniform([-20e3, -20e3, -100], [20e3, 20e3, 3000], size=(20, 3)):
        back = lf.to_enu(*lf.to_geodetic(p))
        assert np.allclose(back, p, atol=1e-6)


def test_geodesy_against_pymap3d_and_not_flat_earth() -> None:
    lf = LocalFrame(-33.9, 151.2, 20.0)
    lat, lon, alt = -33.89, 151.21, 120.0
    e, n, u = pymap3d.geodetic2enu(lat, lon, alt, -33.9, 151.2, 20.0)
    assert np.allclose(lf.to_enu(lat, lon, alt), [e, n, u])
    # pymap3d's steps in scalars (issue 12 §4): within an ulp of 1e7 m of its floats, anywhere.
    for la, lo, al in RNG.uniform([-89.0, -180.0, -400.0], [89.0, 180.0, 2e4], size=(500, 3)):
        want = pymap3d.geodetic2enu(la, lo, al, -33.9, 151.2, 20.0)
        assert np.abs(lf.to_enu(la, lo, al) - np.array(want)).max() < 4e-9
    # The earth curves: 1.1 km north on the ellipsoid surface is below the tangent plane.
    assert lf.to_enu(-33.89, 151.2, 20.0)[2] < -0.05


def test_local_frame_refuses_bad_origin() -> None:
    with pytest.raises(ValueError, match="origin_lat_deg"):
        LocalFrame(95.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="origin_alt_m"):
        LocalFrame(10.0, 0.0, math.nan)
    with pytest.raises(ValueError, match="pos_enu_m"):
        LocalFrame(10.0, 0.0, 0.0).to_geodetic([1.0, math.inf, 0.0])
