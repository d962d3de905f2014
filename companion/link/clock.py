"""Vehicle time from the autopilot's time_boot_ms (docs/design.md "Time").

Vehicle time between two messages is extrapolated from the monotonic clock (handed in, never
read here) scaled by the observed rate of vehicle time over monotonic time, so a simulator
running faster than real time is stepped at the right rate in *its* time. An autopilot reboot
(time_boot_ms going backwards) is absorbed into an offset: the time handed to the core never
jumps back, and the caller learns of the reboot to re-request its streams.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class VehicleClock:
    """Maps (time_boot_ms, arrival monotonic s) pairs to a continuous vehicle time in seconds.

    ``reboot_backstep_s``: a backward step of time_boot_ms larger than this is a reboot; smaller
    ones are reordered messages and are ignored.
    """

    reboot_backstep_s: float = 1.0
    # Long enough that a burst of queued messages after a stall barely moves the estimate.
    rate_window_s: float = 3.0
    max_rate: float = 100.0

    def __post_init__(self) -> None:
        self._offset_s = 0.0
        self._boot_s: float | None = None  # latest time_boot in seconds (this boot)
        self._arrival_mono_s = 0.0
        self._ref: tuple[float, float] | None = None  # (vehicle t, mono) at the window start
        self.rate = 1.0  # vehicle seconds per monotonic second
        self._windows = 0
        self._last_now_s = float("-inf")
        self.reboots = 0

    @property
    def started(self) -> bool:
        return self._boot_s is not None

    def observe(self, time_boot_ms: int, mono_s: float) -> bool:
        """Record a vehicle message's stamp; return True if it shows a reboot."""
        boot_s = time_boot_ms / 1000.0
        if self._boot_s is None:
            self._boot_s, self._arrival_mono_s = boot_s, mono_s
            self._ref = (boot_s + self._offset_s, mono_s)
            return False
        if boot_s < self._boot_s - self.reboot_backstep_s:
            # Continue from where we were: the new boot's time zero lands at the last time seen.
            self._offset_s = max(self._last_now_s, self._boot_s + self._offset_s) - boot_s
            self._boot_s, self._arrival_mono_s = boot_s, mono_s
            self._ref = (boot_s + self._offset_s, mono_s)
            self.reboots += 1
            return True
        if boot_s <= self._boot_s:
            return False
        self._boot_s, self._arrival_mono_s = boot_s, mono_s
        self._update_rate(boot_s + self._offset_s, mono_s)
        return False

    def _update_rate(self, t_s: float, mono_s: float) -> None:
        assert self._ref is not None
        t0, m0 = self._ref
        dm = mono_s - m0
        if dm >= self.rate_window_s:
            measured = min(max((t_s - t0) / dm, 1.0 / self.max_rate), self.max_rate)
            self.rate = measured if self._windows == 0 else 0.5 * (self.rate + measured)
            self._windows += 1
            self._ref = (t_s, mono_s)

    def vehicle_time(self, time_boot_ms: int) -> float:
        """A message's own stamp on the continuous time base (s)."""
        return time_boot_ms / 1000.0 + self._offset_s

    def now(self, mono_s: float) -> float:
        """Vehicle time at monotonic ``mono_s``: latest stamp + rate x time since it arrived."""
        if self._boot_s is None:
            raise ValueError("VehicleClock.now: no vehicle message seen yet")
        t = self._boot_s + self._offset_s + self.rate * max(0.0, mono_s - self._arrival_mono_s)
        # Never hand the core a time earlier than one already handed out.
        t = max(t, self._last_now_s)
        self._last_now_s = t
        return t

    def mono_at(self, t_s: float) -> float:
        """The monotonic time at which vehicle time will reach ``t_s`` (for select timeouts)."""
        if self._boot_s is None:
            raise ValueError("VehicleClock.mono_at: no vehicle message seen yet")
        return self._arrival_mono_s + (t_s - self._boot_s - self._offset_s) / self.rate
