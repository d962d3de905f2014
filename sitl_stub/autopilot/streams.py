"""Telemetry stream scheduler: per-message intervals in autopilot (boot) time.

Rates follow MAV_CMD_SET_MESSAGE_INTERVAL semantics: interval_us > 0 sets the period, 0 restores
the profile default, -1 stops the stream. ArduPilot's REQUEST_DATA_STREAM groups map onto the
same table (``STREAM_GROUPS``, after ArduPlane's GCS_MAVLink stream lists).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

# MAV_DATA_STREAM id -> messages of that group the stub streams (ArduPlane's ap_message groups).
STREAM_GROUPS: Mapping[int, tuple[str, ...]] = {
    2: ("SYS_STATUS",),  # EXTENDED_STATUS
    6: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),  # POSITION
    10: ("ATTITUDE", "AHRS2"),  # EXTRA1 (ArduPlane SITL: SIMSTATE, AOA_SSA, ESC_TELEMETRY too)
    11: ("VFR_HUD",),  # EXTRA2
    12: ("SYSTEM_TIME", "WIND"),  # EXTRA3
}


class Streams:
    """Which message is due when; ``max_rate_hz`` caps every stream (the physics rate).

    ``buckets`` (ArduPilot): streams of one interval (whole ms) share a schedule and leave
    together, in the order of ``defaults_hz`` (``GCS_MAVLINK::set_ap_message_interval`` puts a
    message in the bucket of its interval, and leaves one already there alone; a bucket sends
    its ids in ap_message order, so ArduPlane SITL's ATTITUDE went out just before
    GLOBAL_POSITION_INT, with the same time_boot_ms). Without (PX4): each stream runs from the
    time its interval was set."""

    def __init__(
        self, defaults_hz: Mapping[str, float], max_rate_hz: float, *, buckets: bool = False
    ) -> None:
        self._defaults = dict(defaults_hz)
        self._rank = {name: i for i, name in enumerate(self._defaults)}
        self._buckets = buckets
        self._max_rate_hz = max_rate_hz
        self._interval_s: dict[str, float | None] = {}
        self._next_s: dict[str, float] = {}
        self.reset(0.0)

    def reset(self, t_s: float) -> None:
        """Back to the profile defaults (after a reboot)."""
        self._interval_s = {}
        self._next_s = {}
        for name, hz in self._defaults.items():
            self._set(name, hz, t_s)

    def known(self, name: str) -> bool:
        return name in self._defaults

    def _set(self, name: str, hz: float | None, t_s: float) -> None:
        if hz is None or hz <= 0.0:
            self._interval_s[name] = None
            self._next_s.pop(name, None)
            return
        hz = min(hz, self._max_rate_hz)
        period = 1.0 / hz
        if self._buckets:
            period = max(1, round(1000.0 * period)) / 1000.0  # ArduPilot's uint16 interval_ms
            if name in self._next_s and self._interval_s.get(name) == period:
                return  # "don't need to move it"
            self._interval_s[name] = period
            self._next_s.pop(name, None)
            for other, next_s in self._next_s.items():
                if self._interval_s[other] == period:
                    self._next_s[name] = next_s  # joins that bucket
                    return
        self._interval_s[name] = period
        self._next_s[name] = t_s

    def set_interval_us(self, name: str, interval_us: float, t_s: float) -> None:
        """SET_MESSAGE_INTERVAL: > 0 period in us, 0 default, -1 off."""
        if not math.isfinite(interval_us):
            raise ValueError(f"interval_us must be finite, got {interval_us!r}")
        if interval_us == 0:
            self._set(name, self._defaults.get(name), t_s)
        elif interval_us < 0:
            self._set(name, None, t_s)
        else:
            self._set(name, 1e6 / interval_us, t_s)

    def set_rate_hz(self, name: str, hz: float, t_s: float) -> None:
        self._set(name, hz, t_s)

    def interval_us(self, name: str) -> int:
        """MESSAGE_INTERVAL reply: period in us, -1 if stopped."""
        period = self._interval_s.get(name)
        return -1 if period is None else round(period * 1e6)

    def due(self, t_s: float) -> list[str]:
        """Messages to send at ``t_s``; a stream that fell behind restarts from now."""
        out = []
        for name, next_s in self._next_s.items():
            if t_s + 1e-9 >= next_s:
                out.append(name)
                period = self._interval_s[name]
                assert period is not None
                nxt = next_s + period
                self._next_s[name] = nxt if nxt > t_s else t_s + period
        if self._buckets:
            out.sort(key=lambda n: self._rank.get(n, len(self._rank)))
        return out
