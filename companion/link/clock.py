"""Vehicle time from the autopilot's time_boot_ms (docs/design.md "Time").

Vehicle time between two messages is extrapolated from the monotonic clock (handed in, never
read here) scaled by the observed rate of vehicle time over monotonic time, so a simulator
running faster than real time is stepped at the right rate in *its* time.

Only stamps of the vehicle's own state may be fed here (``decode.CLOCK_SOURCES``): PX4's
``MavlinkStreamAttitudeTarget`` (src/modules/mavlink/streams/ATTITUDE_TARGET.hpp) sends
``att_sp.timestamp / 1000``, and when no attitude setpoint was published for 500 ms it re-sends
the last one (zeroed if none) on every rates-setpoint update: a frozen stamp, 59.0 s while
ATTITUDE was past 60.1 s on PX4 v1.16 SITL in rate mode.

A stamp off the current time base (more than ``reboot_backstep_s`` behind it, or further ahead
than the measured rate allows) is only a *candidate* of a new base. The clock keeps running on
the old base and the candidate's messages are refused (``Stamp.PENDING``) until
``confirm_messages`` stamps of ``confirm_sources`` message types, spanning ``confirm_span_s``,
agree on the new base, with no advancing stamp of the old base in between (one discards the
candidate). A confirmed new base, backward (a reboot) or forward (a jump), is absorbed into an
offset: the time handed out continues from where it was, never jumping back nor forward, and the
caller learns of a reboot once, to re-request its streams.

Hostile stamps (issue 11). The stamps come from the pinned (sysid, compid), which anyone on an
unsigned link can claim, so no sequence of them may move time faster than the monotonic clock
allows. Invariant, for any two values x_i, x_j handed out at monotonic m_i <= m_j (``now()``,
and ``vehicle_time()`` of every stamp ``observe`` did not refuse)::

    x_j - x_i <= rate_max (m_j - m_i) + burst_slack_s,  and now() never decreases.

It is kept by a running minimum g = min(x_i - rate_max m_i) over what was handed out: a stamp
above g + burst_slack_s + rate_max m is only a candidate (counted ``over_rate_max``), and the
rate estimate is clipped to ``rate_max``. The slack is the burst a stall may deliver at once: a
reader stalled d monotonic seconds gets rate x d of queued stamps in one go (10 s: a 1.25 s stall
at 8x). A simulator at speed-up N needs rate_max above N with a margin, 2 N (else its time
lags); a real aircraft 1.5.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum


class Stamp(Enum):
    """What :meth:`VehicleClock.observe` made of a stamp."""

    CURRENT = "current"  # on the current base (or a little behind it: reordered)
    PENDING = "pending"  # on an unconfirmed candidate base: the message must not be used
    REBOOT = "reboot"  # confirmed a reboot; the stamp is on the new base
    JUMP = "jump"  # confirmed a forward jump of the same boot; the stamp is on the new base


@dataclass
class VehicleClock:
    """Maps (time_boot_ms, arrival monotonic s) pairs to a continuous vehicle time in seconds.

    ``reboot_backstep_s``: a stamp further back than this is a candidate reboot; smaller steps
    are reordered messages and are ignored. A stamp more than ``forward_slack_s`` +
    ``forward_rate_factor`` x rate x (monotonic s since the latest stamp) ahead is a candidate
    forward jump (before the first rate window: ``rate_max`` instead of the rate, so a fast
    simulator is never mistaken for one), and so is one beyond the module docstring's bound.
    Candidate stamps agree when their spread is within ``agree_tol_s`` of what the rate bounds
    allow between their arrivals. ``rate_max``: the highest vehicle/monotonic rate believed
    (config ``link.time_rate_max``); ``burst_slack_s`` the invariant's slack (module docstring).
    """

    reboot_backstep_s: float = 1.0
    forward_slack_s: float = 2.0
    forward_rate_factor: float = 2.0
    confirm_messages: int = 3
    confirm_sources: int = 2
    confirm_span_s: float = 0.2
    agree_tol_s: float = 0.5
    # Long enough that a burst of queued messages after a stall barely moves the estimate.
    rate_window_s: float = 3.0
    rate_max: float = 20.0
    burst_slack_s: float = 10.0
    max_candidate_stamps: int = 32

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_max) and self.rate_max >= 1.0):
            raise ValueError(f"rate_max must be a finite number >= 1, got {self.rate_max!r}")
        self._offset_s = 0.0
        self._boot_s: float | None = None  # latest time_boot in seconds (current base)
        self._arrival_mono_s = 0.0
        self._ref: tuple[float, float] | None = None  # (vehicle t, mono) at the window start
        self.rate = 1.0  # vehicle seconds per monotonic second
        self._windows = 0
        self._last_now_s = float("-inf")
        # min over handed-out (t, mono) of t - rate_max mono: the invariant's running reference.
        self._g_min_s = float("inf")
        # The pending candidate base: (time_boot s, arrival mono s, message type), arrival order.
        self._candidate: list[tuple[float, float, str]] = []
        self.reboots = 0
        self.forward_jumps = 0
        self.candidates_discarded = 0
        self.over_rate_max = 0  # stamps made candidates by the rate_max bound alone

    @property
    def started(self) -> bool:
        return self._boot_s is not None

    @property
    def candidate_pending(self) -> bool:
        return bool(self._candidate)

    def observe(self, time_boot_ms: int, mono_s: float, source: str = "") -> Stamp:
        """Record a state message's stamp (``source``: its message type); see :class:`Stamp`."""
        boot_s = time_boot_ms / 1000.0
        if self._boot_s is None:
            self._boot_s, self._arrival_mono_s = boot_s, mono_s
            self._ref = (boot_s + self._offset_s, mono_s)
            self._note_handed_out(boot_s + self._offset_s, mono_s)
            return Stamp.CURRENT
        _, rate_hi = self._rate_bounds()
        elapsed_s = max(0.0, mono_s - self._arrival_mono_s)
        ahead_max_s = self.forward_slack_s + rate_hi * elapsed_s
        if boot_s < self._boot_s - self.reboot_backstep_s or boot_s > self._boot_s + ahead_max_s:
            return self._offer_candidate(boot_s, mono_s, source)
        if boot_s + self._offset_s > self._ceiling(mono_s):
            # Within the rate window of the latest stamp, but the stamps together would run
            # faster than rate_max: steps of up to forward_slack_s each, or a walked-up rate.
            self.over_rate_max += 1
            return self._offer_candidate(boot_s, mono_s, source)
        self._note_handed_out(boot_s + self._offset_s, mono_s)
        if boot_s <= self._boot_s:
            return Stamp.CURRENT  # reordered, or a repeat: on this base, the clock stays
        if self._candidate:
            self._candidate.clear()  # the old base is alive: the candidate was a stray
            self.candidates_discarded += 1
        self._boot_s, self._arrival_mono_s = boot_s, mono_s
        self._update_rate(boot_s + self._offset_s, mono_s)
        return Stamp.CURRENT

    def _ceiling(self, mono_s: float) -> float:
        """The latest time the invariant allows at ``mono_s`` (module docstring)."""
        return self._g_min_s + self.burst_slack_s + self.rate_max * mono_s

    def _note_handed_out(self, t_s: float, mono_s: float) -> None:
        self._g_min_s = min(self._g_min_s, t_s - self.rate_max * mono_s)

    def _rate_bounds(self) -> tuple[float, float]:
        """Lowest and highest plausible vehicle/monotonic rate."""
        if self._windows == 0:
            return 1.0 / self.rate_max, self.rate_max
        f = self.forward_rate_factor
        return self.rate / f, min(self.rate * f, self.rate_max)

    def _agrees(self, boot_s: float, mono_s: float) -> bool:
        """True if the stamp is on the same base as every candidate stamp so far."""
        lo, hi = self._rate_bounds()
        for b, m, _ in self._candidate:
            dm = max(0.0, mono_s - m)
            if not lo * dm - self.agree_tol_s <= boot_s - b <= hi * dm + self.agree_tol_s:
                return False
        return True

    def _offer_candidate(self, boot_s: float, mono_s: float, source: str) -> Stamp:
        if self._candidate and not self._agrees(boot_s, mono_s):
            self._candidate.clear()  # neither base: start a new candidate from this stamp
            self.candidates_discarded += 1
        self._candidate.append((boot_s, mono_s, source))
        del self._candidate[: -self.max_candidate_stamps]
        stamps = [b for b, _, _ in self._candidate]
        confirmed = (
            len(self._candidate) >= self.confirm_messages
            and len({s for _, _, s in self._candidate}) >= self.confirm_sources
            and max(stamps) - min(stamps) >= self.confirm_span_s
        )
        if not confirmed:
            return Stamp.PENDING
        assert self._boot_s is not None
        new_boot_s, new_mono_s, _ = max(self._candidate)
        self._candidate.clear()
        # Either way continue from where we were: the newest candidate stamp lands where the old
        # base had got to by its arrival (or at the last time handed out, if later). A forward
        # jump is absorbed like a reboot: a forged base hours ahead moves no time.
        old_t_s = self._boot_s + self._offset_s
        old_t_s += self.rate * max(0.0, new_mono_s - self._arrival_mono_s)
        new_t_s = max(self._last_now_s, min(old_t_s, self._ceiling(new_mono_s)))
        if new_boot_s < self._boot_s:
            self.reboots += 1
            verdict = Stamp.REBOOT
        else:
            self.forward_jumps += 1
            verdict = Stamp.JUMP
        self._offset_s = new_t_s - new_boot_s
        self._boot_s, self._arrival_mono_s = new_boot_s, new_mono_s
        self._ref = (new_t_s, new_mono_s)
        self._note_handed_out(new_t_s, new_mono_s)
        return verdict

    def _update_rate(self, t_s: float, mono_s: float) -> None:
        assert self._ref is not None
        t0, m0 = self._ref
        dm = mono_s - m0
        if dm >= self.rate_window_s:
            measured = min(max((t_s - t0) / dm, 1.0 / self.rate_max), self.rate_max)
            self.rate = measured if self._windows == 0 else 0.5 * (self.rate + measured)
            self._windows += 1
            self._ref = (t_s, mono_s)

    def vehicle_time(self, time_boot_ms: int) -> float:
        """A message's own stamp on the continuous time base (s)."""
        return time_boot_ms / 1000.0 + self._offset_s

    def now(self, mono_s: float) -> float:
        """Vehicle time at monotonic ``mono_s``: latest stamp + rate x time since it arrived.

        Never earlier than a time already handed out, never beyond the rate_max bound.
        """
        if self._boot_s is None:
            raise ValueError("VehicleClock.now: no vehicle message seen yet")
        t = self._boot_s + self._offset_s + self.rate * max(0.0, mono_s - self._arrival_mono_s)
        t = max(min(t, self._ceiling(mono_s)), self._last_now_s)
        self._last_now_s = t
        self._note_handed_out(t, mono_s)
        return t

    def mono_at(self, t_s: float) -> float:
        """The monotonic time at which vehicle time will reach ``t_s`` (for select timeouts)."""
        if self._boot_s is None:
            raise ValueError("VehicleClock.mono_at: no vehicle message seen yet")
        return self._arrival_mono_s + (t_s - self._boot_s - self._offset_s) / self.rate
