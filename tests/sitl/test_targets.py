"""Scripted target motion: continuity, speeds, corners, stop-and-go, random walk, 3D path."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sitl_stub.scenario import MotionSpec, component_rng, parse_scenario
from sitl_stub.targets import Road, TargetMotion, stop_and_go_profile


def motion(**kw: object) -> TargetMotion:
    """A motion spec through the real parser (so derived fields are filled in)."""
    data = {"vehicles": [{"profile": "ardupilot"}], "target": {"motion": kw}}
    spec = parse_scenario(data).target
    assert spec is not None
    return TargetMotion(spec.motion, component_rng(11, "target_motion"))


def sample(m: TargetMotion, t_end: float, dt: float = 0.05) -> tuple[np.ndarray, ...]:
    ts = np.arange(0.0, t_end, dt)
    truths = [m.truth(float(t)) for t in ts]
    pos = np.array([x.pos_enu_m for x in truths])
    vel = np.array([x.vel_enu_m_s for x in truths])
    heading = np.array([x.heading_rad for x in truths])
    return ts, pos, vel, heading


def check_consistent(pos: np.ndarray, vel: np.ndarray, dt: float, tol_m: float) -> None:
    """Continuous path whose velocity integrates to its positions (trapezoid rule)."""
    steps = np.diff(pos, axis=0)
    predicted = 0.5 * dt * (vel[1:] + vel[:-1])
    assert np.max(np.abs(steps - predicted)) < tol_m


def test_stationary() -> None:
    _ts, pos, vel, heading = sample(motion(kind="stationary", heading_deg=45), 30.0)
    np.testing.assert_allclose(pos, np.zeros_like(pos), atol=1e-6)
    assert np.all(vel == 0.0)
    np.testing.assert_allclose(heading, math.radians(45.0))


def test_straight_road_speed_and_heading() -> None:
    m = motion(kind="straight", speed_m_s=5.0, heading_deg=120)
    ts, pos, vel, _heading = sample(m, 60.0)
    h = math.radians(120.0)
    np.testing.assert_allclose(
        pos[:, :2], np.outer(5.0 * ts, [math.cos(h), math.sin(h)]), atol=1e-6
    )
    np.testing.assert_allclose(np.linalg.norm(vel, axis=1), 5.0)
    check_consistent(pos, vel, 0.05, 1e-9)


def test_constant_turn_radius_and_rate() -> None:
    m = motion(kind="turn", speed_m_s=5.0, turn_rate_deg_s=-4.0, heading_deg=0)
    _ts, pos, vel, heading = sample(m, 200.0)
    w = math.radians(-4.0)
    radius = 5.0 / abs(w)
    centre = np.array([0.0, -radius])  # clockwise turn from heading East: centre to the right
    np.testing.assert_allclose(np.linalg.norm(pos[:, :2] - centre, axis=1), radius, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(vel, axis=1), 5.0)
    dh = np.angle(np.exp(1j * np.diff(heading)))
    np.testing.assert_allclose(dh, w * 0.05, atol=1e-12)
    check_consistent(pos, vel, 0.05, 1e-4)


def test_waypoint_road_rounds_corners_and_stops_at_the_end() -> None:
    pts = [[0, 0], [300, 0], [300, 200], [100, 400]]
    radius = 20.0
    m = motion(kind="waypoints", speed_m_s=6.0, corner_radius_m=radius, waypoints_en_m=pts)
    road = Road(tuple((float(a), float(b)) for a, b in pts), radius, False)
    legs = [300.0, 200.0, math.hypot(200, 200)]
    # Each rounded corner of turn angle a shortens the road by 2 R tan(a/2) - R a.
    angles = [math.pi / 2, math.pi / 4]
    expected = sum(legs) - sum(2 * radius * math.tan(a / 2) - radius * a for a in angles)
    assert road.length_m == pytest.approx(expected, rel=1e-12)
    t_end = road.length_m / 6.0
    ts, pos, vel, heading = sample(m, t_end + 20.0)
    moving = ts < t_end - 1e-6
    np.testing.assert_allclose(np.linalg.norm(vel[moving], axis=1), 6.0)
    assert np.all(vel[ts > t_end + 1e-6] == 0.0)
    np.testing.assert_allclose(pos[-1, :2], pts[-1], atol=1e-6)
    check_consistent(pos[moving], vel[moving], 0.05, 2e-3)
    # Closest approach to each corner: R (1 / cos(a/2) - 1), the rounded corner's apex.
    for corner, a in zip(pts[1:3], angles, strict=True):
        d = np.min(np.linalg.norm(pos[:, :2] - np.array(corner, dtype=float), axis=1))
        assert d == pytest.approx(radius * (1 / math.cos(a / 2) - 1), abs=0.05)
    # Heading turns continuously (no jumps larger than the arc's rate allows).
    dh = np.abs(np.angle(np.exp(1j * np.diff(heading))))
    assert np.max(dh) <= 6.0 / radius * 0.05 + 1e-9


def test_sharp_corners_and_looped_road() -> None:
    pts = [[0, 0], [100, 0], [100, 100], [0, 100]]
    m = motion(kind="waypoints", speed_m_s=5.0, corner_radius_m=0, waypoints_en_m=pts, loop=True)
    # A looped square of side 100 m starts halfway along its first leg and returns after 400 m.
    np.testing.assert_allclose(m.truth(0.0).pos_enu_m, [50.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(m.truth(80.0).pos_enu_m, [50.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(m.truth(10.0).pos_enu_m, [100.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(m.truth(30.0).pos_enu_m, [100.0, 100.0, 0.0], atol=1e-9)


def test_stop_and_go_profile() -> None:
    v, go, stop, acc = 5.0, 20.0, 10.0, 1.0
    m = motion(kind="stop_and_go", speed_m_s=v, go_s=go, stop_s=stop, accel_m_s2=acc)
    period = 2 * v / acc + go + stop
    _ts, pos, vel, _ = sample(m, 3 * period, dt=0.01)
    speed = np.linalg.norm(vel, axis=1)
    assert np.max(speed) == pytest.approx(v)
    assert np.mean(speed < 1e-12) == pytest.approx(stop / period, abs=0.01)
    assert np.mean(np.abs(speed - v) < 1e-12) == pytest.approx(go / period, abs=0.01)
    # Distance per cycle: 2 (v^2 / 2a) + v go.
    s, _ = stop_and_go_profile(period, v, go, stop, acc)
    assert s == pytest.approx(v * v / acc + v * go)
    assert np.max(np.abs(np.diff(speed))) <= acc * 0.01 + 1e-9  # no speed jumps
    check_consistent(pos, vel, 0.01, 1e-9)


def test_random_walk_statistics_and_seed() -> None:
    kw = {
        "kind": "random",
        "speed_m_s": 5.0,
        "speed_std_m_s": 1.0,
        "speed_tau_s": 10.0,
        "heading_deg": 60,
        "heading_std_deg": 20,
        "heading_tau_s": 20.0,
    }
    m = motion(**kw)
    _ts, _pos, vel, heading = sample(m, 20000.0, dt=1.0)
    speed = np.linalg.norm(vel, axis=1)
    assert np.mean(speed) == pytest.approx(5.0, abs=0.15)
    assert np.std(speed) == pytest.approx(1.0, rel=0.1)
    dev = np.degrees(np.angle(np.exp(1j * (heading - math.radians(60)))))
    assert np.std(dev) == pytest.approx(20.0, rel=0.12)
    # Velocity is piecewise linear on the 0.1 s grid: the trapezoid rule is exact on it.
    _, p_fine, v_fine, _ = sample(m, 200.0, dt=0.05)
    check_consistent(p_fine, v_fine, 0.05, 1e-6)
    again = motion(**kw)
    np.testing.assert_array_equal(again.truth(1234.5).pos_enu_m, m.truth(1234.5).pos_enu_m)
    spec = dataclasses.replace(m.spec)
    other = TargetMotion(spec, component_rng(12, "target_motion"))
    assert not np.allclose(other.truth(500.0).pos_enu_m, m.truth(500.0).pos_enu_m)


def test_path3d_climbs_and_turns() -> None:
    m = motion(
        kind="path3d",
        speed_m_s=4.0,
        turn_rate_deg_s=2.0,
        climb_amplitude_m=30.0,
        climb_period_s=100.0,
        climb_rate_m_s=0.2,
    )
    ts, pos, vel, _heading = sample(m, 300.0, dt=0.05)
    w = 2 * math.pi / 100.0
    np.testing.assert_allclose(pos[:, 2], 0.2 * ts + 30.0 * np.sin(w * ts), atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(vel[:, :2], axis=1), 4.0)
    check_consistent(pos, vel, 0.05, 1e-3)


def test_motion_spec_without_parser_and_bad_time() -> None:
    m = TargetMotion(MotionSpec(kind="straight", speed_m_s=2.0), np.random.default_rng(0))
    np.testing.assert_allclose(m.truth(10.0).pos_enu_m, [20.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="t_s"):
        m.truth(math.nan)
