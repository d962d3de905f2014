"""The rate asked for the position and attitude streams, lowered when the autopilot refuses it.

ArduPilot DENIES a SET_MESSAGE_INTERVAL when ``cap_message_interval`` would lengthen it: an
interval of whole ms under the loop period in us / 800, itself cut to whole ms
(``GCS_MAVLINK::set_message_interval``: 40 Hz at ArduPlane's default SCHED_LOOP_RATE 50), and
the stream keeps its old rate: 1 Hz on real ArduPlane SITL's SERIAL1. A daemon that only logged
the refusal flew on 1 Hz positions. So a refused stream interval, with the positions heard
since the request then below ``RATE_OK_FRACTION`` of the rate asked, lowers the rate to the next
of ``FALLBACK_RATES_HZ``, to be asked again.

The COMMAND_ACK does not say which interval it refuses, so the positions decide: a refusal while
they come at the rate asked (another message's interval) changes nothing. Their rate is the
median spacing of their own stamps (vehicle time: SITL's speed-up does not count) since the
request, judged over at least ``JUDGE_SPAN_S`` and ``JUDGE_POSITIONS`` of them: a stream that
starts late (no origin yet, no fix yet), or at the old rate for a moment after an accepted
request, is not read as a slow one. Pure: no clock is read; the positions bring their stamps.
"""

from __future__ import annotations

import math
import statistics
from collections import deque

# ArduPilot's shortest interval at SCHED_LOOP_RATE 400, 300, 200, 100, 50 and 25 Hz (the loop
# period in us / 800 in whole ms, ``cap_message_interval``), then 100 and 200 ms.
FALLBACK_INTERVALS_MS = (3, 4, 6, 12, 25, 50, 100, 200)
FALLBACK_RATES_HZ = tuple(1000.0 / ms for ms in FALLBACK_INTERVALS_MS)
JUDGE_SPAN_S = 1.0  # vehicle time the positions judged must span
JUDGE_POSITIONS = 3  # and how many of them at least
RATE_OK_FRACTION = 0.8  # positions at this fraction of the rate asked are at the rate
_SPACINGS_KEPT = 64  # the latest spacings the median is taken over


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
        self.measured_hz: float | None = None  # the positions' rate when last judged
        self._refused = False
        self._positions = 0
        self._first_t_s = self._last_t_s = 0.0
        self._spacings_s: deque[float] = deque(maxlen=_SPACINGS_KEPT)

    def requested(self) -> None:
        """The streams were just asked at ``asked_hz``: judge the positions from now on."""
        self._refused = False
        self._positions = 0
        self._spacings_s.clear()

    def refused(self) -> None:
        """The autopilot refused a stream interval (MAV_CMD_SET_MESSAGE_INTERVAL) we asked."""
        self._refused = True

    def position(self, t_s: float) -> None:
        """A position report stamped ``t_s`` (vehicle time) arrived."""
        if self._positions == 0:
            self._first_t_s = self._last_t_s = t_s
        elif t_s > self._last_t_s:  # a repeated or reordered stamp is no spacing
            self._spacings_s.append(t_s - self._last_t_s)
            self._last_t_s = t_s
        self._positions += 1

    def fall_back(self) -> tuple[float, float] | None:
        """(the positions' rate, the lower rate to ask now) once a refusal is followed by
        positions judged slow; None otherwise (no refusal since the ask, too few positions to
        tell, at the rate, or nothing lower left to ask: ``exhausted``)."""
        span_s = self._last_t_s - self._first_t_s
        if not self._refused or self._positions < JUDGE_POSITIONS or span_s < JUDGE_SPAN_S:
            return None
        measured_hz = self.measured_hz = 1.0 / statistics.median(self._spacings_s)
        self._refused = False  # judged: another refusal is needed to judge again
        if measured_hz >= RATE_OK_FRACTION * self.asked_hz:
            return None
        lower_hz = next_rate_hz(self.asked_hz)
        if lower_hz is None:
            self.exhausted = True
            return None
        self.asked_hz = lower_hz
        self.requested()
        return measured_hz, lower_hz
