"""The wind and the true-airspeed scale (estimation/wind.py): the wind triangle
v_ground = k a e(heading) + W recovered from an orbit, the configuration believed in straight
flight."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation.wind import SCALE_LIMITS, WindEstimator

V = 23.5  # the configured TRUE airspeed


def _orbit(
    est: WindEstimator,
    *,
    tas: float,
    scale: float,
    wind: tuple[float, float],
    duration_s: float,
    turn_rate: float = 0.15,
    noise: float = 0.0,
    seed: int = 0,
) -> None:
    """Fly a constant turn at true airspeed ``tas``; the autopilot reports tas / scale."""
    rng = np.random.default_rng(seed)
    dt = 0.1
    for i in range(int(duration_s / dt)):
        th = turn_rate * i * dt
        vg = tas * np.array([math.cos(th), math.sin(th)]) + np.asarray(wind)
        vg = vg + rng.normal(0.0, noise, 2)
        est.update(i * dt, [vg[0], vg[1], 0.0], th, tas / scale)


def test_an_orbit_measures_the_eas_to_tas_scale_in_still_air() -> None:
    # ArduPlane SITL: 22 m/s EAS reported at 23.5 m/s true
    est = WindEstimator(V)
    _orbit(est, tas=V, scale=V / 22.0, wind=(0.0, 0.0), duration_s=120.0)
    assert est.airspeed_scale == pytest.approx(V / 22.0, rel=1e-3)
    w = est.wind_enu_m_s
    assert w is not None and float(np.hypot(*w)) < 0.05


def test_an_orbit_separates_a_wrong_configured_speed_from_the_wind() -> None:
    # configured 23.5 but flying 21 m/s true, reported as 20 m/s, in a 5 m/s wind from the West
    est = WindEstimator(V)
    _orbit(est, tas=21.0, scale=21.0 / 20.0, wind=(5.0, 0.0), duration_s=240.0, noise=0.3)
    assert est.airspeed_scale == pytest.approx(21.0 / 20.0, abs=0.01)
    w = est.wind_enu_m_s
    assert w is not None and np.allclose(w, [5.0, 0.0], atol=0.3)


def test_straight_flight_believes_the_configured_true_airspeed() -> None:
    # heading North, reporting 22 (EAS), flying the configured 23.5 true, 3 m/s wind from the West:
    # along-track wind and scale are not separable: the configuration decides
    est = WindEstimator(V)
    for i in range(600):
        est.update(0.1 * i, [3.0, V, 0.0], math.pi / 2, 22.0)
    assert est.airspeed_scale == pytest.approx(V / 22.0, rel=1e-3)
    w = est.wind_enu_m_s
    assert w is not None and np.allclose(w, [3.0, 0.0], atol=0.02)


def test_the_scale_is_bounded_and_bad_samples_are_refused() -> None:
    est = WindEstimator(V)
    est.update(0.0, [V, 0.0, 0.0], 0.0, 0.0)  # no airspeed: nothing learnt
    assert est.airspeed_scale is None and est.wind_enu_m_s is None
    est.update(0.0, [V, 0.0, 0.0], 0.0, 1.0)  # a reported 1 m/s: k0 = 23.5, out of bounds
    assert est.airspeed_scale == SCALE_LIMITS[1]
    # the wind that goes with the bounded scale: v_ground - k a e(heading)
    assert est._wind is not None
    np.testing.assert_allclose(est._wind, [V - SCALE_LIMITS[1] * 1.0, 0.0], rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="heading_rad"):
        est.update(1.0, [V, 0.0, 0.0], math.nan, 22.0)
    with pytest.raises(ValueError, match="vel_enu_m_s"):
        est.update(1.0, [math.inf, 0.0, 0.0], 0.0, 22.0)


def test_reset_forgets_everything() -> None:
    est = WindEstimator(V)
    _orbit(est, tas=V, scale=1.1, wind=(2.0, 1.0), duration_s=60.0)
    est.reset()
    assert est.airspeed_scale is None and est.wind_enu_m_s is None


def test_a_slip_across_the_nose_averages_out_over_the_laps() -> None:
    # ArduPlane SITL's plane slips in its turns: the air velocity is ~1.5 degrees off the nose.
    # The error turns with the heading; fitted over laps the wind stays at zero.
    est = WindEstimator(V)
    slip = math.radians(1.5)
    dt, worst = 0.1, 0.0
    for i in range(3000):  # 300 s, a lap every 35 s
        th = 2.0 * math.pi * i * dt / 35.0
        vg = V * np.array([math.cos(th + slip), math.sin(th + slip)])
        est.update(i * dt, [vg[0], vg[1], 0.0], th, 22.0)
        w = est.wind_enu_m_s
        if i * dt >= 60.0 and w is not None:
            worst = max(worst, float(np.hypot(*w)))
    assert worst < 0.25 * V * math.sin(slip)  # unfitted, the wind would be the whole 0.62 m/s


def test_a_real_loss_of_airspeed_is_not_scaled_away() -> None:
    # straight flight at 22 m/s EAS (23.5 true), then the engine fails and the airspeed decays
    # to 16 m/s EAS over 60 s: the true airspeed estimate must follow it down (the envelope
    # monitor's floor judges it), not be scaled back to the configured V
    est = WindEstimator(V)
    k0 = V / 22.0
    for i in range(1200):  # 120 s at 10 Hz
        t = 0.1 * i
        eas = 22.0 if t < 60.0 else 22.0 - 6.0 * (t - 60.0) / 60.0
        est.update(t, [0.0, k0 * eas, 0.0], math.pi / 2, eas)
    k = est.airspeed_scale
    assert k is not None and k * 16.0 == pytest.approx(k0 * 16.0, rel=0.01)


def test_an_airspeed_lost_from_the_engagement_on_is_not_scaled_away() -> None:
    # PX4 with a fixed thrust: engaged at its 13.5 m/s cruise (14 true), the airspeed decays at
    # once by 1 m/s every second; the true airspeed estimate must fall with it
    est = WindEstimator(14.0)
    k0 = 14.0 / 13.5
    for i in range(60):  # 6 s at 10 Hz
        cas = 13.5 - 1.0 * 0.1 * i
        est.update(0.1 * i, [k0 * cas, 0.0, 0.0], 0.0, cas)
    k = est.airspeed_scale
    assert k is not None and k == pytest.approx(k0, rel=0.01)


def test_scalar_sums_agree_with_the_normal_equations_in_matrices() -> None:
    """The update keeps sum dt H^T H and sum dt H^T v_g as scalars (issue 12 §4: 50 Hz):
    the fit must be the one the matrix form solves, H = [[a c, 1, 0], [a s, 0, 1]]."""
    from companion.estimation import wind as wind_mod

    rng = np.random.default_rng(7)
    est = WindEstimator(V)
    m, b, t = np.zeros((3, 3)), np.zeros(3), 0.0
    last_t: float | None = None
    for i in range(3000):
        # jittered intervals, a gap and a repeated stamp, a slowing and turning aircraft
        t += 0.0 if i == 500 else (2.5 if i == 900 else rng.uniform(0.01, 0.05))
        th = 0.2 * t + rng.normal(0.0, 0.05)
        a = 21.0 + 1.5 * math.sin(0.01 * t)
        vg = 23.0 * np.array([math.cos(th), math.sin(th)]) + [3.0, -2.0] + rng.normal(0, 0.3, 2)
        est.update(t, [vg[0], vg[1], 0.5], th, a)
        dt = (
            wind_mod.FIRST_SAMPLE_S
            if last_t is None
            else min(max(t - last_t, 0.0), wind_mod.MAX_GAP_S)
        )
        last_t = t
        h = np.array([[a * math.cos(th), 1.0, 0.0], [a * math.sin(th), 0.0, 1.0]])
        forget = math.exp(-dt / wind_mod.WINDOW_S)
        m = forget * m + dt * (h.T @ h)
        b = forget * b + dt * (h.T @ vg)
        if i % 250 == 249:
            a0 = est._airspeed_mean
            assert a0 is not None
            prior = np.diag(
                [wind_mod.PRIOR_S * a0**2, wind_mod.WIND_PRIOR_S, wind_mod.WIND_PRIOR_S]
            )
            x = np.linalg.solve(m + prior, b + prior[:, 0] * V / a0)
            est._solve(a0)  # the fit on the sums so far, as the 5 Hz re-solve does
            assert est.airspeed_scale == pytest.approx(float(x[0]), rel=1e-12)
            assert est._wind is not None
            assert np.allclose(est._wind, x[1:], rtol=1e-11, atol=1e-12)
