"""Behaviour on real target motion: stops, restarts, U-turns, climbs, irregular links, velocity."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import TargetEstimator
from tests.estimation.sim import ConstantVelocityKf, arc_position, integrate

MODELS = ("ekf", "imm")  # the cv choice is a baseline, not held to these


@pytest.fixture(params=MODELS)
def model(request: pytest.FixtureRequest) -> str:
    return str(request.param)


def assert_spd(p: np.ndarray) -> None:
    assert np.array_equal(p, p.T)
    np.linalg.cholesky(p)  # raises LinAlgError unless positive definite


def filter_cov(est: TargetEstimator) -> np.ndarray:
    """The EKF's covariance, or (any model) the estimate's position and velocity covariances."""
    if est.model == "ekf":
        return est.covariance
    t = est.last_update_t_s
    assert t is not None
    now = est.predict(t)
    out = np.zeros((6, 6))
    out[:3, :3], out[3:, 3:] = now.pos_cov_m2, now.vel_cov_m2_s2
    return out


def feed(
    est: TargetEstimator,
    times: np.ndarray,
    pos: np.ndarray,
    rng: np.random.Generator,
    vel: np.ndarray | None = None,
    check: bool = True,
) -> None:
    for k, t in enumerate(times):
        z = pos[k] + rng.normal(0.0, 3.0, 3)
        v = None if vel is None else vel[k] + rng.normal(0.0, 0.3, 3)
        assert est.update(float(t), z, v), f"sample {k} at t={t} refused: {dict(est.rejections)}"
        if check:
            assert_spd(filter_cov(est))


def test_stationary_target_keeps_a_sane_bounded_estimate(model: str) -> None:
    rng = np.random.default_rng(0)
    est = TargetEstimator(model=model, pos_std_m=3.0)
    truth = np.array([40.0, -25.0, 3.0])
    turn_rates, cov_traces, fc_traces, fc_errors = [], [], [], []
    for k in range(1200):  # 10 minutes at 2 Hz
        t = 0.5 * k
        assert est.update(t, truth + rng.normal(0.0, 3.0, 3))
        p = filter_cov(est)
        assert_spd(p)
        if t > 10.0:
            turn_rates.append(est.predict(t).turn_rate_rad_s)
            cov_traces.append(np.trace(p))
            fc = est.predict(t + 60.0)
            fc_traces.append(np.trace(fc.pos_cov_m2))
            fc_errors.append(float(np.linalg.norm(fc.pos_enu_m - truth)))
            assert not fc.heading_known
    # Sane a minute ahead: the EKF within 5 m, the IMM once 12 m off (a transient weight on a
    # moving model), both 2 m RMS.
    assert math.sqrt(float(np.mean(np.square(fc_errors)))) < 3.0
    assert max(fc_errors) < (6.0 if model == "ekf" else 15.0)
    assert max(abs(w) for w in turn_rates) < 0.05  # no spinning heading
    # No blow-up: the filter's and the forecast's covariances stay level over ten minutes. The
    # IMM's mixture widens for a moment while a moving model holds some probability, and its
    # forecast's is extrapolated (conservatively) until its record reaches 60 s, at t = 75 s.
    settled = 0 if model == "ekf" else 140
    for traces in (cov_traces, fc_traces[settled:]):
        assert np.mean(traces[-200:]) < 1.2 * np.mean(traces[:200])
        assert max(traces) < (3.0 if model == "ekf" else 5.0) * np.median(traces)
    p60 = est.predict(0.5 * 1199 + 60.0)
    assert p60.speed_m_s < 0.5
    e = p60.pos_enu_m - truth
    assert e @ np.linalg.solve(p60.pos_cov_m2, e) < 16.0  # and it covers the truth


def stop_and_go_profile(t: float) -> tuple[float, float]:
    """12 m/s east, brake to a stop at 20 s, wait 10 s, pull away north (turning the corner)."""
    if t < 14.0:
        v = 12.0
    elif t < 20.0:
        v = 12.0 - 2.0 * (t - 14.0)
    elif t < 30.0:
        v = 0.0
    else:
        v = min(2.0 * (t - 30.0), 12.0)
    w = (math.pi / 2) / 3.0 if 30.0 <= t < 33.0 else 0.0
    return v, w


def test_stop_and_go_with_a_new_direction_is_followed_without_rejections(model: str) -> None:
    rng = np.random.default_rng(1)
    times = np.arange(0.0, 60.0, 0.2)
    pos, vel, _ = integrate(
        times, lambda t: stop_and_go_profile(t)[0], lambda t: stop_and_go_profile(t)[1]
    )
    est = TargetEstimator(model=model, pos_std_m=3.0)
    feed(est, times[times < 25.0], pos[times < 25.0], rng)
    stopped = est.predict(25.0)
    assert stopped.speed_m_s < 1.5
    assert np.linalg.norm(stopped.pos_enu_m - pos[times < 25.0][-1]) < 6.0
    feed(est, times[times >= 25.0], pos[times >= 25.0], rng)
    assert sum(est.rejections.values()) == 0
    end = est.predict(float(times[-1]))
    assert end.heading_known
    assert abs(math.remainder(end.heading_rad - math.pi / 2, 2 * math.pi)) < math.radians(8)
    assert end.speed_m_s == pytest.approx(12.0, abs=1.5)
    ahead = est.predict(float(times[-1]) + 5.0).pos_enu_m
    assert np.linalg.norm(ahead - (pos[-1] + 5.0 * vel[-1])) < 12.0


def test_u_turn_is_followed_and_the_new_heading_found(model: str) -> None:
    rng = np.random.default_rng(2)
    times = np.arange(0.0, 50.0, 0.2)

    def w(t: float) -> float:
        return math.pi / 8.0 if 20.0 <= t < 28.0 else 0.0

    pos, vel, _ = integrate(times, lambda t: 10.0, w, heading0_rad=0.3)
    est = TargetEstimator(model=model, pos_std_m=3.0)
    feed(est, times, pos, rng)
    assert est.rejections["gate"] == 0
    end = est.predict(float(times[-1]))
    assert abs(math.remainder(end.heading_rad - (0.3 + math.pi), 2 * math.pi)) < math.radians(8)
    assert np.linalg.norm(end.vel_enu_m_s - vel[-1]) < 1.5


def test_climbing_turn_3d_figure_25(model: str) -> None:
    rng = np.random.default_rng(3)
    times = np.arange(0.0, 100.0, 0.2)
    pos, _, _ = integrate(times, lambda t: 10.0, lambda t: 0.08, lambda t: 2.0)
    est, base = TargetEstimator(model=model, pos_std_m=3.0), ConstantVelocityKf(1.0, 3.0)
    ours, cv, climb, turn = [], [], [], []
    for k, t in enumerate(times[:450]):
        z = pos[k] + rng.normal(0.0, 3.0, 3)
        assert est.update(float(t), z)
        base.update(float(t), z)
        if t >= 30.0:
            ours.append(np.sum((est.predict(float(t) + 10.0).pos_enu_m - pos[k + 50]) ** 2))
            cv.append(np.sum((base.predict(float(t) + 10.0) - pos[k + 50]) ** 2))
            p = est.predict(float(t))
            climb.append(p.vel_enu_m_s[2] - 2.0)
            turn.append(p.turn_rate_rad_s - 0.08)
    assert math.sqrt(np.mean(np.square(climb))) < 0.3
    assert math.sqrt(np.mean(np.square(turn))) < 0.02
    assert math.sqrt(np.mean(ours)) < 0.5 * math.sqrt(np.mean(cv))


def test_velocity_samples_are_used_and_help(model: str) -> None:
    """GLOBAL_POSITION_INT vx/vy/vz (or FOLLOW_TARGET with velocity) vs positions alone."""
    times = np.arange(0.0, 60.0, 0.2)
    pos, vel, _ = integrate(times, lambda t: 10.0, lambda t: 0.1, heading0_rad=1.0)
    errs = {}
    for with_vel in (False, True):
        rng = np.random.default_rng(4)
        est = TargetEstimator(model=model, pos_std_m=3.0, vel_std_m_s=0.3)
        sq = []
        for k, t in enumerate(times):
            v = vel[k] + rng.normal(0.0, 0.3, 3) if with_vel else None
            assert est.update(float(t), pos[k] + rng.normal(0.0, 3.0, 3), v)
            if k == 0:
                assert est.predict(0.0).heading_known == with_vel
            if t >= 10.0:
                truth = arc_position(float(t) + 10.0, 10.0, 0.1, 1.0)
                sq.append(np.sum((est.predict(float(t) + 10.0).pos_enu_m - truth) ** 2))
        errs[with_vel] = math.sqrt(float(np.mean(sq)))
    assert errs[True] < 0.8 * errs[False]


def test_irregular_sample_intervals_1_to_10_hz(model: str) -> None:
    rng = np.random.default_rng(5)
    dts = rng.uniform(0.1, 1.0, 300)
    times = np.cumsum(dts)
    pos, _, _ = integrate(times, lambda t: 9.0, lambda t: -0.07, heading0_rad=2.0)
    est = TargetEstimator(model=model, pos_std_m=3.0)
    feed(est, times, pos, rng)
    assert sum(est.rejections.values()) == 0
    p = est.predict(float(times[-1]))
    assert p.turn_rate_rad_s == pytest.approx(-0.07, abs=0.02)
    assert np.linalg.norm(p.pos_enu_m - pos[-1]) < 5.0


def test_long_random_run_keeps_the_covariance_positive_definite_and_bounded(model: str) -> None:
    """Random manoeuvres, rates and hostile samples; Cholesky after every step."""
    rng = np.random.default_rng(6)
    est = TargetEstimator(model=model, pos_std_m=3.0)
    t, p_true, th, v, w = 0.0, np.zeros(3), 0.0, 8.0, 0.0
    for _ in range(2500):
        dt = rng.uniform(0.1, 1.0)
        v = float(np.clip(v + rng.normal(0.0, 1.0) * math.sqrt(dt), 0.0, 25.0))
        if rng.random() < 0.01:
            v = 0.0  # sudden stop
        w = float(np.clip(w + rng.normal(0.0, 0.05) * math.sqrt(dt), -0.4, 0.4))
        p_true = p_true + dt * np.array([v * math.cos(th), v * math.sin(th), rng.normal(0.0, 0.5)])
        th += w * dt
        t += dt
        z = p_true + rng.normal(0.0, 3.0, 3)
        roll = rng.random()
        if roll < 0.02:
            z[rng.integers(3)] = math.nan
        elif roll < 0.04:
            z = z + rng.normal(0.0, 500.0, 3)
        elif roll < 0.05:
            est.update(t - rng.uniform(0.0, 2.0), z)  # stale copy
        vel = (
            np.array([v * math.cos(th), v * math.sin(th), 0.0]) + rng.normal(0.0, 0.5, 3)
            if rng.random() < 0.3
            else None
        )
        est.update(t, z, vel)
        p = filter_cov(est)
        assert_spd(p)
        if model == "ekf":
            assert np.all(np.isfinite(est.state))
            assert np.all(np.diag(p) < [1e4, 1e4, 1e4, math.pi**2 + 1e-9, 1e3, 1e3, 0.26])
        else:
            assert np.all(np.diag(p) < [1e4, 1e4, 1e4, 1e3, 1e3, 1e3])
        pred = est.predict(t + 30.0)
        assert_spd(pred.pos_cov_m2)
        assert np.all(np.isfinite(pred.pos_enu_m))
    assert est.rejections["gate"] > 0
    assert est.rejections["non_finite"] > 0


def rms_h10(make_truth, seeds: int, model: str) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    ours, cv = [], []
    for seed in range(seeds):
        rng = np.random.default_rng(100 + seed)
        times = np.arange(0.0, 70.0, 0.2)
        pos = make_truth(times, rng)
        est, base = TargetEstimator(model=model, pos_std_m=3.0), ConstantVelocityKf(1.0, 3.0)
        for k, t in enumerate(times[:300]):
            z = pos[k] + rng.normal(0.0, 3.0, 3)
            est.update(float(t), z)
            base.update(float(t), z)
            if t >= 10.0:
                truth = pos[k + 50]
                ours.append(np.sum((est.predict(float(t) + 10.0).pos_enu_m - truth) ** 2))
                cv.append(np.sum((base.predict(float(t) + 10.0) - truth) ** 2))
    return math.sqrt(float(np.mean(ours))), math.sqrt(float(np.mean(cv)))


def test_turning_target_is_predicted_far_better_than_constant_velocity(model: str) -> None:
    def turn(times: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        w = rng.choice([-1.0, 1.0]) * rng.uniform(0.06, 0.12)
        return integrate(times, lambda t: 10.0, lambda t: w, heading0_rad=rng.uniform(-3, 3))[0]

    ours, cv = rms_h10(turn, seeds=2, model=model)
    assert ours < 0.7 * cv


def test_straight_road_is_predicted_no_worse_than_constant_velocity(model: str) -> None:
    def road(times: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        v, th = rng.uniform(10, 20), rng.uniform(-3, 3)
        return np.outer(times, [v * math.cos(th), v * math.sin(th), 0.0])

    ours, cv = rms_h10(road, seeds=2, model=model)
    assert ours < 1.05 * cv
