"""sitl_stub.npfg: PX4 v1.16's NPFG and the offboard PATH setpoint as FixedwingPositionControl
reads it (FW_POSCTRL_MODE_AUTO_PATH), alone and flown by the ``px4`` profile."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from sitl_stub.npfg import (
    G_M_S2,
    Npfg,
    NpfgParams,
    loiter_radius_for_curvature,
    offboard_loiter_radius_m,
    path_curvature,
)
from tests.sitl.conftest import MAV, Harness, hale_vehicle, scenario_dict

pytestmark = pytest.mark.timeout(120)

V = 14.0  # the hand test's SIH airplane
NAV_LOITER_CLOCKWISE_CURVATURE = +1.0  # navigateLoiter: path_curvature = +1/r clockwise


# ----- FixedwingPositionControl::Run() offboard branch: the curvature's sign -------------------
def test_right_turn_acceleration_gives_the_curvature_navigate_loiter_gives_a_left_circle() -> None:
    # NED: heading north, the acceleration east = a physical right (clockwise) turn of R = 80 m.
    radius = offboard_loiter_radius_m((V, 0.0, 0.0), (0.0, V * V / 80.0, 0.0))
    assert radius == pytest.approx(-80.0)  # direction = -v_hat x a_n_hat = -1
    k = path_curvature(radius)
    assert k == pytest.approx(-1.0 / 80.0)
    # navigateLoiter gives the same clockwise circle +1/r: the source's sign is the opposite.
    assert math.copysign(1.0, k) == -NAV_LOITER_CLOCKWISE_CURVATURE
    # Left turn (acceleration west): +R. The along-track part is removed first.
    assert offboard_loiter_radius_m((V, 0.0, 0.0), (3.0, -V * V / 50.0, 0.0)) == pytest.approx(50.0)
    # Heading east, acceleration south (a right turn): negative again, frame independent.
    assert offboard_loiter_radius_m((0.0, V, 0.0), (-V * V / 60.0, 0.0, 1.0)) == pytest.approx(
        -60.0
    )


def test_no_normal_acceleration_or_a_nan_component_means_no_curvature() -> None:
    assert math.isnan(offboard_loiter_radius_m((V, 0.0, 0.0), (2.0, 0.0, 0.0)))  # along track
    assert math.isnan(offboard_loiter_radius_m((V, 0.0, 0.0), (0.0, 0.0, 0.0)))
    assert math.isnan(offboard_loiter_radius_m((V, 0.0, 0.0), (0.0, 1.0, math.nan)))
    assert path_curvature(math.nan) == 0.0


@pytest.mark.parametrize("k", [1.0 / 80.0, -1.0 / 150.0])
def test_loiter_radius_for_curvature_inverts_the_firmware_formula(k: float) -> None:
    v = (3.0, -13.0)
    a = loiter_radius_for_curvature(v, k)
    assert a[0] * v[0] + a[1] * v[1] == pytest.approx(0.0, abs=1e-12)
    assert path_curvature(offboard_loiter_radius_m((*v, 0.0), (*a, 0.0))) == pytest.approx(k)


# ----- NPFG::guideToPath ------------------------------------------------------------------------
def _npfg(**over: float) -> Npfg:
    n = Npfg(NpfgParams(**over))  # type: ignore[arg-type]
    n.set_airspeed_nom(V)
    n.set_airspeed_max(V * 20.0 / 15.0)
    return n


def test_gains_period_and_track_error_bound_at_the_parameter_defaults() -> None:
    n = _npfg()
    n.guide_to_path((0.0, 30.0), (V, 0.0), (0.0, 0.0), (1.0, 0.0), (0.0, 0.0), 0.0)
    assert n.adapted_period == pytest.approx(10.0)  # NPFG_PERIOD: no wind, no upper bound
    assert n.p_gain == pytest.approx(4.0 * math.pi * 0.7 / 10.0)
    assert n.time_const == pytest.approx(7.0)
    assert n.track_error_bound == pytest.approx(V * 7.0)
    assert n.signed_track_error == pytest.approx(30.0)  # tangent x (vehicle - point): right > 0
    # Period lower bound: pi NPFG_ROLL_TC / NPFG_DAMPING x NPFG_PERIOD_SF when asked for less.
    short = _npfg(period_s=1.0)
    short.guide_to_path((0.0, 30.0), (V, 0.0), (0.0, 0.0), (1.0, 0.0), (0.0, 0.0), 0.0)
    assert short.adapted_period == pytest.approx(math.pi * 0.5 / 0.7 * 1.5)


def test_far_off_the_path_it_steers_straight_at_it_and_on_it_flies_the_feed_forward() -> None:
    n = _npfg()
    # 500 m right of a northbound path, flying north: bearing due west, no feed-forward.
    n.guide_to_path((0.0, 500.0), (V, 0.0), (0.0, 0.0), (1.0, 0.0), (0.0, 0.0), 1.0 / 80.0)
    assert n.bearing_vec == pytest.approx((0.0, -1.0))
    assert n.track_proximity == pytest.approx(0.0)
    assert n.lateral_accel == pytest.approx(-n.p_gain * V)  # 90 deg off: the left-turn maximum
    # On the path with the heading on the tangent: lateral accel = k V^2, positive = right.
    for k in (1.0 / 80.0, -1.0 / 60.0):
        n.guide_to_path((0.0, 0.0), (V, 0.0), (0.0, 0.0), (1.0, 0.0), (0.0, 0.0), k)
        assert n.track_proximity == pytest.approx(1.0)
        assert n.lateral_accel == pytest.approx(k * V * V)
        assert n.roll_setpoint == pytest.approx(math.atan(k * V * V / G_M_S2))


@pytest.mark.parametrize("ccw", [False, True])
def test_navigate_loiter_is_guide_to_path_on_the_closest_point_and_its_tangent(ccw: bool) -> None:
    # NED. The vehicle 100 m east of a 60 m circle round (10, 20): the closest point is
    # 60 m east of the centre; clockwise the tangent there points south, the curvature +1/60.
    pos, vel, wind = (10.0, 120.0), (3.0, -V), (1.0, 2.0)
    n, ref = _npfg(), _npfg()
    n.navigate_loiter((10.0, 20.0), pos, 60.0, ccw, vel, wind)
    sign = -1.0 if ccw else 1.0
    ref.guide_to_path(pos, vel, wind, (-sign, 0.0), (10.0, 80.0), sign / 60.0)
    assert n.lateral_accel == ref.lateral_accel
    assert n.roll_setpoint == ref.roll_setpoint
    # On the circle, heading along it: the feed-forward turn, right (> 0) when clockwise
    on = _npfg()
    on.navigate_loiter((0.0, 0.0), (0.0, 60.0), 60.0, ccw, (-sign * V, 0.0), (0.0, 0.0))
    assert on.lateral_accel == pytest.approx(sign * V * V / 60.0)


def test_navigate_loiter_over_the_centre_takes_the_point_along_the_ground_velocity() -> None:
    n, ref = _npfg(), _npfg()
    n.navigate_loiter((0.0, 0.0), (0.05, 0.0), 60.0, False, (0.0, V), (0.0, 0.0))
    ref.guide_to_path((0.05, 0.0), (0.0, V), (0.0, 0.0), (-1.0, 0.0), (0.0, 60.0), 1.0 / 60.0)
    assert n.lateral_accel == ref.lateral_accel
    still = _npfg()  # and due north when not moving either
    still.navigate_loiter((0.0, 0.0), (0.0, 0.0), 60.0, False, (0.0, 0.0), (0.0, 0.0))
    ref.guide_to_path((0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 1.0), (60.0, 0.0), 1.0 / 60.0)
    assert still.lateral_accel == ref.lateral_accel or (
        math.isnan(still.lateral_accel) and math.isnan(ref.lateral_accel)
    )


def test_roll_is_clipped_to_fw_r_lim_and_a_nan_input_keeps_the_last_roll() -> None:
    n = _npfg(roll_limit_rad=math.radians(50.0))
    n.guide_to_path((0.0, 0.0), (V, 0.0), (0.0, 0.0), (1.0, 0.0), (0.0, 0.0), 1.0 / 5.0)
    assert n.roll_setpoint == pytest.approx(math.radians(50.0))
    n.guide_to_path((0.0, 0.0), (V, 0.0), (0.0, 0.0), (math.nan, math.nan), (0.0, 0.0), 0.0)
    assert n.roll_setpoint == pytest.approx(math.radians(50.0))
    n.navigate_path_tangent((0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (V, 0.0), (0.0, 0.0), 0.0)
    assert n.roll_setpoint == pytest.approx(math.radians(50.0))  # zero tangent: no new command


def test_in_a_crosswind_on_the_track_the_wind_triangle_needs_no_lateral_acceleration() -> None:
    n = _npfg()
    wind = (0.0, 5.0)  # NED: blowing to the east across a northbound path
    air_vel = (math.sqrt(V * V - 25.0), -5.0)  # crabbed into the wind
    ground = (air_vel[0] + wind[0], air_vel[1] + wind[1])
    n.guide_to_path((0.0, 0.0), ground, wind, (1.0, 0.0), (0.0, 0.0), 0.0)
    assert n.air_vel_ref == pytest.approx(air_vel)
    assert n.lateral_accel == pytest.approx(0.0, abs=1e-9)


# ----- the px4 profile flying PATH setpoints ------------------------------------------------------
def _harness(**over: object) -> Harness:
    over.setdefault("turn_efficiency", 1.0)
    h = Harness(scenario_dict(hale_vehicle("px4", **over)))
    h.run(1.0)
    return h


def _path_msg(
    h: Harness,
    point_en: np.ndarray,
    alt_amsl_m: float,
    vel_en: np.ndarray,
    acc_en: np.ndarray,
) -> object:
    lat, lon, _ = h.geodetic(float(point_en[0]), float(point_en[1]))
    return MAV.MAVLink_set_position_target_global_int_message(
        0,
        1,
        1,
        MAV.MAV_FRAME_GLOBAL_INT,
        0x0C00,
        round(lat * 1e7),
        round(lon * 1e7),
        alt_amsl_m,
        float(vel_en[1]),  # NED
        float(vel_en[0]),
        0.0,
        float(acc_en[1]),
        float(acc_en[0]),
        0.0,
        0.0,
        0.0,
    )


def _fly(
    h: Harness, setpoint: Callable[[], object], seconds: float, hz: float
) -> list[tuple[float, float, float, float, float]]:
    """Stream ``setpoint()`` at ``hz`` (OFFBOARD requested after 2.5 s); (t, e, n, w, gs)."""
    base = MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    t0 = h.t_s
    t_next = t0
    requested = False
    out = []
    while h.t_s < t0 + seconds - 1e-9:
        if h.t_s >= t_next - 1e-9:
            h.send(setpoint())
            t_next += 1.0 / hz
        if not requested and h.t_s > t0 + 2.5:
            h.send(h.command_long(MAV.MAV_CMD_DO_SET_MODE, base, 6, 0))
            requested = True
        h.sim.step()
        tr = h.truth()
        out.append(
            (
                h.t_s - t0,
                float(tr.pos_enu_m[0]),
                float(tr.pos_enu_m[1]),
                tr.turn_rate_rad_s,
                tr.ground_speed_m_s,
            )
        )
    assert h.autopilot().mode == "OFFBOARD"
    return out


@pytest.mark.parametrize(("hz", "rel"), [(50.0, 0.005), (20.0, 0.025)])
@pytest.mark.parametrize("k", [1.0 / 150.0, -1.0 / 150.0, 1.0 / 400.0])
def test_own_position_and_course_with_the_acceleration_of_curvature_k_turns_at_k_v(
    k: float, hz: float, rel: float
) -> None:
    """A lateral-acceleration interface: the turn rate is k V (k > 0: right, i.e. w < 0 ENU)."""
    h = _harness()
    alt = h.sim.frame.alt_m + 100.0

    def own() -> object:
        tr = h.truth()
        v_ned = (float(tr.vel_enu_m_s[1]), float(tr.vel_enu_m_s[0]))
        a_ned = loiter_radius_for_curvature(v_ned, k)
        return _path_msg(
            h, tr.pos_enu_m[:2], alt, tr.vel_enu_m_s[:2], np.array([a_ned[1], a_ned[0]])
        )

    rows = np.array(_fly(h, own, 40.0, hz))
    w = rows[rows[:, 0] > 20.0, 3]
    speed = h.sim.vehicle(1).spec.airspeed_m_s
    # 20 Hz: the tangent is up to 50 ms old, NPFG's heading feedback takes ~1.4 % off the turn.
    assert float(np.mean(w)) == pytest.approx(-k * speed, rel=rel)
    # The acceleration sent points to the LEFT of the velocity for a right turn (k > 0).
    v_ned = (0.0, 1.0)
    a_ned = loiter_radius_for_curvature(v_ned, k)
    assert math.copysign(1.0, v_ned[0] * a_ned[1] - v_ned[1] * a_ned[0]) == -math.copysign(1.0, k)


# Real PX4 v1.16 SITL (SIH airplane, 14 m/s), circle setpoints at 20 Hz, centre fixed.
REAL_MEAN_RADIUS_M = {60.0: 77.4, 80.0: 92.9}


def _circle_run(radius_m: float, mirrored: bool, ccw: bool = False) -> tuple[float, float]:
    """Nearest point on the commanded circle, its tangent at V, V^2/R toward the centre
    (``mirrored``: the normal component's sign flipped). Mean flown radius and ground speed
    over t = 100..300 s."""
    h = _harness(airspeed_m_s=V, roll_limit_deg=50.0)  # FW_R_LIM default
    centre = np.array([0.0, 250.0])
    alt = h.sim.frame.alt_m + 100.0
    d = 1.0 if ccw else -1.0

    def on_circle() -> object:
        r = h.truth().pos_enu_m[:2] - centre
        u = r / np.linalg.norm(r)
        tangent = d * np.array([-u[1], u[0]])
        acc = -(V * V / radius_m) * u
        return _path_msg(h, centre + radius_m * u, alt, V * tangent, -acc if mirrored else acc)

    rows = np.array(_fly(h, on_circle, 300.0, 20.0))
    late = rows[rows[:, 0] > 100.0]
    radii = np.hypot(late[:, 1] - centre[0], late[:, 2] - centre[1])
    return float(np.mean(radii)), float(np.mean(late[:, 4]))


@pytest.mark.parametrize("radius_m", [60.0, 80.0])
def test_circle_setpoints_with_the_source_sign_fly_the_larger_circle_real_px4_flew(
    radius_m: float,
) -> None:
    # Model: R 60 -> 77.6 m, R 80 -> 92.9 m; the feed-forward turns the wrong way and NPFG's
    # track-error feedback has to hold the turn by itself, ~13-18 m outside the circle.
    mean_r, ground_speed = _circle_run(radius_m, mirrored=False)
    assert mean_r == pytest.approx(REAL_MEAN_RADIUS_M[radius_m], abs=1.5)
    assert ground_speed == pytest.approx(V, abs=0.1)


@pytest.mark.parametrize("radius_m", [60.0, 80.0])
def test_circle_setpoints_with_the_normal_mirrored_fly_the_commanded_circle(
    radius_m: float,
) -> None:
    mean_r, _ = _circle_run(radius_m, mirrored=True)  # model: 60.1 m, 80.1 m
    assert mean_r == pytest.approx(radius_m, abs=0.5)


def test_counter_clockwise_circle_is_enlarged_the_same_way() -> None:
    mean_r, _ = _circle_run(80.0, mirrored=False, ccw=True)
    assert mean_r == pytest.approx(REAL_MEAN_RADIUS_M[80.0], abs=1.5)


def test_straight_path_without_normal_acceleration_is_captured() -> None:
    """Zero normal acceleration: NaN loiter radius, curvature 0, NPFG captures the line."""
    h = _harness()
    speed = h.sim.vehicle(1).spec.airspeed_m_s
    alt = h.sim.frame.alt_m + 100.0
    north = np.array([0.0, 1.0])

    def line() -> object:
        n = float(h.truth().pos_enu_m[1])
        return _path_msg(h, np.array([300.0, n]), alt, speed * north, 0.5 * north)

    rows = np.array(_fly(h, line, 120.0, 20.0))
    late = rows[rows[:, 0] > 90.0]
    assert float(np.max(np.abs(late[:, 1] - 300.0))) < 0.5
    assert float(np.max(np.abs(late[:, 3]))) < 1e-3
