"""Commitment to a time-optimal plan across a jump of the minimum time (Remark 3.12).

The minimum time T to C is discontinuous: a plan whose straight piece has shrunk to zero (a
u_max arc that touches C from outside, the cw turn circle tangent to a ccw C) stops existing
when noise moves C by a centimetre, and T jumps to another lap (8.7 s -> 20.6 s in the case
that found it, a restart 240 m from C after a link loss: the feedback then alternated between
the two plans for 20 s and the envelope monitor tripped). Such a plan still flies to within
centimetres of C. So, when a re-solve's T jumps past what the last plan had left, the last plan
is kept while flying its remaining pieces from the present state ends within ``MISS_FRACTION``
of R and ``MISS_HEADING_RAD`` of C's tangent: inside the field hold's entry, which takes over.
Pure: every function works on the state handed in.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.guidance.time_optimal import Segment, fly_segments

JUMP_S = 0.25  # a re-solve more than this above the last plan's remaining time is a jump
MISS_FRACTION = 0.05  # of R: the kept plan must end this close to C ...
MISS_HEADING_RAD = math.radians(15.0)  # ... and this close to its tangent


@dataclass(frozen=True)
class Commitment:
    """A plan (``segments``: (turn rate rad/s, duration s)) made at plan time ``t_s``."""

    t_s: float
    segments: tuple[Segment, ...]
    kind: str

    def remaining(self, t_s: float) -> tuple[Segment, ...]:
        """The pieces still to fly at ``t_s`` (the first one shortened by the time flown)."""
        elapsed = max(0.0, t_s - self.t_s)
        out: list[Segment] = []
        for u, d in self.segments:
            if elapsed >= d:
                elapsed -= d
                continue
            out.append((u, d - elapsed))
            elapsed = 0.0
        return tuple(out)

    def remaining_time_s(self, t_s: float) -> float:
        return sum(d for _, d in self.remaining(t_s))


def miss(
    rel_x_m: float,
    rel_y_m: float,
    heading_rad: float,
    segments: Sequence[Segment],
    speed_m_s: float,
    radius_m: float,
    sign: float,
) -> tuple[float, float]:
    """(|distance to C's centre - R| m, heading error to C's tangent rad) at the end of
    ``segments`` flown from (x, y, heading) relative to C's centre (``sign`` +1: ccw)."""
    x, y, th = fly_segments(rel_x_m, rel_y_m, heading_rad, segments, speed_m_s)
    tangent = math.atan2(y, x) + sign * 0.5 * math.pi
    return abs(math.hypot(x, y) - radius_m), abs(math.remainder(th - tangent, 2.0 * math.pi))


def keeps(
    commitment: Commitment,
    t_s: float,
    rel_x_m: float,
    rel_y_m: float,
    heading_rad: float,
    speed_m_s: float,
    radius_m: float,
    sign: float,
) -> bool:
    """True if the remaining plan, flown from the present state, still ends on C (tolerances)."""
    left = commitment.remaining(t_s)
    if not left:
        return False
    pos_err, head_err = miss(rel_x_m, rel_y_m, heading_rad, left, speed_m_s, radius_m, sign)
    return pos_err <= MISS_FRACTION * radius_m and head_err <= MISS_HEADING_RAD


def turn_rate(commitment: Commitment, t_s: float, period_s: float) -> float:
    """The plan's mean turn rate over [t_s, t_s + period_s] (a switch inside the period is
    flown as the rate that ends it with the plan's heading, as ``feedback_turn_rates`` does)."""
    left = commitment.remaining(t_s)
    total, start = 0.0, 0.0
    for u, d in left:
        total += u * max(0.0, min(start + d, period_s) - start)
        start += d
        if start >= period_s:
            break
    covered = min(start, period_s)
    return total / covered if covered > 0.0 else 0.0
