"""The time a command is flown for: 1 / output.rate_hz, or the period the daemon steps at after a
refused stream rate was lowered (CompanionCore.set_control_period)."""

from __future__ import annotations

import pytest

from companion.config import parse_config
from companion.core import CompanionCore
from companion.law_commands import LawCommands

V = 20.0
R_MIN = 80.0


def _core(**guidance: object) -> CompanionCore:
    """At 20 Hz: a 50 ms period until told another."""
    return CompanionCore(
        parse_config(
            {
                "vehicle": {"airspeed_m_s": V, "r_min_m": R_MIN},
                "guidance": {"law": "time-optimal", "direction": "ccw", **guidance},
                "output": {"rate_hz": 20.0},
            }
        )
    )


def test_the_slide_at_r_min_splits_the_period_it_is_told() -> None:
    """Heading already along c - c' (no turn first), |c - c'| 0.5 m: 25 ms of straight at
    20 m/s. Over a 50 ms period that is half of it turning at u_max; over 25 ms, all straight."""
    core = _core()
    u_max = V / R_MIN
    offset = (0.5, 0.0)  # east of the vehicle's turning centre, heading east
    slide = core.tracker._slide_turn_rate
    assert slide(offset, 0.0) == pytest.approx(0.5 * u_max, rel=1e-12)
    core.set_control_period(0.025)
    assert slide(offset, 0.0) == pytest.approx(0.0, abs=1e-12)
    core.set_control_period(0.1)  # 25 ms straight of 100: 3 / 4 turning
    assert slide(offset, 0.0) == pytest.approx(0.75 * u_max, rel=1e-12)


def test_the_smooth_law_slews_by_the_period_it_is_told() -> None:
    """smoothed_synthesis: the command moves at most u_max per turn_slew_s (1 s), so
    u_max x period in one command: 5 % of u_max at 20 Hz, 2.5 % after a lowering to 40 Hz."""
    core = _core(law="smooth", radius=1.5 * R_MIN, turn_slew_s=1.0)
    laws = core.tracker._laws
    assert isinstance(laws, LawCommands)
    u_max = V / R_MIN
    state = (600.0, 300.0, 0.0, 1.5 * R_MIN)  # x, y, heading, C's radius
    free = laws.turn_rate_2d(*state, prev=None)
    prev = free - 0.5 * u_max  # half of u_max below: the slew holds it back
    assert laws.turn_rate_2d(*state, prev=prev) - prev == pytest.approx(0.05 * u_max, rel=1e-12)
    core.set_control_period(0.025)
    assert laws.turn_rate_2d(*state, prev=prev) - prev == pytest.approx(0.025 * u_max, rel=1e-12)


@pytest.mark.parametrize("period_s", [0.0, -0.02, float("nan"), float("inf")])
def test_a_period_that_is_not_a_positive_time_is_refused_by_name(period_s: float) -> None:
    core = _core()
    with pytest.raises(ValueError, match="period_s"):
        core.set_control_period(period_s)
