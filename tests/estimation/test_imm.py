"""The IMM (issue 12 §1): its models against closed forms and finite differences, its cycle
against filterpy's ``IMMEstimator``, and its forecast combination."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from filterpy.kalman import IMMEstimator, KalmanFilter

from companion.estimation import TargetEstimator, imm_forecast
from companion.estimation.forecast_skill import SKILL_HORIZONS_S, SKILL_MIN_SCORES, ForecastSkill
from companion.estimation.imm_forecast import _floor_m2
from companion.estimation.imm_models import (
    DEFAULT_MODELS,
    DIM,
    IAE,
    IAN,
    IE,
    IN,
    IVE,
    IVN,
    IW,
    IWD,
    PINNED,
    PINNED_VAR,
    ImmModel,
    accel_time_s,
    keep_mask,
    mean_forecast,
    position_forecasts,
    transition,
    transition_matrix,
)
from companion.estimation.imm_track import ImmTrack
from companion.estimation.track import Tuning

BY_NAME = {m.name: m for m in DEFAULT_MODELS}
KINDS = {m.kind: m for m in DEFAULT_MODELS}


def state(model: ImmModel, **kw: float) -> np.ndarray:
    """A moving target's state for ``model`` (its pinned states zero)."""
    x = np.zeros(DIM)
    x[IE], x[IN], x[IVE], x[IVN] = 10.0, -5.0, 9.0, 4.0
    x[IW], x[IAE], x[IAN], x[IWD] = 0.08, 0.6, -0.3, 0.01
    for k, v in kw.items():
        x[{"w": IW, "ae": IAE, "an": IAN, "wd": IWD}[k]] = v
    return x * keep_mask(model)


@pytest.mark.parametrize("kind", sorted(KINDS))
@pytest.mark.parametrize("h_s", [0.2, 3.0])
def test_jacobian_matches_finite_differences(kind: str, h_s: float) -> None:
    model = KINDS[kind]
    x = state(model)
    _, f, _ = transition(model, x, h_s)
    used = [i for i in range(DIM) if i not in PINNED[kind]]
    for i in used:
        d = np.zeros(DIM)
        d[i] = 1e-6
        num = (transition(model, x + d, h_s)[0] - transition(model, x - d, h_s)[0]) / 2e-6
        assert np.allclose(f[:, i], num, atol=1e-5), (kind, i)


def test_a_turn_is_an_exact_circle_over_any_horizon() -> None:
    model = BY_NAME["turn"]
    x = state(model, w=0.1)
    v = np.array([x[IVE], x[IVN]])
    centre = np.array([x[IE], x[IN]]) + np.array([-v[1], v[0]]) / 0.1
    for h in (1.0, 17.0, 60.0):
        out, _, _ = transition(model, x, h)
        assert np.hypot(*(out[:2] - centre)) == pytest.approx(np.hypot(*v) / 0.1, rel=1e-12)
        heading = math.atan2(out[IVN], out[IVE])
        assert math.remainder(heading - math.atan2(v[1], v[0]) - 0.1 * h, 2 * math.pi) == (
            pytest.approx(0.0, abs=1e-12)
        )


def test_a_ramp_without_turn_acceleration_is_the_plain_turn() -> None:
    weave, turn = BY_NAME["weaving"], BY_NAME["turn"]
    x = state(weave, wd=0.0)
    for h in (0.2, 4.0, 30.0):
        assert np.allclose(transition(weave, x, h)[0][:5], transition(turn, x, h)[0][:5])


def test_a_ramp_turns_the_heading_by_the_integral_of_the_rate() -> None:
    model = BY_NAME["weaving"]
    x = state(model, w=0.05, wd=0.02)
    out, _, _ = transition(model, x, 12.0)  # a 5 s ramp, then the final rate held
    ramp = model.ramp_s
    want = 0.05 * 12.0 + 0.5 * 0.02 * ramp**2 + 0.02 * ramp * (12.0 - ramp)
    turned = math.atan2(out[IVN], out[IVE]) - math.atan2(x[IVN], x[IVE])
    assert math.remainder(turned - want, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    assert out[IW] == pytest.approx(0.05 + 0.02 * ramp)


def test_acceleration_is_held_then_cruises_and_braking_stops_at_rest() -> None:
    model = BY_NAME["accelerating"]
    x = state(model, ae=0.9, an=0.4)  # speeding up along the track
    hold = model.accel_hold_s
    for h in (2.0, hold, 20.0):
        ta = min(h, hold)
        want = x[[IE, IN]] + h * x[[IVE, IVN]] + (0.5 * ta * ta + ta * (h - ta)) * x[[IAE, IAN]]
        assert np.allclose(transition(model, x, h)[0][:2], want)
    # Braking at 2 m/s^2 from 5 m/s: rest after 2.5 s and 6.25 m, never reversing.
    xb = np.zeros(DIM)
    xb[IVE], xb[IAE] = 5.0, -2.0
    for h in (2.5, 4.0, 40.0):
        out, _, _ = transition(model, xb, h)
        assert out[IE] == pytest.approx(6.25)
        assert out[IVE] == pytest.approx(0.0, abs=1e-12)


def _quadrature(f: object, t_s: float) -> np.ndarray:
    """The integral of the matrix function ``f`` over [0, t_s], by 5-point Gauss-Legendre
    (exact for the polynomials of degree <= 9 integrated here)."""
    nodes, weights = np.polynomial.legendre.leggauss(5)
    tau = 0.5 * t_s * (nodes + 1.0)
    return 0.5 * t_s * sum(w * f(t) for t, w in zip(tau, weights, strict=True))  # type: ignore[operator]


@pytest.mark.parametrize("ae", [0.9, -2.0, 0.0])  # speeding up, braking to rest, cruising
@pytest.mark.parametrize("h_s", [0.0, 0.2, 2.5, 7.0, 40.0])
def test_the_ca_noise_is_the_white_jerk_carried_through_the_cruise(ae: float, h_s: float) -> None:
    """Per axis (position, velocity, acceleration): white jerk of PSD q for the ta the
    acceleration acts, integrated by quadrature, carried through the cruise of h - ta, plus the
    cruise's white acceleration of PSD q hold^2; the two axes alike and uncorrelated."""
    model = BY_NAME["accelerating"]
    x = np.zeros(DIM)
    x[IVE], x[IAE] = 5.0, ae
    ta = accel_time_s(model, x, h_s)
    rest = h_s - ta
    q_jerk, q_cruise = model.q_accel_m2_s3, model.q_accel_m2_s3 * model.accel_hold_s**2
    jerk = _quadrature(lambda t: q_jerk * np.outer([t * t / 2, t, 1.0], [t * t / 2, t, 1.0]), ta)
    g = np.array([[1.0, rest, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    cruise = _quadrature(lambda t: q_cruise * np.outer([t, 1.0, 0.0], [t, 1.0, 0.0]), rest)
    want = g @ jerk @ g.T + cruise
    _, _, q = transition(model, x, h_s)
    scale = max(float(np.abs(want).max()), 1e-300)
    for axis in ((IE, IVE, IAE), (IN, IVN, IAN)):
        np.testing.assert_allclose(q[np.ix_(axis, axis)], want, rtol=1e-12, atol=1e-13 * scale)
    q_cross = q[np.ix_((IE, IVE, IAE), (IN, IVN, IAN))]
    assert not q_cross.any()
    assert not q[[IW, IWD]].any() and not q[:, [IW, IWD]].any()


def test_a_stop_model_comes_to_rest_tau_times_the_speed_ahead() -> None:
    model = BY_NAME["stopped"]
    x = state(model)
    out, _, _ = transition(model, x, 200.0)
    assert np.allclose(out[:2], x[:2] + model.stop_tau_s * x[[IVE, IVN]])
    assert np.allclose(out[IVE : IVN + 1], 0.0)


@pytest.mark.parametrize("name", [m.name for m in DEFAULT_MODELS])
def test_position_forecasts_are_the_transition_means(name: str) -> None:
    model = BY_NAME[name]
    for x in (state(model), state(model, ae=-3.0, an=-1.5)):  # the second brakes to rest
        hs = np.array(SKILL_HORIZONS_S)
        want = np.array([transition(model, x, float(h))[0][:2] for h in hs])
        assert np.allclose(position_forecasts(model, x, hs), want, atol=1e-9)


@pytest.mark.parametrize("name", [m.name for m in DEFAULT_MODELS])
def test_the_scalar_mean_forecast_is_the_transition_mean(name: str) -> None:
    """The forecast's fast path (mean_forecast) against the full one (transition)."""
    model = BY_NAME[name]
    for x in (state(model), state(model, ae=-3.0, an=-1.5), state(model, w=-0.3, wd=-0.02)):
        x = x * keep_mask(model)
        for h in (0.0, 0.2, 3.3, 7.0, 45.0):
            want = transition(model, x, h)[0][[IE, IN, IVE, IVN]]
            assert np.allclose(mean_forecast(model, x, h), want, atol=1e-9), (name, h)


@pytest.mark.parametrize("name", [m.name for m in DEFAULT_MODELS])
@pytest.mark.parametrize("h_s", [0.2, 5.0, 60.0])
def test_process_noise_is_symmetric_positive_semidefinite(name: str, h_s: float) -> None:
    _, _, q = transition(BY_NAME[name], state(BY_NAME[name]), h_s)
    assert np.allclose(q, q.T)
    assert np.min(np.linalg.eigvalsh(q)) >= -1e-9 * max(1.0, float(np.max(np.abs(q))))


def test_the_markov_matrix_is_stochastic() -> None:
    pt = transition_matrix(DEFAULT_MODELS)
    assert np.allclose(pt.sum(axis=1), 1.0)
    assert np.all(pt > 0.0)
    assert np.allclose(np.diag(pt), [m.p_stay for m in DEFAULT_MODELS])


def tuning() -> Tuning:
    return TargetEstimator(pos_std_m=3.0)._tun


@pytest.mark.parametrize("q_accels", [(0.3,), (0.1, 1.5)])
def test_the_imm_cycle_is_filterpy_s_imm_estimator(q_accels: tuple[float, ...]) -> None:
    """Linear models (constant velocity) only, so filterpy's IMMEstimator on the same F, Q, H,
    R and Markov matrix is an independent implementation of the same equations."""
    models = tuple(
        ImmModel(f"cv{k}", "cv", q_accel_m2_s3=q, p_stay=0.97) for k, q in enumerate(q_accels)
    )
    tun = tuning()
    rng = np.random.default_rng(3)
    dt = 0.2
    z0 = np.array([1.0, 2.0, 0.0])
    track = ImmTrack(tun, models, 0.0, z0, None)
    filters = []
    for j, mod in enumerate(models):
        kf = KalmanFilter(dim_x=DIM, dim_z=2)
        kf.x = track.x[j].copy()
        kf.P = track.p[j].copy()
        _, kf.F, kf.Q = transition(mod, track.x[j], dt)
        kf.H = np.eye(2, DIM)
        kf.R = np.diag([tun.pos_var_m2, tun.pos_var_m2])
        filters.append(kf)
    single = len(models) == 1  # filterpy's IMM needs two models; one is a Kalman filter
    imm = None if single else IMMEstimator(filters, track.mu.copy(), transition_matrix(models))
    for k in range(1, 150):
        t = k * dt
        z = np.array([12.0 * t, 3.0 * t + (0.4 * (t - 15.0) ** 2 if t > 15.0 else 0.0), 0.0])
        z[:2] += rng.normal(0.0, 3.0, 2)
        assert track.try_update(t, z, None)
        ref = filters[0] if imm is None else imm
        ref.predict()
        ref.update(z[:2])
    if imm is not None:
        assert np.allclose(track.mu, imm.mu, rtol=1e-7)
        assert imm.mu.min() > 0.01  # both models alive: the probability floor never acted
    for j, kf in enumerate(filters):
        assert np.allclose(track.x[j], kf.x, rtol=1e-9, atol=1e-9)
        assert np.allclose(track.p[j], kf.P, rtol=1e-9, atol=1e-12)


def test_pinned_states_stay_pinned_through_mixing() -> None:
    est = TargetEstimator(pos_std_m=3.0, model="imm")
    rng = np.random.default_rng(2)
    for k in range(300):
        t = 0.2 * k
        circle = 500.0 * np.array([math.cos(0.05 * t), math.sin(0.05 * t), 0.0])
        est.update(t, circle + rng.normal(0.0, 3.0, 3))
    track = est._track
    assert isinstance(track, ImmTrack)
    for j, mod in enumerate(track.models):
        for i in PINNED[mod.kind]:
            assert track.x[j, i] == 0.0
            assert track.p[j, i, i] == PINNED_VAR
            assert np.count_nonzero(track.p[j, i]) == 1
        assert np.min(np.linalg.eigvalsh(track.p[j])) > 0.0


# -- the forecast combination --------------------------------------------------------------


def _scored_skill(errors_m: list[float], n: int = 200) -> ForecastSkill:
    """A record where model j's forecasts are ``errors_m[j]`` off (random sign), every horizon."""
    m = len(errors_m)
    skill = ForecastSkill(m)
    rng = np.random.default_rng(0)
    mu = np.full(m, 1.0 / m)
    for k in range(n):
        t = 0.5 * k
        truth = np.zeros(2)
        skill.score(t, truth, np.zeros(2))
        fc = np.zeros((len(SKILL_HORIZONS_S), m, 2))
        for j, e in enumerate(errors_m):
            fc[:, j, 0] = e * rng.choice([-1.0, 1.0], len(SKILL_HORIZONS_S))
        skill.file(t, fc, mu)
    return skill


def test_with_no_record_the_weights_are_the_model_probabilities() -> None:
    skill = ForecastSkill(3)
    mu = np.array([0.7, 0.2, 0.1])
    for h in (0.0, 3.0, 10.0, 60.0):
        assert np.array_equal(skill.weights(h, mu), mu)


def test_the_record_moves_the_weight_to_the_model_that_forecasts_well() -> None:
    skill = _scored_skill([1.0, 40.0, 60.0])
    assert skill.n_scores.min() >= SKILL_MIN_SCORES
    mu = np.array([0.1, 0.8, 0.1])  # the one-step fit prefers a poor forecaster
    cross = np.diag([1.0, 40.0**2, 60.0**2])  # the errors' cross-moments, as scored
    for h in (5.0, 10.0, 40.0, 90.0):
        w = skill.weights(h, mu)
        assert w.sum() == pytest.approx(1.0)
        assert w[0] > 0.6, (h, w)  # shrunk towards mu, but the record wins
        assert w @ cross @ w < 0.1 * (mu @ cross @ mu)
    # At 0 s the weights are the probabilities; in between they are interpolated.
    assert np.allclose(skill.weights(0.0, mu), mu)
    w_half = skill.weights(2.5, mu)
    assert np.allclose(w_half, 0.5 * mu + 0.5 * skill.weights(5.0, mu))


def test_the_weights_are_the_constrained_least_squares_solution() -> None:
    """Each horizon's weights (``ForecastSkill._solve``, all horizons in one batched solve)
    against the KKT system of min w^T S w + lam |w - mu|^2, sum(w) = 1, solved alone, with S
    the record of the regimes the target may be in (probabilities at filing time random, so
    some regimes are known and some not)."""
    from companion.estimation.forecast_skill import REGIME_MIN_MASS, SKILL_RIDGE, TIE_M2

    rng = np.random.default_rng(4)
    m = 4
    skill = ForecastSkill(m)
    for k in range(120):
        t = 0.5 * k
        skill.score(t, np.zeros(2), np.zeros(2))
        fc = (
            rng.normal(size=(len(SKILL_HORIZONS_S), m, 2))
            * np.array([1.0, 3.0, 9.0, 2.0])[None, :, None]
            * np.array(SKILL_HORIZONS_S)[:, None, None] ** 0.5
        )
        skill.file(t, fc, rng.dirichlet([0.3, 0.3, 0.3, 0.02]))  # the last rarely probable
    checked = 0
    for _ in range(20):
        mu = rng.dirichlet([1.0] * m)
        skill._rows = None  # the cached table: as a new score drops it
        rows, mse = skill._table(mu)
        for k in range(len(SKILL_HORIZONS_S)):
            if skill.n_scores[k] < SKILL_MIN_SCORES:
                continue
            pk = mu * (skill.regime_mass[k] >= REGIME_MIN_MASS)
            s = (
                np.einsum("r,rab->ab", pk, skill.regime_cross_m2[k])
                + (1.0 - pk.sum()) * (skill.cross_m2[k])
            )
            lam = SKILL_RIDGE * np.trace(s) / m + TIE_M2
            kkt = np.zeros((m + 1, m + 1))
            kkt[:m, :m] = 2.0 * (s + lam * np.eye(m))
            kkt[:m, m] = kkt[m, :m] = 1.0
            w = np.linalg.solve(kkt, np.append(2.0 * lam * mu, 1.0))[:m]
            assert np.allclose(rows[k], w, rtol=0.0, atol=1e-12)
            assert mse[k] == pytest.approx(float(w @ s @ w), rel=1e-12)
            checked += 1
    known = skill.regime_mass >= REGIME_MIN_MASS
    assert checked >= 60 and known.any() and not known.all()


def test_an_unscored_long_horizon_borrows_and_a_broken_record_gives_the_probabilities() -> None:
    """40 and 60 s without a record borrow the 20 s weights (their error stays unknown); a
    horizon whose record is not finite falls back to the probabilities; the weights as floats
    follow every new score."""
    skill = _scored_skill([1.0, 40.0, 60.0], n=80)  # scores up to 39.5 s: none at 40 or 60 s
    assert list(skill.n_scores >= SKILL_MIN_SCORES) == [True, True, True, False, False]
    mu = np.array([0.1, 0.8, 0.1])
    w20 = skill.weights(20.0, mu)
    assert not np.allclose(w20, mu)
    assert np.array_equal(skill.weights(40.0, mu), w20)
    assert np.array_equal(skill.weights(60.0, mu), w20)
    assert skill.weights_list(60.0, mu) == w20.tolist()
    before = skill.weights_list(10.0, mu)
    skill.cross_m2[1, 0, 0] = np.nan  # the 10 s record broken (a new score drops the table)
    skill.score(1e3, np.zeros(2), np.zeros(2))
    assert skill.weights_list(10.0, mu) == mu.tolist() != before
    assert np.array_equal(skill.weights(10.0, mu), mu)


def test_weights_are_continuous_in_the_horizon() -> None:
    skill = _scored_skill([3.0, 5.0, 9.0])
    mu = np.array([0.2, 0.3, 0.5])
    hs = np.linspace(0.0, 70.0, 1401)
    ws = np.array([skill.weights(float(h), mu) for h in hs])
    assert np.max(np.abs(np.diff(ws, axis=0))) < 0.02


# -- the estimator with the IMM --------------------------------------------------------------


def _rms_at(model: str, path: str, h_s: float, seed: int = 1) -> float:
    """RMS forecast error h_s ahead on a simulated path (bench_estimator's families)."""
    rng = np.random.default_rng(seed)
    n, dt = 600, 0.2
    th, v = 0.3, 12.0
    pos = np.zeros((n + 200, 3))
    for k in range(1, n + 200):
        t = k * dt
        w = 0.6 * (2 * math.pi / 40.0) * math.cos(2 * math.pi * t / 40.0) if path == "s" else 0.1
        th += w * dt
        pos[k] = pos[k - 1] + dt * np.array([v * math.cos(th), v * math.sin(th), 0.0])
    est = TargetEstimator(pos_std_m=3.0, model=model)
    lag = round(h_s / dt)
    sq = []
    for k in range(n):
        est.update(k * dt, pos[k] + rng.normal(0.0, 3.0, 3))
        if k * dt >= 30.0:
            e = est.predict(k * dt + h_s).pos_enu_m - pos[k + lag]
            sq.append(float(e @ e))
    return math.sqrt(float(np.mean(sq)))


def test_the_imm_forecasts_an_s_curve_better_than_the_ekf_and_cv() -> None:
    imm, ekf, cv = (_rms_at(m, "s", 20.0) for m in ("imm", "ekf", "cv"))
    assert imm < 0.8 * ekf
    assert imm < 0.9 * cv


def test_the_imm_forecasts_a_constant_turn_better_than_cv_and_no_worse_than_the_ekf() -> None:
    imm, ekf, cv = (_rms_at(m, "turn", 10.0) for m in ("imm", "ekf", "cv"))
    assert imm < 0.5 * cv
    assert imm < 1.05 * ekf


def test_the_cv_choice_is_one_constant_velocity_model() -> None:
    est = TargetEstimator(pos_std_m=3.0, model="cv")
    est.update(0.0, [0.0, 0.0, 0.0])
    track = est._track
    assert isinstance(track, ImmTrack)
    assert [m.kind for m in track.models] == ["cv"]
    assert not track.drift
    assert dataclasses.asdict(track.models[0])["q_accel_m2_s3"] == 2.0


def test_the_forecast_floor_holds_the_turn_rate_uncertainty_as_arcs_spread() -> None:
    """A turn-rate error w ~ N(0, s^2) bends the track at speed v by about v w h^2 / 2 across
    it: the arcs' positions h ahead spread by v^2 s^2 h^4 / 4, half of it per axis of the
    floor's isotropic variance. Checked against the spread of exact arcs."""
    est = TargetEstimator(pos_std_m=3.0)
    est.update(0.0, [0.0, 0.0, 0.0])
    track = est._track
    assert isinstance(track, ImmTrack)
    v, h, s = 10.0, 20.0, 0.003
    base = _floor_m2(track, 0.0, 0.0, 0.0, v, 0.0, h)
    added = _floor_m2(track, 0.0, 0.0, s * s, v, 0.0, h) - base
    w = np.random.default_rng(8).normal(0.0, s, 200_000)
    e, n = v * np.sin(w * h) / w, v * (1.0 - np.cos(w * h)) / w
    per_axis = 0.5 * (np.var(e) + np.var(n))
    assert added == pytest.approx(per_axis, rel=0.03)


@pytest.mark.parametrize("model", ["imm", "ekf", "cv"])
@pytest.mark.parametrize("with_velocity", [True, False])
def test_predict_mean_is_predict_s_position_and_velocity_bit_for_bit(
    model: str, with_velocity: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The tracker's forecasts ahead skip the covariance (``predict_mean``): the same numbers as
    ``predict``, on the full-covariance path (no record yet, the first ~10 s) and the record's,
    behind the last sample, at it and up to 120 s ahead; and the same refusals."""
    rng = np.random.default_rng(7)
    record_paths = [0]
    from_record = imm_forecast._forecast_from_record

    def counted(*a: object, **k: object) -> object:
        record_paths[0] += 1
        return from_record(*a, **k)  # type: ignore[arg-type]

    monkeypatch.setattr(imm_forecast, "_forecast_from_record", counted)
    est = TargetEstimator(pos_std_m=3.0, model=model)
    with pytest.raises(ValueError, match="no accepted sample") as want:
        est.predict(0.0)
    with pytest.raises(ValueError) as got:
        est.predict_mean(0.0)
    assert str(got.value) == str(want.value)
    th, pos, paths = 0.3, np.zeros(3), 0
    for k in range(300):
        t = 0.2 * k
        w = 0.15 * math.sin(t / 6.0)
        th += w * 0.2
        vel = 8.0 * np.array([math.cos(th), math.sin(th), 0.05])
        pos = pos + 0.2 * vel
        est.update(t, pos + rng.normal(0.0, 3.0, 3), vel if with_velocity else None)
        if k % 7:
            continue
        for h in (-0.05, 0.0, 0.013, 0.5, 3.0, 7.5, 21.0, 60.0, 120.0):
            p = est.predict(t + h)
            m_pos, m_vel = est.predict_mean(t + h)
            assert np.array_equal(m_pos, p.pos_enu_m) and np.array_equal(m_vel, p.vel_enu_m_s)
            paths += 1
    assert paths > 300
    if model != "ekf":  # both of the IMM's forecast paths were compared
        assert 0 < record_paths[0] < paths
    for bad in (math.nan, 0.2 * 299 - 5.0):
        with pytest.raises(ValueError) as want:
            est.predict(bad)
        with pytest.raises(ValueError) as got:
            est.predict_mean(bad)
        assert str(got.value) == str(want.value)


def test_a_sample_leaves_the_forecasts_ready_and_the_same(monkeypatch: pytest.MonkeyPatch) -> None:
    """After an update the skill's weights, the mixed covariance and the states as floats are
    made (``_prepare_forecasts``): a forecast then solves nothing, and its numbers are those of
    a track that made them on demand, with a record and without."""
    rng = np.random.default_rng(4)
    ready = TargetEstimator(pos_std_m=3.0, model="imm")
    lazy = TargetEstimator(pos_std_m=3.0, model="imm")
    solves = [0]
    real_solve = ForecastSkill._solve

    def counted(self: ForecastSkill, *a: object) -> object:
        solves[0] += 1
        return real_solve(self, *a)  # type: ignore[arg-type]

    monkeypatch.setattr(ForecastSkill, "_solve", counted)
    compared, lazy_solves = 0, 0
    for k in range(150):  # 30 s: the record starts at ~10.8 s
        t = 0.2 * k
        pos = np.array([6.0 * t, 40.0 * math.sin(t / 8.0), 0.0]) + rng.normal(0.0, 3.0, 3)
        ready.update(t, pos, None)
        with monkeypatch.context() as m:
            m.setattr(ImmTrack, "_prepare_forecasts", lambda self: None)
            lazy.update(t, pos, None)
        hs = (0.0, 0.1, 4.0, 30.0)
        before = solves[0]
        got = [ready.predict(t + h) for h in hs]
        assert solves[0] == before  # nothing left to solve after the sample
        want = [lazy.predict(t + h) for h in hs]
        lazy_solves += solves[0] - before
        for a, b in zip(got, want, strict=True):
            assert np.array_equal(a.pos_enu_m, b.pos_enu_m)
            assert np.array_equal(a.pos_cov_m2, b.pos_cov_m2)
            assert np.array_equal(a.vel_cov_m2_s2, b.vel_cov_m2_s2)
            compared += 1
    assert lazy_solves > 50  # the lazy track solved on demand once it had a record
    assert compared == 600


def test_now_floats_are_the_estimate_s_figures_and_follow_each_update() -> None:
    """The floats every forecast reads (``ImmTrack.now_floats``) are the mixed covariance's and
    the vertical filter's entries, made again after each accepted sample, kept after a refused
    one."""
    est = TargetEstimator(pos_std_m=2.0)
    rng = np.random.default_rng(4)
    seen = []
    for k in range(40):
        t = 0.2 * k
        est.update(t, [6.0 * t + rng.normal(0, 2.0), 40.0 * math.sin(0.1 * t), 2.0 + 0.1 * t])
        track = est._track
        assert isinstance(track, ImmTrack)
        now, c = track.now_floats(), track.mixed_covariance()
        assert now.pos_trace_m2 == float(c[IE, IE] + c[IN, IN])
        assert now.vel_trace_m2_s2 == float(c[IVE, IVE] + c[IVN, IVN])
        assert now.vel_cov_m2_s2 == (float(c[IVE, IVE]), float(c[IVE, IVN]), float(c[IVN, IVN]))
        assert now.turn_var_rad2_s2 == float(c[IW, IW])
        assert now.turn_rate_rad_s == float(track.mu @ track.x[:, IW])
        assert (now.up_m, now.climb_m_s) == (float(track.z[0]), float(track.z[1]))
        assert now.up_var_m2 == float(track.pz[0, 0])
        assert now.up_climb_cov_m2_s == float(track.pz[0, 1])
        assert now.climb_var_m2_s2 == float(track.pz[1, 1])
        seen.append(now)
    assert len({n.pos_trace_m2 for n in seen}) > 30  # made again, not kept from the first
    track = est._track
    assert isinstance(track, ImmTrack)
    before = track.now_floats()
    est.update(8.2, [1e6, 1e6, 0.0])  # a glitch the gate refuses: the estimate stays
    assert est._track is track and track.now_floats() is before
