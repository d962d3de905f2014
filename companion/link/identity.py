"""Who may change what the daemon believes (docs/design.md "Identity on the link").

Only the pinned autopilot moves the vehicle state; only the configured target ids move the target.
The autopilot is pinned by (sysid, compid) from the config, or latched when exactly one
autopilot is heard (ArduPilot's and PX4's own GCS-latching idea, applied the other way round).
"""

from __future__ import annotations

from dataclasses import dataclass, field

MAV_AUTOPILOT_INVALID = 8
# Heartbeat types that are never a flight controller (GCS, onboard computers, gimbals, ...).
_NON_VEHICLE_TYPES = frozenset({6, 18, 26, 27, 30, 31, 32, 33, 34, 35, 36, 37, 38, 39, 40, 41})


@dataclass
class AutopilotPin:
    """Pinned (sysid, compid), or the latching rule when ``sysid`` is None.

    Latching needs ``min_heartbeats`` heartbeats from one candidate spanning ``min_span_s``, and
    no other candidate heard within ``window_s`` (monotonic seconds handed in): two autopilots on
    the link are refused (``ambiguous``), never guessed between. The span is what makes that hold
    against a heartbeat storm: without it a sender at 100 Hz latched on its first two heartbeats,
    10 ms, before the real autopilot's 1 Hz heartbeat could be heard; in 1.1 s a second
    autopilot's heartbeat (MAVLink's nominal 1 Hz, with 10 % for jitter) is heard.
    """

    sysid: int | None
    compid: int = 1
    exclude_sysids: frozenset[int] = frozenset()
    window_s: float = 3.0
    min_heartbeats: int = 2
    min_span_s: float = 1.1
    # (sysid, compid) -> (first, latest heartbeat mono s, count) while heard within window_s
    _candidates: dict[tuple[int, int], tuple[float, float, int]] = field(default_factory=dict)
    _pinned: tuple[int, int] | None = None
    ambiguous: bool = False

    def __post_init__(self) -> None:
        if self.sysid is not None:
            self._pinned = (self.sysid, self.compid)

    @property
    def pinned(self) -> tuple[int, int] | None:
        return self._pinned

    def is_pinned(self, sysid: int, compid: int) -> bool:
        return self._pinned == (sysid, compid)

    def offer_heartbeat(
        self, sysid: int, compid: int, autopilot: int, mav_type: int, mono_s: float
    ) -> bool:
        """Consider one HEARTBEAT; return True if it comes from the pinned autopilot."""
        if self._pinned is not None:
            return self._pinned == (sysid, compid)
        if autopilot == MAV_AUTOPILOT_INVALID or mav_type in _NON_VEHICLE_TYPES:
            return False
        if sysid in self.exclude_sysids:
            return False
        recent = {k: v for k, v in self._candidates.items() if mono_s - v[1] <= self.window_s}
        first_s, _, count = recent.get((sysid, compid), (mono_s, mono_s, 0))
        recent[(sysid, compid)] = (first_s, mono_s, count + 1)
        self._candidates = recent
        self.ambiguous = len(recent) > 1
        if (
            len(recent) == 1
            and count + 1 >= self.min_heartbeats
            and mono_s - first_s >= self.min_span_s
        ):
            self._pinned = (sysid, compid)
            return True
        return False


@dataclass(frozen=True)
class TargetFilter:
    """The configured target ids: ``compid`` None accepts any component of ``sysid``."""

    sysid: int
    compid: int | None = None

    def accepts(self, sysid: int, compid: int) -> bool:
        return sysid == self.sysid and (self.compid is None or compid == self.compid)
