"""tracking.Tracker, one step at a time: §4.2 STEP 1-2 consistency, wind, output styles."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from companion.config import Config, parse_config
from companion.core_types import LoiterSetpoint, RateSetpoint, VehicleSample, WaypointSetpoint
from companion.guidance.lyapunov_tstar import time_to_band_2d
from companion.guidance.time_optimal import fly_segments, plan_to_circle
from companion.tracking import Tracker, coordinated_body_rates, dead_reckon

V, R_MIN = 20.0, 80.0


def _cfg(**over: dict[str, object]) -> Config:
    data: dict[str, dict[str, object]] = {
        # the closed forms below are of the plan from the state now: no roll lag to lead
        "vehicle": {"airspeed_m_s": V, "r_min_m": R_MIN, "turn_lag_s": 0.0},
        "guidance": {"law": "time-optimal", "tstar_iterations": 20, "tstar_tol_s": 1e-3},
        "output": {"rate_hz": 20},
    }
    for k, v in over.items():
        data.setdefault(k, {}).update(v)
    return parse_config(data)


def _vehicle(
    x: float, y: float, th: float, z: float = 100.0, wind: tuple[float, float] = (0.0, 0.0)
) -> VehicleSample:
    vel = V * np.array([math.cos(th), math.sin(th), 0.0]) + np.array([*wind, 0.0])
    return VehicleSample(0.0, np.array([x, y, z]), vel, th, V)


def _moving(v: tuple[float, float]) -> Callable[[float], tuple[np.ndarray, np.ndarray]]:
    vel = np.array([v[0], v[1], 0.0])
    return lambda t: (vel * t + np.array([10.0, -5.0, 0.0]), vel)


def test_t_star_and_prediction_are_a_fixed_point() -> None:
    """§4.2 STEP 1-2: t* is the minimum time to the circle around z(t + t*) itself."""
    predict = _moving((4.0, 1.0))
    res = Tracker(_cfg()).step(0.0, _vehicle(700.0, 250.0, 2.0), predict, R_MIN, altitude_m=100.0)
    assert res.converged and 1 <= res.iterations <= 20
    c = predict(res.t_star_s)[0]
    again = plan_to_circle(700.0 - c[0], 250.0 - c[1], 2.0, R_MIN, V).time_s
    assert again == pytest.approx(res.t_star_s, abs=2e-3)
    assert np.allclose(res.centre_enu_m[:2], c[:2])
    assert res.centre_enu_m[2] == 100.0  # the 2D circle's altitude


def test_the_wind_is_read_as_its_horizontal_components() -> None:
    """The core hands the wind estimate as (east, north); a 3-vector's up is not read."""
    predict = _moving((4.0, 1.0))
    veh = _vehicle(500.0, 0.0, 1.0, wind=(3.0, -2.0))
    results = [
        Tracker(_cfg()).step(0.0, veh, predict, R_MIN, wind_enu_m_s=w)
        for w in (np.array([3.0, -2.0, 0.0]), (3.0, -2.0), np.array([3.0, -2.0, 7.0]))
    ]
    for res in results[1:]:
        assert res.t_star_s == results[0].t_star_s
        assert res.centre_enu_m.tolist() == results[0].centre_enu_m.tolist()
        assert res.turn_rate_rad_s == results[0].turn_rate_rad_s


def test_iterations_are_bounded_and_the_last_iterate_is_used() -> None:
    predict = _moving((15.0, 0.0))  # 75 % of airspeed: a slow contraction
    cfg = _cfg(guidance={"tstar_iterations": 1})
    res = Tracker(cfg).step(0.0, _vehicle(700.0, 250.0, 2.0), predict, R_MIN * 4.0)
    assert res.iterations == 1 and not res.converged and math.isfinite(res.t_star_s)


def test_wind_moves_the_planning_centre_by_minus_w_t_star() -> None:
    predict = _moving((0.0, 0.0))
    wind = np.array([3.0, -2.0, 0.0])
    veh = _vehicle(500.0, 0.0, 1.0, wind=(3.0, -2.0))  # ground velocity = air + wind
    res = Tracker(_cfg()).step(0.0, veh, predict, R_MIN, wind_enu_m_s=wind)
    expected = np.array([10.0, -5.0]) - wind[:2] * res.t_star_s
    assert res.t_star_s > 0.0 and np.allclose(res.centre_enu_m[:2], expected)
    # and t* is the still-air minimum time to that drifted centre (the air-mass frame)
    rel = np.array([500.0, 0.0]) - expected
    assert plan_to_circle(rel[0], rel[1], 1.0, R_MIN, V).time_s == pytest.approx(
        res.t_star_s, abs=2e-3
    )


def test_lyapunov_t_star_is_the_forward_simulated_band_time() -> None:
    cfg = _cfg(guidance={"law": "lyapunov2d"})
    predict = _moving((0.0, 0.0))
    res = Tracker(cfg).step(0.0, _vehicle(400.0, 300.0, 0.5), predict, R_MIN)
    g = cfg.guidance
    expected = time_to_band_2d(
        390.0,
        305.0,
        0.5,
        radius_m=R_MIN,
        speed_m_s=V,
        a_rad_s=g.a_rad_s,
        eps_m=g.eps_m,
        dt_s=0.1 * R_MIN / V,
        horizon_s=g.tstar_horizon_s,
    )
    assert res.t_star_s == pytest.approx(expected)
    assert isinstance(res.setpoint, RateSetpoint)
    assert abs(res.setpoint.turn_rate_rad_s) <= V / R_MIN + 1e-12


def test_waypoint_carrot_lies_on_the_plan_lookahead_ahead() -> None:
    cfg = _cfg(output={"style": "waypoints", "lookahead_s": 4.0})
    predict = _moving((0.0, 0.0))
    res = Tracker(cfg).step(0.0, _vehicle(600.0, 200.0, 2.5), predict, R_MIN, altitude_m=120.0)
    assert isinstance(res.setpoint, WaypointSetpoint)
    x, y = 590.0, 205.0
    plan = plan_to_circle(x, y, 2.5, R_MIN, V)
    assert plan.time_s > 4.0
    px, py, _ = fly_segments(x, y, 2.5, plan.segments, V, 4.0)
    assert np.allclose(res.setpoint.pos_enu_m, [px + 10.0, py - 5.0, 120.0])


def test_on_the_circle_the_carrot_is_ahead_on_the_circle() -> None:
    """An arc L ahead, pushed out to R / cos(L / 2R): the chord from the vehicle to it then
    has its midpoint on C (an aircraft homing on the carrot flies the chords)."""
    cfg = _cfg(output={"style": "waypoints", "lookahead_m": 40.0})
    predict = _moving((0.0, 0.0))
    # on C (ccw) at angle 0 from the centre, heading North: tangent
    res = Tracker(cfg).step(0.0, _vehicle(10.0 + R_MIN, -5.0, math.pi / 2), predict, R_MIN)
    assert isinstance(res.setpoint, WaypointSetpoint)
    phi = 40.0 / R_MIN
    rc = R_MIN / math.cos(phi / 2.0)
    expected = [10.0 + rc * math.cos(phi), -5.0 + rc * math.sin(phi)]
    mid = (np.array(expected) + np.array([10.0 + R_MIN, -5.0])) / 2.0
    assert np.hypot(mid[0] - 10.0, mid[1] + 5.0) == pytest.approx(R_MIN, rel=0.03)
    assert np.allclose(res.setpoint.pos_enu_m[:2], expected)
    assert res.radial_error_m < 1e-9


def test_loiter_style_orbits_the_predicted_centre() -> None:
    cfg = _cfg(output={"style": "autopilot-loiter"}, guidance={"direction": "cw"})
    predict = _moving((3.0, 0.0))
    res = Tracker(cfg).step(0.0, _vehicle(600.0, 200.0, 2.5), predict, 110.0)
    sp = res.setpoint
    assert isinstance(sp, LoiterSetpoint) and sp.radius_m == 110.0 and not sp.ccw
    assert np.allclose(sp.centre_enu_m[:2], predict(res.t_star_s)[0][:2])


def test_refuses_a_radius_below_r_min() -> None:
    with pytest.raises(ValueError, match="radius_m"):
        Tracker(_cfg()).step(0.0, _vehicle(600.0, 200.0, 0.0), _moving((0, 0)), R_MIN - 1.0)


def test_dead_reckoning_follows_the_commanded_arcs_and_the_wind() -> None:
    """Against fly_segments (an independent exact integrator of eq. 2.1)."""
    wind = np.array([2.0, -1.0, 0.0])
    s = VehicleSample(
        10.0, np.array([50.0, 60.0, 100.0]), V * np.array([0.0, 1.0, 0.0]) + wind, math.pi / 2, V
    )
    commands = [(9.9, 0.2), (10.1, -0.1), (10.5, 0.05)]
    out = dead_reckon(s, 10.3, commands)
    x, y, th = fly_segments(50.0, 60.0, math.pi / 2, [(0.2, 0.1), (-0.1, 0.2)], V)
    assert np.allclose(out.pos_enu_m[:2], [x + 0.3 * wind[0], y + 0.3 * wind[1]])
    assert out.heading_rad == pytest.approx(th) and out.t_s == 10.3
    assert np.allclose(out.vel_enu_m_s[:2], V * np.array([math.cos(th), math.sin(th)]) + wind[:2])
    # not older than the step, or too old to trust: unchanged
    assert dead_reckon(s, 10.0, commands) is s
    assert dead_reckon(s, 11.0, commands) is s


def _dead_reckon_by_scanning(
    sample: VehicleSample, t_s: float, commands: list[tuple[float, float]]
) -> tuple[float, float, float]:
    """The reference: every command scanned, as dead_reckon did before it bisected."""
    dt = t_s - sample.t_s
    th, va = sample.heading_rad, sample.airspeed_m_s
    we = float(sample.vel_enu_m_s[0]) - va * math.cos(th)
    wn = float(sample.vel_enu_m_s[1]) - va * math.sin(th)
    pe, pn = float(sample.pos_enu_m[0]) + we * dt, float(sample.pos_enu_m[1]) + wn * dt
    t, w = sample.t_s, 0.0
    for tc, wc in commands:
        if tc <= t:
            w = wc
    for t_next in [tc for tc, _ in commands if t < tc < t_s] + [t_s]:
        h = t_next - t
        th1 = th + w * h
        if abs(w * h) < 1e-9:
            pe, pn = pe + va * h * math.cos(th), pn + va * h * math.sin(th)
        else:
            pe += va / w * (math.sin(th1) - math.sin(th))
            pn += va / w * (math.cos(th) - math.cos(th1))
        th, t = th1, t_next
        w = next((wc for tc, wc in reversed(commands) if tc <= t), w)
    return pe, pn, th


def test_dead_reckoning_bisects_the_commands_as_scanning_them_would() -> None:
    """Bisected (issue 12 §4: a second of commands at 50 Hz, every step), the same floats as
    the scan: commands before, within and after the span, at the sample's time, repeated
    times, a delay."""
    from companion.vehicle_forecast import delayed_ahead

    rng = np.random.default_rng(11)
    for trial in range(300):
        t0 = 100.0 + trial
        times = np.sort(t0 + rng.uniform(-1.2, 0.6, rng.integers(0, 80)))
        if trial % 5 == 0 and len(times) > 3:
            times[2] = times[1] = times[3]  # several commands issued at one time
        if trial % 3 == 0:  # issued at the sample's own time (steps answer samples)
            times = np.sort(np.append(times, [t0, t0]))
        commands = [(float(tc), float(rng.uniform(-0.3, 0.3))) for tc in times]
        s = VehicleSample(t0, np.array([5.0, -3.0, 90.0]), np.array([19.0, 4.0, 0.5]), 0.3, V, None)
        t_s = t0 + float(rng.uniform(0.001, 0.5))
        out = dead_reckon(s, t_s, commands)
        pe, pn, th = _dead_reckon_by_scanning(s, t_s, commands)
        assert out.pos_enu_m[:2].tolist() == [pe, pn]
        assert out.heading_rad == math.atan2(math.sin(th), math.cos(th))
        # the delayed forecast: the same as scanning commands shifted by the delay
        d = float(rng.uniform(0.1, 0.6))
        shifted = [(tc + d, wc) for tc, wc in commands]
        got = delayed_ahead(s, t0 + 0.4, commands, d)
        pe, pn, th = _dead_reckon_by_scanning(s, t0 + 0.4, shifted)
        assert got.pos_enu_m[:2].tolist() == [pe, pn]


def test_the_float_forecasts_are_the_samples_position_and_heading_bit_for_bit() -> None:
    """The tracker's float forecasts against the samples' arrays: a turn lag ahead
    (``turning_ahead``, ``delayed_ahead``) and at the step (``dead_reckon``); spans of one
    piece and of several, none, one too long to reckon, a step before the sample; with and
    without a delay and an attitude."""
    from companion.vehicle_forecast import delayed_ahead, reckon_ahead, reckon_now, turning_ahead

    rng = np.random.default_rng(5)
    for trial in range(200):
        t0 = 50.0 + trial
        times = np.sort(t0 + rng.uniform(-1.0, 1.5, rng.integers(0, 60)))
        commands = [(float(tc), float(rng.uniform(-0.3, 0.3))) for tc in times]
        th = float(rng.uniform(-math.pi, math.pi))
        c, sn = math.cos(th), math.sin(th)
        rot = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]]) if trial % 2 else None
        s = VehicleSample(t0, np.array([5.0, -3.0, 90.0]), np.array([19.0, 4.0, 0.5]), th, V, rot)
        # the step's time: the sample's own, after it (one piece, several), or before it
        span = [0.0, rng.uniform(0.001, 0.4), rng.uniform(0.5, 1.4), rng.uniform(-0.5, -0.001)]
        t_s = t0 + float(rng.choice(span))
        d = float(rng.uniform(0.0, 0.6))
        b = float(rng.uniform(-0.3, 0.3))  # the rate before the first command takes effect
        for got, want in (
            (reckon_ahead(s, t_s, commands, d), delayed_ahead(s, t_s, commands, d)),
            (reckon_ahead(s, t_s, commands, d, b), delayed_ahead(s, t_s, commands, d, b)),
            (reckon_ahead(s, t_s, [(t0, 0.2)]), turning_ahead(s, t_s, 0.2)),
            (reckon_now(s, t_s, commands), dead_reckon(s, t_s, commands)),
        ):
            assert got == (*want.pos_enu_m.tolist(), want.heading_rad)


def test_before_its_first_command_takes_effect_the_forecast_turns_at_the_rate_given() -> None:
    """``rate_before_rad_s``: with no command in force yet (a re-engagement forgot them) the
    forecast is the exact arc at that rate (``turning_ahead``), not a straight line; with
    commands, it flies the rate until the first one takes effect, then the commands."""
    from companion.vehicle_forecast import reckon_ahead, turning_ahead

    t0, w, d = 20.0, 0.25, 0.5
    s = VehicleSample(t0, np.array([5.0, -3.0, 90.0]), np.array([19.0, 4.0, 0.0]), 0.2, V, None)
    arc = turning_ahead(s, t0 + d, w)
    assert reckon_ahead(s, t0 + d, [], d, rate_before_rad_s=w) == (
        *arc.pos_enu_m.tolist(),
        arc.heading_rad,
    )
    straight = reckon_ahead(s, t0 + d, [], d)  # the default: 0, flown straight
    assert straight[3] == pytest.approx(s.heading_rad, abs=1e-12)
    # a command issued 0.3 s before the sample takes effect 0.2 s after it: w, then -w
    got = reckon_ahead(s, t0 + d, [(t0 - 0.3, -w)], d, rate_before_rad_s=w)
    assert got[3] == pytest.approx(s.heading_rad + w * 0.2 - w * 0.3, abs=1e-12)
    old = reckon_ahead(s, t0 + d, [(t0 - 0.6, -w)], d, rate_before_rad_s=w)  # in force already
    assert old == reckon_ahead(s, t0 + d, [(t0 - 0.6, -w)], d)


def test_the_2d_laws_take_the_course_from_the_velocity_not_a_stale_attitude() -> None:
    """The position and its velocity are one message; the attitude may be from another time."""
    th_true = 0.7
    s = VehicleSample(
        0.0, np.array([400.0, 0.0, 100.0]), V * np.array([math.cos(th_true), math.sin(th_true), 0]),
        th_true - 0.05, V,
    )  # fmt: skip
    predict = _moving((0.0, 0.0))
    res = Tracker(_cfg()).step(0.0, s, predict, R_MIN)
    expected = plan_to_circle(390.0, 5.0, th_true, R_MIN, V).time_s
    assert res.t_star_s == pytest.approx(expected, abs=2e-3)


@pytest.mark.parametrize("eta", [1.0, 0.75])
def test_coordinated_body_rates_bank_for_the_airframe_turn_efficiency(eta: float) -> None:
    """The body rates are (0, w sin phi, w cos phi) at the bank an airframe turning at
    eta g tan(phi) / V needs for w; their norm is w, and that bank gives back w."""
    w, v, g = 0.2, 20.0, 9.80665
    body = coordinated_body_rates(w, v, eta)
    phi = math.atan2(body[1], body[2])  # left turn, left bank: phi < 0
    assert body[0] == 0.0
    assert math.isclose(float(np.linalg.norm(body)), w, rel_tol=1e-12)
    assert math.isclose(eta * g * math.tan(-phi) / v, w, rel_tol=1e-12)


@pytest.mark.parametrize(
    ("x", "y", "th"), [(700.0, 250.0, 2.0), (100.0, -20.0, 0.0), (300.0, 0, 1.0)]
)
def test_path_style_is_the_rate_law_as_a_path_through_the_vehicle(
    x: float, y: float, th: float
) -> None:
    """output.style path: the same turn rate as rates, as the path's curvature w / V (its
    acceleration V w along the left normal), through the vehicle, at C's altitude."""
    from companion.core_types import PathSetpoint

    predict = _moving((3.0, 1.0))
    path_cfg = _cfg(vehicle={"profile": "px4"}, output={"style": "path"})
    wind = np.array([2.0, -1.0, 0.0])
    res = Tracker(path_cfg).step(
        0.0, _vehicle(x, y, th, wind=(2.0, -1.0)), predict, R_MIN, altitude_m=120.0,
        wind_enu_m_s=wind,
    )  # fmt: skip
    rates = Tracker(_cfg()).step(
        0.0, _vehicle(x, y, th, wind=(2.0, -1.0)), predict, R_MIN, altitude_m=120.0,
        wind_enu_m_s=wind,
    )  # fmt: skip
    sp = res.setpoint
    assert isinstance(sp, PathSetpoint)
    assert res.turn_rate_rad_s == pytest.approx(rates.turn_rate_rad_s)
    assert np.allclose(sp.pos_enu_m, [x, y, 120.0])
    e = np.array([math.cos(th), math.sin(th), 0.0])
    assert np.allclose(sp.vel_enu_m_s, V * e + wind)  # the ground velocity of the air path
    left = np.array([-math.sin(th), math.cos(th), 0.0])
    assert np.allclose(sp.accel_enu_m_s2, V * res.turn_rate_rad_s * left)


def test_path_style_near_c_hands_c_itself_to_the_path_follower() -> None:
    """Within 10 % of R and 45 degrees of the circle's course: the path is C (its point nearest
    the vehicle), along the moving circle's ground tangent, curving at R's rate."""
    from companion.core_types import PathSetpoint

    still = _moving((0.0, 0.0))
    tr = Tracker(_cfg(vehicle={"profile": "px4"}, output={"style": "path"}))
    # 4 m outside C (R = 2 r_min), heading along the counter-clockwise tangent
    res = tr.step(0.0, _vehicle(10.0 + 164.0, -5.0, math.pi / 2), still, 2 * R_MIN, altitude_m=90.0)
    sp = res.setpoint
    assert isinstance(sp, PathSetpoint) and res.kind == "path:circle-path"
    assert np.allclose(sp.pos_enu_m, [10.0 + 160.0, -5.0, 90.0])
    assert np.allclose(sp.vel_enu_m_s, [0.0, V, 0.0], atol=1e-6)
    assert np.allclose(sp.accel_enu_m_s2, [-V * V / 160.0, 0.0, 0.0], rtol=1e-3)
    # beyond the exit band (50 % of R) it is the plan again
    far = tr.step(0.05, _vehicle(10.0 + 300.0, -5.0, math.pi / 2), still, 2 * R_MIN)
    assert far.kind.startswith("path:") and far.kind != "path:circle-path"


def test_on_the_circle_a_moving_centres_carrot_leads_by_the_lookahead_time() -> None:
    """Around a moving centre the carrot sits where C will be when the aircraft gets there:
    displaced downstream by v_c L / V, at the arc the relative motion covers in L / V."""
    cfg = _cfg(output={"style": "waypoints", "lookahead_m": 160.0})
    here = _vehicle(10.0 + 2 * R_MIN, -5.0, math.pi / 2)
    still = Tracker(cfg).step(0.0, here, _moving((0.0, 0.0)), 2 * R_MIN)
    moving = Tracker(cfg).step(0.0, here, _moving((0.0, -4.0)), 2 * R_MIN)
    assert isinstance(still.setpoint, WaypointSetpoint)
    assert isinstance(moving.setpoint, WaypointSetpoint)
    shift = moving.setpoint.pos_enu_m[:2] - still.setpoint.pos_enu_m[:2]
    # flying north against a centre going south: a longer relative arc, and a lead southwards
    assert float(shift @ np.array([0.0, -1.0])) > 0.0
    assert np.linalg.norm(shift) > 4.0 * 160.0 / V * 0.5
