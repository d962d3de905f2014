"""The rate asked for the position and attitude streams, lowered when the autopilot refuses it.

ArduPilot DENIES a SET_MESSAGE_INTERVAL whose interval (whole ms) is under 1.25 of its loop
periods (``GCS_MAVLINK::set_message_interval``, through ``cap_message_interval``: 40 Hz at
ArduPlane's default SCHED_LOOP_RATE 50), and the stream keeps its old rate: 1 Hz on real
ArduPlane SITL's SERIAL1. A daemon that only logged the refusal flew on 1 Hz positions. So a
refused stream interval, with positions then arriving below ``RATE_OK_FRACTION`` of the rate
asked, lowers the rate to the next of ``FALLBACK_RATES_HZ``, to be asked again.

The COMMAND_ACK does not say which interval it refuses, so the positions decide: a refusal while
they come at the rate asked (another message's interval) changes nothing, and no rate is judged
before a position has arrived since the request (a vehicle without a fix yet streams none on
PX4). Pure: every call carries the time (monotonic seconds).
"""

from __future__ import annotations

import math

# ArduPilot's shortest interval at SCHED_LOOP_RATE 400, 300, 200, 100, 50 and 25 Hz (whole ms x
# 800 >= the loop period in us, ``cap_message_interval``), then 100 and 200 ms.
FALLBACK_INTERVALS_MS = (4, 5, 7, 13, 25, 50, 100, 200)
FALLBACK_RATES_HZ = tuple(1000.0 / ms for ms in FALLBACK_INTERVALS_MS)
JUDGE_AFTER_S = 1.5  # a request's positions are counted this long before its rate is judged
RATE_OK_FRACTION = 0.8  # positions at this fraction of the rate asked are at the rate


def next_rate_hz(rate_hz: float) -> float | None:
    """The fastest of ``FALLBACK_RATES_HZ`` below ``rate_hz``; None below the last."""
    return next((r for r in FALLBACK_RATES_HZ if r < rate_hz), None)


class StreamRate:
    """The stream rate to ask, from the refusals and the positions heard since the last ask."""

    def __init__(self, rate_hz: float) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"rate_hz must be a finite rate > 0 Hz, got {rate_hz!r}")
        self.asked_hz = rate_hz
        self.exhausted = False  # refused at the last of FALLBACK_RATES_HZ too
        self.measured_hz: float | None = None  # positions per second when last judged
        self._asked_mono_s: float | None = None
        self._positions = 0
        self._refused = False

    def requested(self, mono_s: float) -> None:
        """The streams were just asked at ``asked_hz``: count their positions from now."""
        self._asked_mono_s = mono_s
        self._positions = 0
        self._refused = False

    def refused(self) -> None:
        """The autopilot refused one of our stream intervals (MAV_CMD_SET_MESSAGE_INTERVAL)."""
        self._refused = True

    def position(self) -> None:
        """A position report (GLOBAL_POSITION_INT) arrived."""
        self._positions += 1

    def fall_back(self, mono_s: float) -> float | None:
        """The lower rate to ask now, or None (no refusal since the ask, positions at the rate,
        too early to tell, or nothing lower to ask: ``exhausted``)."""
        t0 = self._asked_mono_s
        if not self._refused or t0 is None or self._positions == 0:
            return None
        span_s = mono_s - t0
        if span_s < JUDGE_AFTER_S:
            return None
        self.measured_hz = self._positions / span_s
        self._refused = False  # judged: another refusal is needed to judge again
        if self.measured_hz >= RATE_OK_FRACTION * self.asked_hz:
            return None
        lower = next_rate_hz(self.asked_hz)
        if lower is None:
            self.exhausted = True
            return None
        self.asked_hz = lower
        return lower
