"""Wind: steady part exact, gust statistics of the Ornstein-Uhlenbeck process, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl_stub.scenario import WindSpec, component_rng
from sitl_stub.wind import OUProcess, Wind


def test_steady_wind_is_constant() -> None:
    wind = Wind(WindSpec(east_m_s=3.0, north_m_s=-2.0), component_rng(1, "wind"))
    for t in (0.0, 1.3, 1000.0):
        np.testing.assert_array_equal(wind.sample(t), [3.0, -2.0, 0.0])


def test_gust_std_and_correlation_time_over_a_long_run() -> None:
    std, tau = 1.5, 5.0
    wind = Wind(WindSpec(east_m_s=2.0, gust_std_m_s=std, gust_tau_s=tau), component_rng(2, "wind"))
    t = np.arange(0.0, 20000.0, 0.5)
    g = np.array([wind.sample(float(x)) for x in t]) - np.array([2.0, 0.0, 0.0])
    # ~2000 correlation times: the std estimate is good to a few percent.
    assert np.std(g[:, 0]) == pytest.approx(std, rel=0.08)
    assert np.std(g[:, 1]) == pytest.approx(std, rel=0.08)
    assert np.mean(g[:, :2]) == pytest.approx(0.0, abs=0.15)
    assert np.all(g[:, 2] == 0.0)
    # Autocorrelation of an OU process at lag tau: exp(-1).
    lag = int(tau / 0.5)
    x = g[:, 0] - g[:, 0].mean()
    rho = float(np.dot(x[:-lag], x[lag:]) / np.dot(x, x))
    assert rho == pytest.approx(math.exp(-1.0), abs=0.06)
    # East and North gusts are independent.
    assert abs(float(np.corrcoef(g[:, 0], g[:, 1])[0, 1])) < 0.08


def test_gusts_do_not_depend_on_query_pattern_and_are_seeded() -> None:
    spec = WindSpec(gust_std_m_s=1.0, gust_tau_s=10.0)
    dense = Wind(spec, component_rng(3, "wind"))
    for t in np.arange(0.0, 100.0, 0.02):
        dense.sample(float(t))
    sparse = Wind(spec, component_rng(3, "wind"))
    for t in (99.37, 12.5, 50.0):
        np.testing.assert_array_equal(sparse.sample(t), dense.sample(t))
    other = Wind(spec, component_rng(4, "wind"))
    assert not np.allclose(other.sample(50.0), dense.sample(50.0))


def test_ou_transition_is_exact_for_any_grid() -> None:
    # Lag-one correlation of the grid samples is exp(-dt / tau), whatever dt.
    for dt in (0.05, 2.0):
        ou = OUProcess(np.zeros(1), 1.0, 4.0, np.random.default_rng(5), grid_dt_s=dt)
        x = ou.grid_values(40000)[:, 0]
        rho = float(np.dot(x[:-1], x[1:]) / np.dot(x, x))
        assert rho == pytest.approx(math.exp(-dt / 4.0), abs=0.02)
        assert np.std(x) == pytest.approx(1.0, rel=0.1)


def test_bad_time_refused() -> None:
    wind = Wind(WindSpec(gust_std_m_s=1.0), component_rng(1, "wind"))
    with pytest.raises(ValueError, match="t_s"):
        wind.sample(-1.0)
    with pytest.raises(ValueError, match="tau_s"):
        OUProcess(np.zeros(1), 1.0, 0.0, np.random.default_rng(0))
