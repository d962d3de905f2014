"""Target feed: rate, noise std, latency, dropout fraction, dropout windows, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from sitl_stub.scenario import (
    FaultSpec,
    MotionSpec,
    TargetSpec,
    Window,
    component_rng,
)
from sitl_stub.target_feed import TargetFeed, TargetReport
from sitl_stub.targets import TargetMotion


def feed(seed: int = 1, faults: FaultSpec | None = None, **kw: object) -> TargetFeed:
    motion_spec = MotionSpec(kind="straight", speed_m_s=5.0, heading_deg=30.0)
    spec = TargetSpec(motion=motion_spec, **kw)  # type: ignore[arg-type]
    motion = TargetMotion(motion_spec, component_rng(seed, "target_motion"))
    return TargetFeed(spec, faults or FaultSpec(), component_rng(seed, "target_feed"), motion)


def run(f: TargetFeed, t_end: float, dt: float = 0.02) -> list[TargetReport]:
    out: list[TargetReport] = []
    for k in range(round(t_end / dt) + 1):
        out.extend(f.due(k * dt))
    return out


def test_rate_latency_and_ordering() -> None:
    f = feed(rate_hz=4.0, latency_s=0.3, pos_noise_std_m=0.0, vel_noise_std_m_s=0.0)
    reports = run(f, 100.0)
    t_meas = np.array([r.t_meas_s for r in reports])
    # Measured at k / rate; the last delivered is the one measured at 100 - latency.
    np.testing.assert_allclose(t_meas, np.arange(len(t_meas)) / 4.0)
    assert t_meas[-1] == pytest.approx(99.5)
    np.testing.assert_allclose([r.t_send_s - r.t_meas_s for r in reports], 0.3)
    # Noise-free reports are the truth at the measurement time.
    for r in reports[::37]:
        np.testing.assert_allclose(r.pos_enu_m, f.motion.truth(r.t_meas_s).pos_enu_m)


def test_due_never_returns_a_report_early() -> None:
    f = feed(rate_hz=10.0, latency_s=0.25)
    for k in range(200):
        t = k * 0.033
        for r in f.due(t):
            assert r.t_send_s <= t + 1e-9
            assert t - r.t_send_s < 0.033 + 1e-9  # delivered at the first call after it is due


def test_noise_std() -> None:
    f = feed(rate_hz=20.0, pos_noise_std_m=2.0, vel_noise_std_m_s=0.4, latency_s=0.0)
    reports = run(f, 300.0, dt=0.1)
    pos_err = np.array([r.pos_enu_m - f.motion.truth(r.t_meas_s).pos_enu_m for r in reports])
    vel_err = np.array([r.vel_enu_m_s - f.motion.truth(r.t_meas_s).vel_enu_m_s for r in reports])
    assert len(reports) == 6001
    np.testing.assert_allclose(np.std(pos_err, axis=0), 2.0, rtol=0.05)
    np.testing.assert_allclose(np.std(vel_err, axis=0), 0.4, rtol=0.05)
    np.testing.assert_allclose(np.mean(pos_err, axis=0), 0.0, atol=0.1)


def test_dropout_fraction_and_windows() -> None:
    faults = FaultSpec(target_dropouts=(Window(100.0, 150.0),))
    f = feed(rate_hz=10.0, dropout_prob=0.2, faults=faults)
    reports = run(f, 400.0, dt=0.1)
    t_meas = np.array([r.t_meas_s for r in reports])
    assert not np.any((t_meas >= 100.0) & (t_meas < 150.0))
    outside = np.sum((t_meas < 100.0) | (t_meas >= 150.0))
    n_outside = 3500  # measurements outside the window, 0..399.9 s at 10 Hz
    assert outside / n_outside == pytest.approx(0.8, abs=0.025)
    assert f.n_measured == f.n_dropped + len(reports)


def test_seeded_and_independent_of_call_pattern() -> None:
    a = run(feed(seed=3, dropout_prob=0.1), 60.0, dt=0.02)
    b = run(feed(seed=3, dropout_prob=0.1), 60.0, dt=0.5)
    assert [r.t_meas_s for r in a] == [r.t_meas_s for r in b]
    for ra, rb in zip(a, b, strict=True):
        np.testing.assert_array_equal(ra.pos_enu_m, rb.pos_enu_m)
    c = run(feed(seed=4, dropout_prob=0.1), 60.0, dt=0.5)
    assert [r.t_meas_s for r in c] != [r.t_meas_s for r in a]


def test_builds_its_own_motion_when_none_given() -> None:
    spec = TargetSpec(motion=MotionSpec(kind="stationary"), pos_noise_std_m=0.0)
    f = TargetFeed(spec, FaultSpec(), np.random.default_rng(0))
    (r,) = f.due(0.1)
    np.testing.assert_allclose(r.pos_enu_m, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="t_s"):
        f.due(float("nan"))
