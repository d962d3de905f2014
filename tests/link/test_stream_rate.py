"""link/stream_rate.py: a refused stream interval with slow positions lowers the rate asked."""

from __future__ import annotations

import math

import pytest

from companion.link.stream_rate import (
    FALLBACK_RATES_HZ,
    JUDGE_POSITIONS,
    JUDGE_SPAN_S,
    RATE_OK_FRACTION,
    StreamRate,
    next_rate_hz,
)


def _ardupilot_accepts(interval_us: float, loop_hz: float) -> bool:
    """GCS_MAVLINK::set_message_interval as ArduPilot's C++ does it: whole ms, and DENIED when
    cap_message_interval (the loop period in us / 800 as a uint16_t) would lengthen them."""
    ms = 1 if interval_us < 1000 else int(interval_us) // 1000
    period_us = int(1e6 / loop_hz)  # AP_Scheduler::get_loop_period_us
    capped = int(period_us / 800.0) if ms * 800 < period_us else ms
    return not capped > ms


def _refused(rate_hz: float = 50.0) -> StreamRate:
    """Asked at ``rate_hz`` and refused, no position heard yet."""
    s = StreamRate(rate_hz)
    s.requested()
    s.refused()
    return s


def _positions(s: StreamRate, t0_s: float, rate_hz: float, n: int) -> float:
    for k in range(n):
        s.position(t0_s + k / rate_hz)
    return t0_s + (n - 1) / rate_hz


def test_each_rung_is_the_fastest_arduplane_accepts_at_its_loop_rate() -> None:
    for loop_hz, rate_hz in zip((400, 300, 200, 100, 50, 25), FALLBACK_RATES_HZ, strict=False):
        us = round(1e6 / rate_hz)  # as stream_requests asks it
        assert _ardupilot_accepts(us, loop_hz), (loop_hz, rate_hz)
        assert not _ardupilot_accepts(us - 1000, loop_hz), (loop_hz, rate_hz)
    assert list(FALLBACK_RATES_HZ) == sorted(FALLBACK_RATES_HZ, reverse=True)
    assert next_rate_hz(50.0) == 40.0
    assert next_rate_hz(40.0) == 20.0
    assert next_rate_hz(1000.0) == pytest.approx(1000.0 / 3)
    assert next_rate_hz(5.0) is None


def test_a_refusal_with_slow_positions_lowers_the_rate_once_judged() -> None:
    s = _refused()
    _positions(s, 100.0, 1.0, 2)  # the old rate, 1 Hz: two are too few to tell
    assert s.fall_back() is None
    s.position(102.0)
    s.position(102.0)  # a repeated stamp: no spacing of 0
    lowered = s.fall_back()
    assert lowered is not None and lowered == (pytest.approx(1.0), 40.0)
    assert s.asked_hz == 40.0 and s.measured_hz == pytest.approx(1.0)
    s.position(103.0)
    assert s.fall_back() is None  # judged: no second step without a new refusal
    s.requested()  # 40 Hz accepted: no refusal
    _positions(s, 104.0, 40.0, 80)
    assert s.fall_back() is None and s.asked_hz == 40.0


def test_a_refusal_while_positions_come_at_the_rate_is_another_message_s() -> None:
    s = _refused()  # e.g. HOME_POSITION's interval on a firmware without it
    _positions(s, 0.0, (RATE_OK_FRACTION + 0.05) * 50.0, 60)
    assert s.fall_back() is None
    assert s.asked_hz == 50.0 and not s.exhausted


def test_fast_positions_over_too_short_a_span_are_not_judged() -> None:
    """The first positions after an accepted request can straddle the old rate and the new."""
    s = _refused()
    _positions(s, 0.0, 10.0, 5)  # 0.4 s of 10 Hz
    assert s.fall_back() is None
    _positions(s, 0.4 + 1 / 50, 50.0, 50)  # then the rate asked
    assert s.fall_back() is None and s.asked_hz == 50.0


def test_positions_that_start_late_are_judged_from_the_first_one() -> None:
    """No position before the origin is known (or PX4's fix): a late stream at the rate asked
    is not a slow one, however long after the request it starts."""
    s = _refused(40.0)
    _positions(s, 500.0, 40.0, math.ceil(JUDGE_SPAN_S * 40.0) + 1)
    assert s.fall_back() is None and s.asked_hz == 40.0


def test_rates_are_judged_on_the_positions_stamps_not_on_arrival() -> None:
    """SITL at 10 x: 4 Hz of vehicle time arrives 40 times a wall second; the stamps say 4."""
    s = _refused()
    _positions(s, 0.0, 4.0, 9)
    assert s.fall_back() == (pytest.approx(4.0), 40.0)


def test_no_refusal_no_fall_back_however_slow() -> None:
    s = StreamRate(50.0)
    s.requested()
    _positions(s, 0.0, 0.5, 10)
    assert s.fall_back() is None and s.asked_hz == 50.0


def test_a_new_request_forgets_the_refusal_and_the_positions_before_it() -> None:
    s = _refused()
    _positions(s, 0.0, 1.0, 2)
    s.requested()  # the link came back: asked again
    _positions(s, 10.0, 1.0, 5)
    assert s.fall_back() is None


def test_refused_at_every_rate_ends_exhausted_at_the_last() -> None:
    s = StreamRate(50.0)
    t = 0.0
    asked = []
    for _ in range(len(FALLBACK_RATES_HZ) + 3):
        s.requested()
        s.refused()
        t = _positions(s, t + 1.0, 1.0, JUDGE_POSITIONS)
        lowered = s.fall_back()
        if lowered is not None:
            asked.append(lowered[1])
    assert asked == [40.0, 20.0, 10.0, 5.0]
    assert s.exhausted and s.asked_hz == 5.0 and s.measured_hz == pytest.approx(1.0)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_a_bad_rate_is_refused_naming_it(bad: float) -> None:
    with pytest.raises(ValueError, match=r"rate_hz .*got"):
        StreamRate(bad)
