"""Scorecard figures on synthetic runs whose answers are known in closed form."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from companion.app.scorecard import (
    capture_time_s,
    evaluate,
    read_columns,
    state_durations_s,
    step_lookup,
)

R = 200.0
DT = 0.1


def _truth(distance_m: np.ndarray, t: np.ndarray, tgt_speed: float = 8.0) -> dict[str, np.ndarray]:
    """Target drives East; the vehicle sits at ``distance_m`` from it on a rotating bearing."""
    tgt_e, tgt_n = tgt_speed * t + 50.0, np.full_like(t, -30.0)
    bearing = 0.11 * t
    return {
        "t_s": t,
        "sysid": np.ones_like(t),
        "e_m": tgt_e + distance_m * np.cos(bearing),
        "n_m": tgt_n + distance_m * np.sin(bearing),
        "tgt_e_m": tgt_e,
        "tgt_n_m": tgt_n,
    }


def test_periodic_error_after_capture_has_sine_rms_and_amplitude() -> None:
    # Far away until t = 20 s, then R + a sin(w t) over exactly 10 periods.
    t = np.round(np.arange(0.0, 220.0 + DT / 2, DT), 9)
    a, period = 6.0, 20.0
    d = np.where(t < 20.0, 3 * R, R + a * np.sin(2 * math.pi * (t - 20.0) / period))
    card = evaluate(_truth(d, t), radius_m=R)
    assert card.capture_time_s == pytest.approx(20.0)
    assert card.steady_rms_m == pytest.approx(a / math.sqrt(2), rel=1e-3)
    assert card.steady_max_m == pytest.approx(a, rel=1e-3)
    assert card.passed and card.radius_m == R
    assert card.duration_s == pytest.approx(220.0)
    # The last 60 s are three whole periods of the same sine.
    assert card.last_window_rms_m == pytest.approx(a / math.sqrt(2), rel=2e-3)


def test_exponential_approach_is_captured_when_it_enters_the_band() -> None:
    t = np.round(np.arange(0.0, 300.0, DT), 9)
    tau, d0 = 25.0, 500.0
    d = R + (d0 - R) * np.exp(-t / tau)
    card = evaluate(_truth(d, t), radius_m=R, capture_fraction=0.05)
    t_expected = tau * math.log((d0 - R) / (0.05 * R))  # closed form of (d0 - R) e^(-t/tau) = 5 % R
    assert card.capture_time_s is not None
    assert t_expected <= card.capture_time_s < t_expected + DT + 1e-9


def test_a_late_excursion_moves_capture_after_it() -> None:
    t = np.arange(0.0, 200.0, 1.0)
    d = np.full_like(t, R)
    d[:10] = 2 * R
    d[90] = 1.2 * R  # one sample out of the 10 % band
    assert capture_time_s(t, np.abs(d - R), 0.1 * R, min_dwell_s=60.0) == 91.0
    assert capture_time_s(t, np.abs(d - R), 0.1 * R, min_dwell_s=120.0) is None


def test_ending_outside_the_band_is_not_captured_and_fails() -> None:
    t = np.arange(0.0, 200.0, 1.0)
    d = np.full_like(t, R)
    d[-1] = 1.5 * R
    card = evaluate(_truth(d, t), radius_m=R)
    assert card.capture_time_s is None and card.steady_rms_m is None
    assert not card.passed and "not captured" in card.failures[0]
    assert any("NOT captured" in line for line in card.lines())


def test_large_steady_error_fails_on_the_rms_threshold() -> None:
    t = np.arange(0.0, 200.0, 0.5)
    d = R + 0.08 * R * np.sin(t)  # inside the 10 % band, RMS 5.7 % of R
    card = evaluate(_truth(d, t), radius_m=R, max_steady_rms_fraction=0.05)
    assert card.capture_time_s == 0.0
    assert not card.passed and "RMS" in card.failures[0]
    assert evaluate(_truth(d, t), radius_m=R, max_steady_rms_fraction=0.06).passed


def test_default_rms_threshold_is_a_sine_spanning_the_band() -> None:
    t = np.arange(0.0, 400.0, 0.25)
    w = 2 * math.pi / 40.0  # whole periods over the run and over the last 60 s
    sine = R + 0.095 * R * np.sin(w * t)  # RMS 6.7 % of R < 10 % / sqrt 2
    square = R + 0.095 * R * np.sign(np.sin(w * t) + 1e-9)  # RMS 9.5 % of R
    assert evaluate(_truth(sine, t), radius_m=R).passed
    card = evaluate(_truth(square, t), radius_m=R)
    assert card.capture_time_s == 0.0 and not card.passed
    assert "above 7.1 % of R" in card.failures[0]


def test_state_durations_and_radius_from_steps() -> None:
    st = np.arange(0.0, 100.0, 0.5)
    states = np.array(
        ["DISENGAGED"] * 20 + ["TRACKING"] * 120 + ["PREDICTING"] * 40 + ["HOLDING"] * 20
    )
    radius = np.where(st < 10.0, 0.0, R)  # no circle yet while disengaged
    durations = state_durations_s(st, list(states))
    assert durations == pytest.approx(
        {"DISENGAGED": 10.0, "TRACKING": 60.0, "PREDICTING": 20.0, "HOLDING": 9.5}
    )
    assert sum(durations.values()) == pytest.approx(st[-1] - st[0])
    t = np.arange(0.0, 100.0, 0.25)
    card = evaluate(
        _truth(np.full_like(t, R + 1.0), t),
        {"t_s": st, "state": states, "circle_radius_m": radius},
        min_dwell_s=30.0,
    )
    assert card.radius_m == R and card.engage_time_s == 10.0
    assert card.steady_rms_m == pytest.approx(1.0)
    assert card.state_durations_s == pytest.approx(durations)


def test_step_lookup_holds_the_last_value() -> None:
    got = step_lookup(
        np.array([-1.0, 0.0, 0.4, 1.0, 7.0]), np.array([0.0, 1.0]), np.array([3.0, 4.0])
    )
    assert got.tolist() == [3.0, 3.0, 3.0, 4.0, 4.0]


def test_several_vehicles_need_a_sysid(tmp_path: Path) -> None:
    t = np.arange(0.0, 100.0, 1.0)
    a, b = _truth(np.full_like(t, R), t), _truth(np.full_like(t, 3 * R), t)
    b["sysid"] = np.full_like(t, 7.0)
    both = {k: np.concatenate([a[k], b[k]]) for k in a}
    with pytest.raises(ValueError, match="several vehicles"):
        evaluate(both, radius_m=R)
    assert evaluate(both, radius_m=R, sysid=1, min_dwell_s=10).passed
    assert not evaluate(both, radius_m=R, sysid=7, min_dwell_s=10).passed
    with pytest.raises(ValueError, match="sysid 3"):
        evaluate(both, radius_m=R, sysid=3)


def test_read_columns_round_trip_and_errors(tmp_path: Path) -> None:
    p = tmp_path / "x.csv"
    p.write_text("t_s,state,v\n0.0,TRACKING,1.5\n0.1,HOLDING,\n")
    cols = read_columns(p)
    assert cols["t_s"].tolist() == [0.0, 0.1]
    assert cols["state"].tolist() == ["TRACKING", "HOLDING"]
    assert cols["v"][0] == 1.5 and math.isnan(cols["v"][1])
    (tmp_path / "bad.csv").write_text("a,b\n1\n")
    with pytest.raises(ValueError, match="line 2"):
        read_columns(tmp_path / "bad.csv")
    with pytest.raises(ValueError, match="no column 'e_m'"):
        evaluate({"t_s": np.arange(3.0)}, radius_m=R)
    with pytest.raises(ValueError, match="capture_fraction"):
        evaluate(_truth(np.full(3, R), np.arange(3.0)), radius_m=R, capture_fraction=1.5)
    with pytest.raises(ValueError, match="no radius"):
        evaluate(_truth(np.full(3, R), np.arange(3.0)))
