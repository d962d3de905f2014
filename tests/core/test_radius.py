"""guidance.radius policy: min, a number, auto = r_min (1 + |v_t - W| / V)^2 + margin."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.config import parse_config
from companion.radius import RADIUS_SLEW_M_S, RadiusPolicy, flyable_radius_m

V, R_MIN = 20.0, 80.0


def _policy(radius: object, **g: object) -> RadiusPolicy:
    cfg = parse_config(
        {"vehicle": {"airspeed_m_s": V, "r_min_m": R_MIN}, "guidance": {"radius": radius, **g}}
    )
    return RadiusPolicy(cfg.guidance, cfg.vehicle)


def test_min_and_number_ignore_the_target() -> None:
    assert _policy("min").update(0.0, np.array([5.0, 0, 0])) == R_MIN
    assert _policy(150.0).update(0.0, np.array([5.0, 0, 0])) == 150.0


def test_flyable_radius_closed_form_and_limits() -> None:
    assert flyable_radius_m(R_MIN, V, 0.0) == R_MIN
    assert flyable_radius_m(R_MIN, V, 4.0) == pytest.approx(R_MIN * 1.44)
    assert flyable_radius_m(R_MIN, V, 100.0) == pytest.approx(4.0 * R_MIN)  # capped at v = V
    with pytest.raises(ValueError, match="relative_speed_m_s"):
        flyable_radius_m(R_MIN, V, math.nan)


def test_auto_from_target_speed_plus_margin() -> None:
    p = _policy("auto", radius_margin_m=7.0)
    r = p.update(0.0, np.array([3.0, 4.0, 0.0]))  # 5 m/s
    assert r == pytest.approx(R_MIN * (1.0 + 5.0 / V) ** 2 + 7.0)


def test_auto_uses_the_wind_from_ground_minus_air_velocity() -> None:
    # heading East at airspeed 20, ground velocity (20, 3): a 3 m/s wind from the South, used in
    # full once the fit holds a lap's worth of data (estimation/wind.py MATURE_S)
    opts = {"radius_margin_m": 0.0, "radius_smoothing_s": 1.0, "radius_hysteresis_m": 0.0}
    p, p2 = _policy("auto", **opts), _policy("auto", **opts)
    first = p.update(0.0, None, np.array([20.0, 3.0, 0.0]), 0.0, 20.0)
    assert first == pytest.approx(R_MIN)  # a single sample: no wind believed yet
    for k in range(1, 601):  # 60 s at 10 Hz
        r = p.update(0.1 * k, None, np.array([20.0, 3.0, 0.0]), 0.0, 20.0)
        # a target drifting with the wind is still in the air mass: the still-air radius
        r2 = p2.update(0.1 * k, np.array([0.0, 3.0, 0.0]), np.array([20.0, 3.0, 0.0]), 0.0, 20.0)
    wind = p.wind_enu_m_s
    assert wind is not None and np.allclose(wind, [0.0, 3.0], atol=0.05)
    assert r == pytest.approx(flyable_radius_m(R_MIN, V, 3.0), abs=0.1)
    assert r2 == pytest.approx(R_MIN, abs=0.01)


def test_auto_does_not_jitter_with_a_noisy_speed_estimate() -> None:
    rng = np.random.default_rng(3)
    p = _policy("auto", radius_margin_m=5.0, radius_hysteresis_m=3.0, radius_smoothing_s=10.0)
    radii = []
    for k in range(2000):  # 100 s at 20 Hz, 4 m/s East with 0.5 m/s noise per axis
        v = np.array([4.0, 0.0, 0.0]) + rng.normal(0.0, 0.5, 3)
        radii.append(p.update(0.05 * k, v))
    late = np.array(radii[1000:])
    moves = np.diff(late)[np.diff(late) != 0.0]
    # settled: at most one slow slew in one direction, not a jitter following the noise
    assert np.all(moves > 0.0) or np.all(moves < 0.0)
    assert np.ptp(late) <= 3.0 + 0.5
    wanted = flyable_radius_m(R_MIN, V, 4.0) + 5.0
    assert abs(late[-1] - wanted) <= 3.0 + 0.5
    # without hysteresis and smoothing it would follow the noise every step
    q = _policy("auto", radius_margin_m=5.0, radius_hysteresis_m=0.0, radius_smoothing_s=0.0)
    raw = [q.update(0.05 * k, np.array([4.0, 0, 0]) + rng.normal(0.0, 0.5, 3)) for k in range(200)]
    assert len(np.unique(raw)) > 50


def test_auto_follows_a_real_change_of_speed() -> None:
    p = _policy("auto", radius_margin_m=0.0, radius_hysteresis_m=2.0, radius_smoothing_s=5.0)
    for k in range(400):
        r = p.update(0.05 * k, np.zeros(3))
    assert r == pytest.approx(R_MIN)
    radii = [r]
    for k in range(400, 1400):  # the target speeds up to 6 m/s for 50 s (10 time constants)
        radii.append(p.update(0.05 * k, np.array([6.0, 0.0, 0.0])))
    assert abs(radii[-1] - flyable_radius_m(R_MIN, V, 6.0)) <= 2.0
    # it slews, it does not jump: a step in R would be a step in radial error
    assert np.max(np.abs(np.diff(radii))) <= RADIUS_SLEW_M_S * 0.05 + 1e-9


def test_auto_holds_still_when_the_autopilot_reports_an_equivalent_airspeed() -> None:
    # ArduPlane SITL: 23.5 m/s true reported as 22 m/s EAS, orbiting a convoy at 5.5 m/s in
    # still air. Read as true, the EAS left a fake wind of 1.5 m/s along the turning heading and
    # the radius wandered 111-137 m lap after lap; scaled to the true airspeed it holds.
    cfg = parse_config(
        {
            "vehicle": {"airspeed_m_s": 23.5, "r_min_m": 85.0, "turn_efficiency": 0.7},
            "guidance": {"radius": "auto"},
        }
    )
    p = RadiusPolicy(cfg.guidance, cfg.vehicle)
    radii = []
    for k in range(6000):  # 300 s at 20 Hz, a lap every 40 s
        t = 0.05 * k
        th = 2.0 * math.pi * t / 40.0
        vg = 23.5 * np.array([math.cos(th), math.sin(th), 0.0])
        radii.append(p.update(t, np.array([5.5, 0.0, 0.0]), vg, th, 22.0))
    assert p.airspeed_scale == pytest.approx(23.5 / 22.0, rel=1e-3)
    assert max(radii) - min(radii) <= 0.5
    assert radii[-1] == pytest.approx(flyable_radius_m(85.0, 23.5, 5.5) + 5.0, abs=0.5)


def test_auto_keeps_its_radius_through_a_corner() -> None:
    # a convoy at 5.5 m/s turning a right angle in 4 s keeps its speed: the wanted radius must
    # not dip (a low-passed velocity vector shrinks to 0.71 of the speed through the turn)
    cfg = parse_config(
        {
            "vehicle": {"airspeed_m_s": 23.5, "r_min_m": 85.0, "turn_efficiency": 0.7},
            "guidance": {"radius": "auto", "radius_smoothing_s": 10.0},
        }
    )
    p = RadiusPolicy(cfg.guidance, cfg.vehicle)
    radii = []
    for k in range(1200):  # 60 s at 20 Hz, the corner from 20 to 24 s
        t = 0.05 * k
        turn = min(max((t - 20.0) / 4.0, 0.0), 1.0) * math.pi / 2.0
        vt = 5.5 * np.array([math.cos(turn), math.sin(turn), 0.0])
        radii.append(p.update(t, vt))
    assert max(radii) - min(radii) <= 1e-6


def _needed_turn_rate(radius_m: float, v_m_s: float, a_m_s2: float, beta_rad: float) -> float:
    """The largest turn rate a vehicle at airspeed V needs to stay exactly on a ccw circle of
    ``radius_m`` round a centre moving at ``v_m_s`` (east) and accelerating by ``a_m_s2`` at
    ``beta_rad`` from its velocity, over every phase (kinematics, independent of the policy)."""
    phi = np.linspace(-math.pi, math.pi, 20000, endpoint=False)
    vc = np.array([v_m_s, 0.0])
    ac = a_m_s2 * np.array([math.cos(beta_rad), math.sin(beta_rad)])
    tau = np.stack([-np.sin(phi), np.cos(phi)], 1)
    nrm = np.stack([np.cos(phi), np.sin(phi)], 1)
    b = tau @ vc
    s = -b + np.sqrt(b * b - v_m_s**2 + V**2)  # relative speed along C: |vc + s tau| = V
    vel = vc[None, :] + s[:, None] * tau  # the air velocity, of norm V
    w = s / radius_m
    # d/dt |vc + s tau|^2 = 0 gives s'; the acceleration is ac + s' tau - s w n
    dot = np.einsum
    s_dot = -(vel @ ac - s * w * dot("ij,ij->i", vel, nrm)) / dot("ij,ij->i", vel, tau)
    acc = ac[None, :] + s_dot[:, None] * tau - (s * w)[:, None] * nrm
    left = np.stack([-vel[:, 1], vel[:, 0]], 1) / V
    return float(np.max(np.abs(dot("ij,ij->i", acc, left)))) / V


@pytest.mark.parametrize(
    ("v", "a"), [(0.0, 0.0), (4.0, 0.0), (4.0, 1.0), (5.0, 1.67), (0.0, 2.5), (10.0, 3.0)]
)
def test_flyable_radius_is_where_the_worst_phase_needs_exactly_the_turn_limit(
    v: float, a: float
) -> None:
    """Any direction of a, while v <= V / 2 and a <= 0.6 V^2 / r_min (flyable_radius_m)."""
    r = flyable_radius_m(R_MIN, V, v, a)
    u_max = V / R_MIN
    worst = max(_needed_turn_rate(r, v, a, b) for b in np.linspace(-math.pi, math.pi, 73))
    assert worst == pytest.approx(u_max, rel=1e-4)
    if a > 0.0:  # the worst acceleration is across the track, away from the vehicle's side
        assert _needed_turn_rate(r, v, a, -0.5 * math.pi) == pytest.approx(u_max, rel=1e-4)
    assert _needed_turn_rate(0.97 * r, v, a, -0.5 * math.pi) > u_max


@pytest.mark.parametrize(("v", "a"), [(15.0, 4.5), (18.0, 2.5), (10.0, 4.75)])
def test_flyable_radius_is_exact_for_a_corner_at_any_speed_but_braking_may_need_more(
    v: float, a: float
) -> None:
    """A corner (a across the track) needs exactly the limit at any v; braking or speeding up
    there needs more (flyable_radius_m's docstring: up to 12 % at v = V / 2, a = 0.95 V^2/r_min):
    the key is the acceleration across the track."""
    r = flyable_radius_m(R_MIN, V, v, a)
    u_max = V / R_MIN
    across = max(_needed_turn_rate(r, v, a, b) for b in (0.5 * math.pi, -0.5 * math.pi))
    assert across == pytest.approx(u_max, rel=1e-4)
    along = max(_needed_turn_rate(r, v, a, b) for b in (0.0, math.pi))
    assert along > 1.01 * u_max


def test_flyable_radius_with_acceleration_reduces_to_the_classic_and_refuses_no_room() -> None:
    for v in (0.0, 3.0, 7.5, 30.0):
        assert flyable_radius_m(R_MIN, V, v, 0.0) == flyable_radius_m(R_MIN, V, v)
    assert flyable_radius_m(R_MIN, V, 4.0, 1.0) == pytest.approx(R_MIN * 1.44 / 0.8)
    for bad in (-0.1, V**2 / R_MIN, 10.0, math.inf):
        with pytest.raises(ValueError, match="centre_accel_m_s2"):
            flyable_radius_m(R_MIN, V, 4.0, bad)


def test_auto_leaves_room_for_the_configured_target_acceleration() -> None:
    opts = {"radius_margin_m": 5.0, "radius_hysteresis_m": 0.0, "radius_smoothing_s": 0.0}
    plain = _policy("auto", **opts)
    corner = _policy("auto", radius_target_accel_m_s2=1.0, **opts)
    vel = np.array([4.0, 0.0, 0.0])
    assert plain.update(0.0, vel) == pytest.approx(R_MIN * 1.44 + 5.0)
    assert corner.update(0.0, vel) == pytest.approx(R_MIN * 1.44 / 0.8 + 5.0)
