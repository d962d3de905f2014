"""Hostile and broken input: the estimator refuses it, counts it by reason, and keeps its state."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import REJECTION_REASONS, TargetEstimator
from companion.estimation.estimator import TARGET_MODELS

RATE_HZ = 5.0


def road(t: float) -> np.ndarray:
    """A straight road at 12 m/s towards the north-east, 2 m above the origin."""
    return np.array([12.0 * t * math.cos(0.6), 12.0 * t * math.sin(0.6), 2.0])


@pytest.fixture(params=TARGET_MODELS)
def model(request: pytest.FixtureRequest) -> str:
    """Every target model meets the same guards: they are the estimator's, not the model's."""
    return str(request.param)


def driven(
    model: str, seconds: float = 20.0, seed: int = 0, **kw: float
) -> tuple[TargetEstimator, float]:
    """An estimator fed ``seconds`` of noisy 5 Hz samples of ``road``; returns it and the last t."""
    rng = np.random.default_rng(seed)
    est = TargetEstimator(pos_std_m=3.0, model=model, **kw)  # type: ignore[arg-type]
    n = round(seconds * RATE_HZ)
    for k in range(n + 1):
        t = k / RATE_HZ
        assert est.update(t, road(t) + rng.normal(0.0, 3.0, 3))
    return est, n / RATE_HZ


Snapshot = tuple[list[np.ndarray], float | None]


def snapshot(est: TargetEstimator) -> Snapshot:
    """What the filter holds, seen through its forecasts (a pure function of its state): the
    prediction now and 7 s and 30 s ahead, and the newest time used."""
    t = est.last_update_t_s
    assert t is not None
    arrays = []
    for h in (0.0, 7.0, 30.0):
        p = est.predict(t + h)
        arrays += [p.pos_enu_m, p.vel_enu_m_s, p.pos_cov_m2, p.vel_cov_m2_s2]
    return arrays, t


def assert_unchanged(est: TargetEstimator, snap: Snapshot) -> None:
    arrays, t = snapshot(est)
    assert t == snap[1]
    for a, b in zip(arrays, snap[0], strict=True):
        assert np.array_equal(a, b)


def test_first_sample_initialises_and_rejections_start_at_zero(model: str) -> None:
    est = TargetEstimator(model=model, pos_std_m=3.0)
    assert not est.initialised
    assert est.last_update_t_s is None
    assert dict(est.rejections) == dict.fromkeys(REJECTION_REASONS, 0)
    assert est.update(10.0, [1.0, 2.0, 3.0])
    assert est.initialised
    assert est.last_update_t_s == 10.0
    p = est.predict(10.0)
    assert np.allclose(p.pos_enu_m, [1.0, 2.0, 3.0])
    assert p.pos_enu_m.shape == p.vel_enu_m_s.shape == (3,)
    assert p.pos_cov_m2.shape == (3, 3)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("field", ["t", "e", "n", "u", "ve", "vn", "vu"])
def test_non_finite_fields_are_refused_counted_and_harmless(
    field: str, bad: float, model: str
) -> None:
    est, t_last = driven(model, 5.0)
    snap = snapshot(est)
    t = t_last + 0.2
    pos = list(road(t))
    vel = [12.0 * math.cos(0.6), 12.0 * math.sin(0.6), 0.0]
    if field == "t":
        t = bad
    elif field in "enu":
        pos["enu".index(field)] = bad
    else:
        vel[["ve", "vn", "vu"].index(field)] = bad
    assert not est.update(t, pos, vel)
    assert est.rejections["non_finite"] == 1
    assert sum(est.rejections.values()) == 1
    assert_unchanged(est, snap)


@pytest.mark.parametrize(
    ("args", "name"),
    [
        ((1.0, [1.0, 2.0]), "pos_enu_m"),
        ((1.0, [[1.0, 2.0, 3.0]]), "pos_enu_m"),
        ((1.0, "abc"), "pos_enu_m"),
        ((1.0, [1.0, 2.0, 3.0], [1.0, 2.0]), "vel_enu_m_s"),
        (("soon", [1.0, 2.0, 3.0]), "t_s"),
    ],
)
def test_malformed_arguments_raise_value_error_naming_them(args: tuple, name: str) -> None:
    est = TargetEstimator()
    with pytest.raises(ValueError, match=name):
        est.update(*args)


@pytest.mark.parametrize(
    ("kw", "name"),
    [
        ({"pos_std_m": 0.0}, "pos_std_m"),
        ({"pos_std_m": math.nan}, "pos_std_m"),
        ({"vel_std_m_s": -1.0}, "vel_std_m_s"),
        ({"q_turn_rad2_s3": 0.0}, "q_turn_rad2_s3"),
        ({"gate_prob": 1.0}, "gate_prob"),
        ({"glitch_reset_samples": 1}, "glitch_reset_samples"),
        ({"glitch_reset_samples": 2.5}, "glitch_reset_samples"),
        ({"turn_hold_s": 0.0}, "turn_hold_s"),
        ({"turn_shrink_sigma": -1.0}, "turn_shrink_sigma"),
        ({"q_adapt_max": 0.5}, "q_adapt_max"),
    ],
)
def test_bad_tuning_is_refused_by_name(kw: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        TargetEstimator(**kw)


def test_predict_refuses_before_the_first_sample_and_before_the_last_update(model: str) -> None:
    est = TargetEstimator(model=model)
    with pytest.raises(ValueError, match="initialised"):
        est.predict(0.0)
    est, t_last = driven(model, 3.0)
    with pytest.raises(ValueError, match="t_s"):
        est.predict(t_last - 1.5)
    with pytest.raises(ValueError, match="t_s"):
        est.predict(math.nan)


def test_predict_slightly_before_the_last_update_runs_the_arc_backwards(model: str) -> None:
    est, t_last = driven(model, 20.0)
    now = est.predict(t_last)
    before = est.predict(t_last - 0.5)
    assert np.allclose(before.pos_enu_m, now.pos_enu_m - 0.5 * now.vel_enu_m_s, atol=0.05)
    assert np.all(np.linalg.eigvalsh(before.pos_cov_m2) > 0.0)


def test_predict_does_not_change_the_filter(model: str) -> None:
    est, t_last = driven(model, 10.0)
    snap = snapshot(est)
    first = est.predict(t_last + 30.0)
    for h in (0.0, 1.0, 60.0, 5.0):
        est.predict(t_last + h)
    again = est.predict(t_last + 30.0)
    assert_unchanged(est, snap)
    assert np.array_equal(first.pos_enu_m, again.pos_enu_m)
    assert np.array_equal(first.pos_cov_m2, again.pos_cov_m2)


def test_duplicate_timestamps_are_refused(model: str) -> None:
    est, t_last = driven(model, 5.0)
    snap = snapshot(est)
    assert not est.update(t_last, road(t_last) + 1.0)
    assert est.rejections["duplicate"] == 1
    assert_unchanged(est, snap)


def test_out_of_order_samples_are_refused_then_the_stream_continues(model: str) -> None:
    est, t_last = driven(model, 5.0)
    snap = snapshot(est)
    assert not est.update(t_last - 0.5, road(t_last - 0.5))
    assert est.rejections["out_of_order"] == 1
    assert_unchanged(est, snap)
    assert est.update(t_last + 0.2, road(t_last + 0.2))
    assert est.last_update_t_s == t_last + 0.2


@pytest.mark.parametrize(
    ("t_late", "reason"), [(5.0, "out_of_order"), (2.0, "backwards_candidate")]
)
def test_refused_samples_and_one_late_one_leave_the_track_alone(
    t_late: float, reason: str, model: str
) -> None:
    """Issue 11: a steady track to 10 s; NaN, inf and a 1.5 km outlier stamped 10.2 s (all
    refused); then one delayed sample. Before the fix the outlier became the newest time, the
    5.0 s sample was 5.2 s behind it, and the track was thrown away for that one sample."""
    est, t_last = driven(model, 10.0)
    assert t_last == 10.0
    snap = snapshot(est)
    t = 10.2
    assert not est.update(t, [math.nan, 0.0, 0.0])
    assert not est.update(t, [0.0, math.inf, 0.0])
    assert not est.update(t, road(t) + np.array([1500.0, 0.0, 0.0]))
    assert not est.update(t_late, road(t_late))
    assert_unchanged(est, snap)
    want = dict.fromkeys(REJECTION_REASONS, 0) | {"non_finite": 2, "gate": 1, reason: 1}
    assert dict(est.rejections) == want
    p = est.predict(12.0)
    assert np.linalg.norm(p.pos_enu_m - road(12.0)) < 10.0
    assert p.speed_m_s == pytest.approx(12.0, abs=1.5)
    # The refused 10.2 s outlier did not take the stamp: the genuine 10.2 s sample is no duplicate.
    assert est.update(t, road(t))
    assert est.last_update_t_s == t


def test_one_sample_far_in_the_past_never_resets(model: str) -> None:
    est, t_last = driven(model, 30.0)
    snap = snapshot(est)
    assert not est.update(1.5, [500.0, -20.0, 0.0])  # a restarted clock, or a replay
    assert est.rejections["backwards_candidate"] == 1
    assert est.rejections["reset_backwards"] == 0
    assert_unchanged(est, snap)
    assert est.update(t_last + 0.2, road(t_last + 0.2))


def test_a_source_reboot_resets_after_a_run_on_the_new_clock(model: str) -> None:
    """The source's stamps restart at 0 and advance: a reset once glitch_reset_samples of them
    agree over glitch_reset_s, then the track runs on the new clock."""
    est, _ = driven(model, 30.0, glitch_reset_s=3.0, glitch_reset_samples=5)
    new_pos = np.array([500.0, -20.0, 0.0])
    rng = np.random.default_rng(7)
    used = []
    for k in range(26):  # 5 s of the new clock
        t = k / RATE_HZ
        used.append(est.update(t, new_pos + rng.normal(0.0, 3.0, 3)))
    # Refused while the run is shorter than 3 s; adopted by the sample at 3.0 s, then used.
    assert used == [False] * 15 + [True] * 11
    assert est.rejections["backwards_candidate"] == 15
    assert est.rejections["reset_backwards"] == 1
    assert est.rejections["reset_glitch"] == 0
    assert est.last_update_t_s == 5.0
    p = est.predict(5.0)
    assert np.linalg.norm(p.pos_enu_m - new_pos) < 5.0
    # A fresh track: the old 12 m/s velocity is gone.
    assert p.speed_m_s < 3.0


def test_a_run_of_slightly_older_samples_is_a_reboot_too(model: str) -> None:
    est, t_last = driven(
        model, 20.0, backwards_reset_s=5.0, glitch_reset_s=3.0, glitch_reset_samples=5
    )
    t0 = t_last - 4.8  # a restart a little behind: within backwards_reset_s all the way
    for k in range(15):
        assert not est.update(t0 + 0.2 * k, road(t_last))
    assert est.rejections["out_of_order"] == 15
    assert est.update(t0 + 3.0, road(t_last))
    assert est.rejections["reset_backwards"] == 1
    assert est.last_update_t_s == pytest.approx(t0 + 3.0)


@pytest.mark.parametrize("old_per_new", [1, 3])
def test_old_stamps_interleaved_with_the_live_stream_never_reset(
    old_per_new: int, model: str
) -> None:
    """A replay of the track 20 s late (it agrees with itself) interleaved with the live stream:
    every live sample shows the current clock alive, so the replay never gets its run."""
    rng = np.random.default_rng(8)
    est, t_last = driven(model, 20.0)
    ref, _ = driven(model, 20.0)
    n = round(30.0 * RATE_HZ)
    for k in range(1, n + 1):
        t = t_last + k / RATE_HZ
        z = road(t) + rng.normal(0.0, 3.0, 3)
        for j in range(old_per_new):
            t_old = t - 20.0 + 0.05 * j
            assert not est.update(t_old, road(t_old))
        assert est.update(t, z)
        assert ref.update(t, z)
    assert est.rejections["reset_backwards"] == 0
    assert est.rejections["backwards_candidate"] == n * old_per_new
    assert sum(est.rejections.values()) == n * old_per_new
    # The live track is exactly the one fed the live samples alone.
    assert_unchanged(est, snapshot(ref))


def test_a_duplicated_teleport_still_resets_on_time(model: str) -> None:
    """Every sample twice (a duplicating link): the glitch candidate counts each once."""
    rng = np.random.default_rng(4)
    est = TargetEstimator(model=model, pos_std_m=3.0, glitch_reset_s=3.0, glitch_reset_samples=5)
    offset = np.array([0.0, 500.0, 0.0])
    t_reset = None
    for k in range(300):
        t = k / RATE_HZ
        z = road(t) + (offset if t >= 30.0 else 0.0) + rng.normal(0.0, 3.0, 3)
        first = est.update(t, z)
        assert not est.update(t, z)
        if t >= 30.0 and first and t_reset is None:
            t_reset = t
    assert est.rejections["reset_glitch"] == 1
    assert t_reset == pytest.approx(33.0)
    assert est.rejections["duplicate"] == 300
    assert est.rejections["gate"] == 15


def test_a_single_500_m_spike_is_gated_without_touching_the_state(model: str) -> None:
    rng = np.random.default_rng(3)
    a, b = TargetEstimator(model=model, pos_std_m=3.0), TargetEstimator(model=model, pos_std_m=3.0)
    for k in range(200):
        t = k / RATE_HZ
        z = road(t) + rng.normal(0.0, 3.0, 3)
        if k == 120:
            spike = z + np.array([500.0, 0.0, 0.0])
            assert not a.update(t, spike)
            continue
        assert a.update(t, z)
        assert b.update(t, z)
    assert a.rejections["gate"] == 1
    assert a.rejections["reset_glitch"] == 0
    assert_unchanged(a, snapshot(b))


def test_a_sustained_teleport_resets_on_the_new_track_after_the_glitch_time(model: str) -> None:
    rng = np.random.default_rng(4)
    est = TargetEstimator(model=model, pos_std_m=3.0, glitch_reset_s=3.0, glitch_reset_samples=5)
    offset = np.array([0.0, 500.0, 0.0])
    t_jump, t_reset = 30.0, None
    for k in range(300):
        t = k / RATE_HZ
        z = road(t) + (offset if t >= t_jump else 0.0) + rng.normal(0.0, 3.0, 3)
        accepted = est.update(t, z)
        if t >= t_jump and accepted and t_reset is None:
            t_reset = t
    assert est.rejections["reset_glitch"] == 1
    assert t_reset is not None
    assert 3.0 <= t_reset - t_jump <= 4.0
    assert est.rejections["gate"] == round((t_reset - t_jump) * RATE_HZ)
    t = est.last_update_t_s
    assert t is not None
    p = est.predict(t + 5.0)
    assert np.linalg.norm(p.pos_enu_m - (road(t + 5.0) + offset)) < 15.0


def test_inconsistent_garbage_is_never_adopted(model: str) -> None:
    rng = np.random.default_rng(5)
    est, t_last = driven(model, 20.0)
    for k in range(1, 60):  # 12 s of garbage scattered over a kilometre
        t = t_last + k / RATE_HZ
        assert not est.update(t, road(t) + rng.uniform(-1000.0, 1000.0, 3) + 300.0)
    assert est.rejections["reset_glitch"] == 0
    assert est.rejections["gate"] == 59
    p = est.predict(t_last + 12.0)
    assert np.linalg.norm(p.pos_enu_m - road(t_last + 12.0)) < 10.0


def test_rejections_are_read_only_and_reset_keeps_them(model: str) -> None:
    est, t_last = driven(model, 2.0)
    est.update(t_last, road(t_last))
    with pytest.raises(TypeError):
        est.rejections["duplicate"] = 0  # type: ignore[index]
    est.reset()
    assert not est.initialised
    assert est.last_update_t_s is None
    assert est.rejections["duplicate"] == 1
    assert est.update(0.0, [0.0, 0.0, 0.0])  # an old time is fine after reset


def test_absurd_finite_samples_are_refused_not_raised(model: str) -> None:
    """Found by fuzzing the daemon: a 3.4e38 m/s velocity, twice, made the candidate track
    solve a singular matrix (LinAlgError). Such samples are gated out; the track lives on."""
    est = TargetEstimator(model=model, pos_std_m=2.0)
    for k in range(20):
        assert est.update(0.2 * k, [1.0 * k, 0.0, 0.0], [5.0, 0.0, 0.0])
    huge = [3.4e38, -3.4e38, 3.4e38]
    for k in range(20, 26):
        assert not est.update(0.2 * k, [1.0 * k, 1e30, 0.0], huge)
    pred = est.predict(5.2)
    assert np.all(np.isfinite(pred.pos_enu_m)) and abs(pred.pos_enu_m[0] - 26.0) < 5.0


def test_an_unknown_model_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="model must be one of imm, ekf, cv, got 'kalman'"):
        TargetEstimator(model="kalman")


@pytest.mark.parametrize("model", ["imm", "cv"])
def test_the_dubins_state_is_the_ekf_s_only(model: str) -> None:
    est, _ = driven(model, 2.0)
    with pytest.raises(ValueError, match="only model 'ekf' has the Dubins state"):
        _ = est.state
