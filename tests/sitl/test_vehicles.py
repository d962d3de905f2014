"""HALE (eq. 2.1) and MALE (eq. 2.5) kinematics of the simulator against closed forms."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from sitl_stub.scenario import G_M_S2, VehicleSpec
from sitl_stub.vehicles import (
    TECS_TIME_CONST_S,
    HaleInputs,
    HaleVehicle,
    MaleVehicle,
    attitude_matrix,
    bank_response,
    euler_from_matrix,
    expm_so3,
    hat,
    make_vehicle,
)

ZERO = np.zeros(3)


def hale_spec(**kw: object) -> VehicleSpec:
    base = VehicleSpec(
        model="hale",
        airspeed_m_s=20.0,
        roll_limit_deg=45.0,
        r_min_m=80.0,
        start_enu_m=(10.0, -5.0, 100.0),
        heading_deg=30.0,
    )
    return dataclasses.replace(base, **kw)  # type: ignore[arg-type]


def male_spec(**kw: object) -> VehicleSpec:
    return dataclasses.replace(hale_spec(model="male"), **kw)  # type: ignore[arg-type]


def bank_for_rate(w: float, v: float, eff: float = 1.0) -> float:
    """Aviation bank (> 0 right wing down) that turns at w (> 0 left)."""
    return -math.atan(w * v / (eff * G_M_S2))


def test_full_circle_returns_to_start_after_2pi_r_over_v() -> None:
    spec = hale_spec()
    veh = HaleVehicle(spec)
    p0 = veh.truth().pos_enu_m
    h0 = veh.truth().heading_rad
    period = 2 * math.pi * spec.r_min_m / spec.airspeed_m_s
    n = 1000
    left = np.array([-math.sin(h0), math.cos(h0), 0.0])
    centre = p0 + spec.r_min_m * left
    for _ in range(n):
        # The roll limit asks for a tighter turn than r_min: the V / r_min limit binds.
        veh.step(period / n, ZERO, bank_cmd_rad=-math.radians(45.0))
        dist = np.linalg.norm(veh.truth().pos_enu_m[:2] - centre[:2])
        assert dist == pytest.approx(80.0, abs=1e-9)
    t = veh.truth()
    assert t.t_s == pytest.approx(period)
    np.testing.assert_allclose(t.pos_enu_m, p0, atol=1e-8)
    assert math.cos(t.heading_rad - h0) == pytest.approx(1.0, abs=1e-12)
    assert t.turn_rate_rad_s == pytest.approx(spec.airspeed_m_s / spec.r_min_m)


def test_straight_flight() -> None:
    veh = HaleVehicle(hale_spec())
    for _ in range(500):
        veh.step(0.02, ZERO, bank_cmd_rad=0.0)
    t = veh.truth()
    h = math.radians(30.0)
    expected = np.array([10.0, -5.0, 100.0]) + 20.0 * 10.0 * np.array([math.cos(h), math.sin(h), 0])
    np.testing.assert_allclose(t.pos_enu_m, expected, atol=1e-9)
    np.testing.assert_allclose(t.vel_enu_m_s, t.air_vel_enu_m_s)
    assert t.ground_speed_m_s == pytest.approx(20.0)


@pytest.mark.parametrize("eff", [1.0, 0.75])
def test_turn_rate_below_limit_is_eff_g_tan_bank_over_v(eff: float) -> None:
    spec = hale_spec(turn_efficiency=eff, r_min_m=40.0)
    veh = HaleVehicle(spec)
    bank = math.radians(20.0)  # right wing down: a right (clockwise) turn
    w = -eff * G_M_S2 * math.tan(bank) / 20.0
    assert abs(w) < 20.0 / 40.0
    p0, h0 = veh.truth().pos_enu_m.copy(), veh.truth().heading_rad
    for _ in range(300):
        veh.step(0.05, ZERO, bank_cmd_rad=bank)
    t = veh.truth()
    assert t.turn_rate_rad_s == pytest.approx(w, rel=1e-12)
    assert t.roll_rad == pytest.approx(bank)
    # Radius of the flown circle: V / |w| = V^2 / (eff g tan(bank)).
    radius = 20.0**2 / (eff * G_M_S2 * math.tan(bank))
    right = np.array([math.sin(h0), -math.cos(h0), 0.0])
    centre = p0 + radius * right
    assert np.linalg.norm(t.pos_enu_m[:2] - centre[:2]) == pytest.approx(radius, rel=1e-10)


def test_turn_rate_limit_and_roll_limit() -> None:
    spec = hale_spec()
    veh = HaleVehicle(spec)
    veh.step(0.1, ZERO, bank_cmd_rad=math.radians(80.0))
    t = veh.truth()
    assert t.roll_rad == pytest.approx(math.radians(45.0))  # clipped to roll_limit_deg
    assert t.turn_rate_rad_s == pytest.approx(-20.0 / 80.0)  # clipped to V / r_min


def test_bank_delay_is_a_dead_time_before_the_lag() -> None:
    """bank_delay_s: the step response of the lag, shifted by the dead time (whole steps)."""
    tau, delay, cmd, dt = 0.25, 0.4, 0.3, 0.02
    veh = HaleVehicle(hale_spec(bank_lag_s=tau, bank_delay_s=delay, r_min_m=30.0))
    n_dead = round(delay / dt)
    for k in range(1, 101):
        veh.step(dt, ZERO, bank_cmd_rad=cmd)
        shifted = max(0, k - n_dead)
        assert veh.truth().roll_rad == pytest.approx(cmd * (1 - math.exp(-shifted * dt / tau)))
    # a command reversed late is flown late: the bank keeps rising for the dead time
    peak = veh.truth().roll_rad
    for _ in range(n_dead):
        veh.step(dt, ZERO, bank_cmd_rad=-cmd)
    assert veh.truth().roll_rad >= peak


def test_bank_rate_limit_slews_then_the_lag_takes_over() -> None:
    """bank_rate_max_deg_s (ArduPlane RLL2SRV_RMAX): a bank reversal far from the command
    slews at the limit, then settles as the first-order lag, with a continuous rate; the
    stepped response agrees with an Euler integration of phi' = clip((cmd - phi) / tau, +-R)."""
    tau, rate_deg_s, dt = 0.25, 90.0, 0.02
    veh = HaleVehicle(
        hale_spec(bank_lag_s=tau, bank_rate_max_deg_s=rate_deg_s, roll_limit_deg=60.0)
    )
    rate = math.radians(rate_deg_s)
    cmd = math.radians(-45.0)
    phi, h = 0.0, 1e-5
    for k in range(1, 101):
        veh.step(dt, ZERO, bank_cmd_rad=cmd)
        for _ in range(round(dt / h)):
            phi += max(-rate * h, min(rate * h, (cmd - phi) / tau * h))
        assert veh.truth().roll_rad == pytest.approx(phi, abs=1e-5)
        if k * dt < (math.radians(45.0) - rate * tau) / rate:
            assert veh.truth().roll_rad == pytest.approx(-rate * k * dt, abs=1e-12)
    assert veh.truth().roll_rad == pytest.approx(cmd, abs=1e-3)  # 7 lags after the slew
    # within R tau of the command it is the plain lag
    assert bank_response(0.0, 0.1, 0.3, tau, rate) == pytest.approx(0.1 * (1 - math.exp(-1.2)))
    # no lag: a pure slew, stopping at the command
    assert bank_response(0.0, 0.5, 0.2, 0.0, rate) == pytest.approx(rate * 0.2)
    assert bank_response(0.0, 0.1, 0.2, 0.0, rate) == 0.1
    assert bank_response(0.2, 0.1, 0.0, 0.0, math.inf) == 0.2  # no time, no change
    assert bank_response(0.2, 0.1, 0.1, 0.0, math.inf) == 0.1  # no lag, no limit: at once
    with pytest.raises(ValueError, match="rate_max"):
        bank_response(0.0, 0.1, 0.2, 0.25, 0.0)
    for bad in (-1.0, math.nan):
        with pytest.raises(ValueError, match="bank_rate_max_deg_s"):
            hale_spec(bank_rate_max_deg_s=bad)


def test_bank_lag_step_response_matches_first_order_closed_form() -> None:
    tau, cmd, v = 0.5, -0.4, 20.0
    spec = hale_spec(bank_lag_s=tau, r_min_m=30.0)
    veh = HaleVehicle(spec)
    h0 = veh.truth().heading_rad
    dt = 0.02
    for k in range(1, 151):
        veh.step(dt, ZERO, bank_cmd_rad=cmd)
        assert veh.truth().roll_rad == pytest.approx(cmd * (1 - math.exp(-k * dt / tau)), abs=1e-12)
    t_end = 150 * dt

    def rate(t: float) -> float:
        return -G_M_S2 * math.tan(cmd * (1 - math.exp(-t / tau))) / v

    heading, _ = quad(rate, 0.0, t_end, epsabs=1e-12)
    assert veh.truth().heading_rad - h0 == pytest.approx(heading, abs=1e-7)


def test_hale_constant_wind_follows_closed_form_trochoid() -> None:
    spec = hale_spec(r_min_m=60.0)
    wind = np.array([4.0, -3.0, 0.0])
    v, w = 20.0, 20.0 / 60.0
    h0 = math.radians(30.0)
    p0 = np.array(spec.start_enu_m)
    for dt in (0.02, 0.7):  # exact integration: the step size does not matter
        veh = HaleVehicle(spec)
        t = 0.0
        for _ in range(int(60.0 / dt)):
            veh.step(dt, wind, bank_cmd_rad=-1.2)
            t += dt
            h = h0 + w * t
            ref = p0 + np.array(
                [v / w * (math.sin(h) - math.sin(h0)), v / w * (math.cos(h0) - math.cos(h)), 0.0]
            )
            np.testing.assert_allclose(veh.truth().pos_enu_m, ref + wind * t, atol=1e-8)
        truth = veh.truth()
        np.testing.assert_allclose(truth.vel_enu_m_s, truth.air_vel_enu_m_s + wind)


def test_male_stays_orthonormal_over_1e5_steps() -> None:
    veh = MaleVehicle(male_spec(body_rate_limits_rad_s=(1.0, 0.5, 0.5)))
    rng = np.random.default_rng(3)
    rates = rng.uniform(-1.0, 1.0, size=(1000, 3))
    for k in range(100_000):
        veh.step(0.01, ZERO, body_rates_cmd_flu_rad_s=rates[k % 1000])
    r = veh.truth().body_to_enu
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-9)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-9)


def test_male_level_yaw_only_matches_hale() -> None:
    w = 0.2
    hale = HaleVehicle(hale_spec())
    male = MaleVehicle(male_spec())
    wind = np.array([2.0, 1.0, 0.0])
    for _ in range(2000):
        hale.step(0.02, wind, bank_cmd_rad=bank_for_rate(w, 20.0))
        male.step(0.02, wind, body_rates_cmd_flu_rad_s=np.array([0.0, 0.0, w]))
    a, b = hale.truth(), male.truth()
    np.testing.assert_allclose(b.pos_enu_m, a.pos_enu_m, atol=1e-8)
    assert b.heading_rad == pytest.approx(a.heading_rad, abs=1e-10)
    assert b.turn_rate_rad_s == pytest.approx(a.turn_rate_rad_s, abs=1e-10)
    assert b.pitch_rad == pytest.approx(0.0, abs=1e-12)


def test_male_step_matches_ode_solver() -> None:
    u = np.array([0.05, -0.08, 0.2])
    spec = male_spec(body_rate_limits_rad_s=(1.0, 1.0, 1.0))
    veh = MaleVehicle(spec)
    r0 = veh.truth().body_to_enu
    x0 = veh.truth().pos_enu_m
    for _ in range(10):
        veh.step(1.0, ZERO, body_rates_cmd_flu_rad_s=u)  # coarse steps, exact for constant u

    def rhs(_t: float, y: np.ndarray) -> np.ndarray:
        r = y[3:].reshape(3, 3)
        return np.concatenate([r[:, 0] * 20.0, (r @ hat(u)).ravel()])

    sol = solve_ivp(rhs, (0.0, 10.0), np.concatenate([x0, r0.ravel()]), rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(veh.truth().pos_enu_m, sol.y[:3, -1], atol=1e-6)
    np.testing.assert_allclose(veh.truth().body_to_enu, sol.y[3:, -1].reshape(3, 3), atol=1e-8)


def test_male_rates_clipped_per_axis() -> None:
    veh = MaleVehicle(male_spec(body_rate_limits_rad_s=(1.0, 0.3, 0.2)))
    veh.step(0.01, ZERO, body_rates_cmd_flu_rad_s=np.array([5.0, -5.0, 5.0]))
    np.testing.assert_allclose(veh.truth().body_rates_flu_rad_s, [1.0, -0.3, 0.2])


def test_attitude_conventions() -> None:
    r = attitude_matrix(0.3, 0.2, 0.4)
    # Against the product of elementary rotations (exp of the axis generators).
    rz = expm_so3(np.array([0.0, 0.0, 0.3]))
    ry = expm_so3(np.array([0.0, -0.2, 0.0]))
    rx = expm_so3(np.array([0.4, 0.0, 0.0]))
    np.testing.assert_allclose(r, rz @ ry @ rx, atol=1e-15)
    assert euler_from_matrix(r) == pytest.approx((0.3, 0.2, 0.4))
    assert r[2, 1] > 0  # positive roll: right wing down, so the left (body y) wing goes up
    assert r[2, 0] > 0  # positive pitch: nose up
    np.testing.assert_allclose(expm_so3(np.array([0.0, 0.0, 0.3])), attitude_matrix(0.3, 0, 0))


def test_make_vehicle_and_bad_input() -> None:
    assert isinstance(make_vehicle(hale_spec()), HaleVehicle)
    male = make_vehicle(male_spec())
    assert isinstance(male, MaleVehicle)
    veh = HaleVehicle(hale_spec())
    with pytest.raises(ValueError, match="dt_s"):
        veh.step(float("nan"), ZERO, bank_cmd_rad=0.0)
    with pytest.raises(ValueError, match="bank_cmd_rad"):
        veh.step(0.1, ZERO, bank_cmd_rad=float("inf"))
    with pytest.raises(ValueError, match="wind_enu_m_s"):
        veh.step(0.1, np.array([1.0, math.nan, 0.0]), bank_cmd_rad=0.0)
    with pytest.raises(ValueError, match="body_rates_cmd_flu_rad_s"):
        male.step(0.1, ZERO, body_rates_cmd_flu_rad_s=np.array([0.0, math.nan, 0.0]))
    with pytest.raises(ValueError, match="model"):
        HaleVehicle(male_spec())
    with pytest.raises(ValueError, match="r_min_m"):
        hale_spec(r_min_m=0.0)
    with pytest.raises(ValueError, match="airspeed_m_s"):
        hale_spec(airspeed_m_s=math.nan)


# ----- HALE longitudinal state and rudder (ArduPlane's forced inputs) ------------------------


def test_tecs_returns_to_its_height_first_order_at_the_trim_airspeed() -> None:
    veh = HaleVehicle(hale_spec())
    inputs = HaleInputs(altitude_m=110.0)  # 10 m up: 2 m/s at first, inside TECS_CLMB_MAX
    for k in range(1, 1501):
        veh.step(0.02, ZERO, bank_cmd_rad=0.0, inputs=inputs)
        t = veh.truth()
        expected = 110.0 - 10.0 * math.exp(-k * 0.02 / TECS_TIME_CONST_S)
        assert float(t.pos_enu_m[2]) == pytest.approx(expected, abs=1e-5)
        assert t.airspeed_m_s == 20.0  # TECS's throttle adds exactly the climb's energy
    assert t.pitch_rad == pytest.approx(math.asin(float(t.vel_enu_m_s[2]) / 20.0))


def test_tecs_brings_the_airspeed_back_after_a_forced_throttle() -> None:
    veh = HaleVehicle(hale_spec())
    for _ in range(500):  # 10 s at full throttle, TECS's pitch sharing the energy out
        veh.step(0.02, ZERO, bank_cmd_rad=0.0, inputs=HaleInputs(throttle=1.0))
    t = veh.truth()
    assert t.airspeed_m_s > 22.0 and float(t.pos_enu_m[2]) > 105.0
    for _ in range(1500):  # 30 s = 6 time constants of TECS again
        veh.step(0.02, ZERO, bank_cmd_rad=0.0)
    t = veh.truth()
    assert t.airspeed_m_s == pytest.approx(20.0, abs=0.05)
    assert float(t.pos_enu_m[2]) == pytest.approx(100.0, abs=0.2)


def test_forced_trim_pitch_is_level_and_pitch_zero_trades_height_for_airspeed() -> None:
    trim = HaleVehicle(hale_spec())
    level = HaleVehicle(hale_spec())
    for _ in range(500):
        trim.step(0.02, ZERO, bank_cmd_rad=0.0, inputs=HaleInputs(pitch_rad=math.radians(2.5)))
        level.step(0.02, ZERO, bank_cmd_rad=0.0)
    np.testing.assert_allclose(trim.truth().pos_enu_m, level.truth().pos_enu_m, atol=1e-9)
    assert trim.truth().airspeed_m_s == pytest.approx(20.0, abs=1e-12)
    veh = HaleVehicle(hale_spec())
    e0 = 100.0 + 20.0**2 / (2 * G_M_S2)
    for _ in range(1500):  # 30 s at pitch 0, TECS's throttle holding the energy
        veh.step(0.02, ZERO, bank_cmd_rad=0.0, inputs=HaleInputs(100.0, pitch_rad=0.0))
    t = veh.truth()
    assert float(t.pos_enu_m[2]) < 90.0  # sinks: level flight needs the trim pitch
    assert t.airspeed_m_s > 24.0
    energy = float(t.pos_enu_m[2]) + t.airspeed_m_s**2 / (2 * G_M_S2)
    assert energy == pytest.approx(e0, abs=1e-3)
    assert t.pitch_rad < 0.0 and float(t.vel_enu_m_s[2]) < 0.0


def test_a_full_rudder_against_a_39_degree_bank_cancels_the_turn() -> None:
    # Calibration (real ArduPlane SITL, 0x47 with the heading in q): "banked 39 degrees and
    # flew a straight line"; calc_nav_yaw_coordinated flies the forced yaw as the rudder.
    spec = hale_spec(turn_efficiency=0.75, roll_limit_deg=60.0, r_min_m=5.0)
    bank = math.radians(39.0)  # right wing down: a right turn
    for rudder, factor in ((-1.0, 0.0), (0.0, 1.0), (1.0, 2.0), (-0.5, 0.5)):
        veh = HaleVehicle(spec)
        veh.step(0.02, ZERO, bank_cmd_rad=bank, inputs=HaleInputs(rudder=rudder))
        coordinated = -0.75 * G_M_S2 * math.tan(bank) / 20.0
        assert veh.truth().turn_rate_rad_s == pytest.approx(factor * coordinated, abs=1e-12)


def test_rudder_drag_costs_energy_and_a_skid_climbs_a_slip_sinks() -> None:
    ends = {}
    for rudder in (1.0, 0.0, -1.0):
        veh = HaleVehicle(hale_spec(roll_limit_deg=60.0, r_min_m=5.0))
        for _ in range(500):  # 10 s at the trim pitch, 30 deg right bank, throttle at trim
            veh.step(
                0.02,
                ZERO,
                bank_cmd_rad=math.radians(30.0),
                inputs=HaleInputs(pitch_rad=math.radians(2.5), rudder=rudder, throttle=2 / 7),
            )
        t = veh.truth()
        up = float(t.pos_enu_m[2])
        ends[rudder] = (up, up + t.airspeed_m_s**2 / (2 * G_M_S2))
    assert ends[1.0][0] > ends[0.0][0] > ends[-1.0][0]  # skid (with the bank) up, slip down
    assert ends[1.0][0] > 100.0
    # Wings level at the trim pitch and throttle the rudder's drag alone costs energy:
    # dot(E) = -RUDDER_DRAG_G V_t = -2 m/s.
    veh = HaleVehicle(hale_spec())
    veh.step(0.02, ZERO, bank_cmd_rad=0.0, inputs=HaleInputs(None, math.radians(2.5), 1.0, 2 / 7))
    t = veh.truth()
    energy = float(t.pos_enu_m[2]) + t.airspeed_m_s**2 / (2 * G_M_S2)
    assert energy - (100.0 + 20.0**2 / (2 * G_M_S2)) == pytest.approx(-0.04, rel=5e-3)


def test_input_port_carries_the_autopilot_inputs_to_the_next_step() -> None:
    veh = HaleVehicle(hale_spec())
    truth = veh.truth()
    assert truth.input_port is veh.input_port
    truth.input_port.inputs = HaleInputs(altitude_m=120.0)
    veh.step(1.0, ZERO, bank_cmd_rad=0.0)
    assert float(veh.truth().pos_enu_m[2]) > 100.0
    with pytest.raises(ValueError, match="rudder"):
        veh.step(0.1, ZERO, bank_cmd_rad=0.0, inputs=HaleInputs(rudder=1.5))
    with pytest.raises(ValueError, match="throttle"):
        veh.step(0.1, ZERO, bank_cmd_rad=0.0, inputs=HaleInputs(throttle=-0.1))
    with pytest.raises(ValueError, match="pitch_rad"):
        veh.step(0.1, ZERO, bank_cmd_rad=0.0, inputs=HaleInputs(pitch_rad=math.nan))
