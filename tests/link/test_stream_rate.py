"""link/stream_rate.py: a refused stream interval with slow positions lowers the rate asked."""

from __future__ import annotations

import math

import pytest

from companion.link.stream_rate import (
    FALLBACK_RATES_HZ,
    JUDGE_AFTER_S,
    RATE_OK_FRACTION,
    StreamRate,
    next_rate_hz,
)


def _positions(s: StreamRate, n: int) -> None:
    for _ in range(n):
        s.position()


def test_the_ladder_is_arduplane_s_fastest_stream_at_common_loop_rates() -> None:
    """GCS_MAVLINK::set_message_interval takes the interval in whole ms and DENIES it when
    ms x 800 < the loop period in us: each rung is accepted, and one ms less is not."""
    for loop_hz, rate_hz in zip((400, 300, 200, 100, 50, 25), FALLBACK_RATES_HZ, strict=False):
        interval_ms = round(1e6 / rate_hz) // 1000  # as stream_requests sends it
        assert interval_ms * 800 >= 1e6 / loop_hz
        assert (interval_ms - 1) * 800 < 1e6 / loop_hz
    assert list(FALLBACK_RATES_HZ) == sorted(FALLBACK_RATES_HZ, reverse=True)
    assert next_rate_hz(50.0) == 40.0
    assert next_rate_hz(40.0) == 20.0
    assert next_rate_hz(1000.0) == 250.0
    assert next_rate_hz(5.0) is None


def test_a_refusal_with_slow_positions_lowers_the_rate_once_judged() -> None:
    s = StreamRate(50.0)
    s.requested(10.0)
    s.refused()
    _positions(s, 2)  # the old rate, 1 Hz
    assert s.fall_back(10.0 + JUDGE_AFTER_S - 0.01) is None  # too early to tell
    assert s.fall_back(10.0 + 2.0) == 40.0
    assert s.asked_hz == 40.0 and s.measured_hz == pytest.approx(1.0)
    assert s.fall_back(13.0) is None  # judged: no second step without a new refusal
    s.requested(13.0)  # 40 Hz accepted: no refusal
    _positions(s, 80)
    assert s.fall_back(15.0) is None and s.asked_hz == 40.0


def test_a_refusal_while_positions_come_at_the_rate_is_another_message_s() -> None:
    s = StreamRate(50.0)
    s.requested(0.0)
    s.refused()  # e.g. HOME_POSITION's interval on a firmware without it
    _positions(s, math.ceil(RATE_OK_FRACTION * 50.0 * 2.0))
    assert s.fall_back(2.0) is None
    assert s.asked_hz == 50.0 and not s.exhausted


def test_no_refusal_no_fall_back_however_slow() -> None:
    s = StreamRate(50.0)
    s.requested(0.0)
    s.position()
    assert s.fall_back(100.0) is None and s.asked_hz == 50.0


def test_no_position_since_the_request_is_not_judged() -> None:
    """A PX4 without a global fix streams no GLOBAL_POSITION_INT: a refusal then says nothing
    about the position stream's rate."""
    s = StreamRate(50.0)
    s.requested(0.0)
    s.refused()
    assert s.fall_back(30.0) is None
    s.position()  # the first one, late: the span since the request decides
    assert s.fall_back(30.0) == 40.0


def test_a_new_request_forgets_the_refusal_before_it() -> None:
    s = StreamRate(50.0)
    s.requested(0.0)
    s.refused()
    s.requested(1.0)  # the link came back: asked again
    s.position()
    assert s.fall_back(5.0) is None


def test_refused_at_every_rate_ends_exhausted_at_the_last() -> None:
    s = StreamRate(50.0)
    t = 0.0
    asked = []
    for _ in range(len(FALLBACK_RATES_HZ) + 3):
        s.requested(t)
        s.refused()
        s.position()
        t += 2.0
        lower = s.fall_back(t)
        if lower is not None:
            asked.append(lower)
    assert asked == [40.0, 20.0, 10.0, 5.0]
    assert s.exhausted and s.asked_hz == 5.0


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_a_bad_rate_is_refused_naming_it(bad: float) -> None:
    with pytest.raises(ValueError, match=r"rate_hz .*got"):
        StreamRate(bad)
