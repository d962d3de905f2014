"""A young track's forecast covariance in floats (``imm_blocks``) against the dense
``transition`` it restates: per model, F's rows and Q's block; per forecast, the mixture of the
models' full 8 x 8 covariances the forecast used to build."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation import TargetEstimator, imm_forecast
from companion.estimation.imm_blocks import (
    READ_ENTRIES,
    block_covariance,
    block_covariance_read,
    block_forecast,
)
from companion.estimation.imm_models import (
    DEFAULT_MODELS,
    DIM,
    DRIFT_MODEL,
    IAE,
    IAN,
    IE,
    IN,
    IVE,
    IVN,
    IW,
    ImmModel,
    keep_mask,
    transition,
)
from companion.estimation.imm_track import ImmTrack

MODELS = (*DEFAULT_MODELS, DRIFT_MODEL)
HORIZONS_S = (-2.0, -0.05, 0.0, 0.013, 0.2, 3.0, 7.5, 40.0)


def _dense(model: ImmModel, x: np.ndarray, h_s: float) -> tuple[np.ndarray, ...]:
    """(mean, F, Q) as the forecast took them: ``transition`` ahead, straight back."""
    if h_s >= 0.0:
        return transition(model, x, h_s)
    f = np.eye(DIM)
    f[IE, IVE] = f[IN, IVN] = h_s
    return f @ x, f, np.zeros((DIM, DIM))


def _random_state(model: ImmModel, rng: np.random.Generator) -> np.ndarray:
    x = rng.normal(0.0, 1.0, DIM) * np.array([50, 50, 8, 8, 0.1, 1.0, 1.0, 0.02])
    return x * keep_mask(model)


def _rows_dense(rows: list[list[tuple[int, float]]]) -> np.ndarray:
    f = np.zeros((4, DIM))
    for r, row in enumerate(rows):
        for c, v in row:
            f[r, c] += v
    return f


@pytest.mark.parametrize("model", MODELS, ids=lambda m: m.name)
def test_rows_q_and_mean_are_the_transition_s(model: ImmModel) -> None:
    rng = np.random.default_rng(3)
    for _ in range(40):
        x = _random_state(model, rng)
        if model.kind == "ca" and rng.random() < 0.5:  # braking: the acceleration opposes v
            x[IAE : IAN + 1] = -0.3 * x[IVE : IVN + 1]
        for h in HORIZONS_S:
            mean, f, q = _dense(model, x, h)
            got_mean, rows, got_q = block_forecast(model, x.tolist(), h)
            np.testing.assert_allclose(got_mean, mean[:4], rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(_rows_dense(rows), f[:4], rtol=1e-12, atol=1e-14)
            np.testing.assert_allclose(got_q, q[:4, :4], rtol=1e-12, atol=1e-15)


def test_the_block_covariance_is_f_p_f_transposed_plus_q_on_the_block() -> None:
    rng = np.random.default_rng(5)
    for model in MODELS:
        for h in HORIZONS_S:
            x = _random_state(model, rng)
            a = rng.normal(size=(DIM, DIM))
            p = a @ a.T
            _, f, q = _dense(model, x, h)
            _, rows, qb = block_forecast(model, x.tolist(), h)
            want = (f @ p @ f.T + q)[:4, :4]
            got = np.array(block_covariance(rows, p.tolist(), qb))
            np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-11)


def test_the_read_entries_are_the_full_blocks_bit_for_bit() -> None:
    """What the forecast reads (ee, en, nn of position and velocity) is computed alone, in the
    full block's order of sums: the same floats, not just close ones."""
    rng = np.random.default_rng(11)
    for model in MODELS:
        for h in HORIZONS_S:
            x = _random_state(model, rng)
            a = rng.normal(size=(DIM, DIM))
            p = (a @ a.T).tolist()
            _, rows, qb = block_forecast(model, x.tolist(), h)
            full = block_covariance(rows, p, qb)
            read = block_covariance_read(rows, p, qb)
            want = (full[0][0], full[0][1], full[1][1], full[2][2], full[2][3], full[3][3])
            assert read == want
    assert READ_ENTRIES == ((0, 0), (0, 1), (1, 1), (2, 2), (2, 3), (3, 3))


def _dense_mixture(track: ImmTrack, h_s: float, wl: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """The forecast's mixture as it was built before ``imm_blocks``: every used model's full
    F P F^T + Q, mixed with |w| about the signed weights' mean; (position, velocity) blocks."""
    wts = np.array(wl)
    used = np.flatnonzero(np.abs(wts) > 1e-4)
    wu = wts[used] / wts[used].sum()
    m = len(track.models)
    parts, covs = [], []
    for j in used:
        if j == m:
            xd = track.mean
            xd[IVE : IVN + 1] = track.drift_velocity()
            xd[IW:] = 0.0
            parts.append(_dense(DRIFT_MODEL, xd, h_s))
            covs.append(track.mixed_covariance())
        else:
            parts.append(_dense(track.models[j], track.x[j], h_s))
            covs.append(track.p[j])
    xa = np.array([p[0] for p in parts])
    pa = np.array([f @ p @ f.T + q for (_, f, q), p in zip(parts, covs, strict=True)])
    d = xa - wu @ xa
    aw = np.abs(wu) / np.abs(wu).sum()
    pm = np.einsum("j,jab->ab", aw, pa) + np.einsum("j,ja,jb->ab", aw, d, d)
    return pm[:2, :2], pm[2:4, 2:4]


def _close(got: list[list[float]], want: np.ndarray) -> None:
    """Equal to rounding: 1e-9 of the block's largest entry."""
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * float(np.abs(want).max()))


@pytest.mark.parametrize("with_velocity", [True, False])
def test_a_young_track_s_mixture_is_the_dense_one(with_velocity: bool) -> None:
    """On a weaving target's first 9 s (no record: the mixture path), at horizons behind the
    track, at it and up to 60 s ahead; with the weights it has (the probabilities) and with
    weights a record could give (one negative, one on the drift forecast; summing to 1 or not)."""
    rng = np.random.default_rng(11)
    est = TargetEstimator(pos_std_m=3.0, model="imm")
    th, pos, compared = 0.4, np.zeros(3), 0
    for k in range(45):
        t = 0.2 * k
        th += 0.2 * 0.2 * math.sin(t / 3.0)
        vel = 9.0 * np.array([math.cos(th), math.sin(th), 0.0])
        pos = pos + 0.2 * vel
        est.update(t, pos + rng.normal(0.0, 3.0, 3), vel if with_velocity else None)
        track = est._track
        assert isinstance(track, ImmTrack) and track.drift
        for h in (-0.5, 0.0, 0.02, 0.19, 2.0, 12.0, 60.0):
            hq = max(h, 0.0)
            assert track.skill.expected_mse_m2(hq, track.probabilities()) is None
            probs = track.skill.weights_list(hq, track.probabilities())
            assert probs[-1] == 0.0  # no record: the drift forecast has no weight
            crafted = [0.7 * w for w in probs]
            crafted[0] -= 0.1
            crafted[-1] = 0.4
            for wl in (probs, crafted, [0.3 * w for w in crafted]):  # the last sums to 0.3
                mean = imm_forecast._mixed_mean(track, h, wl)
                (ee, en, nn), (vee, ven, vnn) = imm_forecast._mixture_block(track, h, wl, mean)
                want_pos, want_vel = _dense_mixture(track, h, wl)
                _close([[ee, en], [en, nn]], want_pos)
                _close([[vee, ven], [ven, vnn]], want_vel)
                compared += 1
    assert compared == 45 * 7 * 3
