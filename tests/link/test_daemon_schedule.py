"""When the loop steps (daemon._maybe_step): vehicle samples fed in directly, no sockets."""

from __future__ import annotations

import itertools
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.app.daemon import Daemon
from companion.config import parse_config
from companion.core_types import CoreOutput, SupervisionState

from .fake_autopilot import ORIGIN
from .helpers import heartbeat, wire

RATE_HZ = 50.0
PERIOD_S = 1.0 / RATE_HZ


class StepRecorder:
    """A core that only records the times it is stepped at (and sends nothing)."""

    def __init__(self, _cfg: object) -> None:
        self.step_times: list[float] = []

    def on_vehicle(self, s: Any) -> None: ...
    def on_target(self, s: Any) -> None: ...
    def on_autopilot_status(self, s: Any) -> None: ...
    def on_attitude_target(self, s: Any) -> None: ...
    def on_link(self, connected: bool, t_s: float) -> None: ...
    def set_control_period(self, period_s: float) -> None: ...

    def step(self, t_s: float, *, log_row: bool = True) -> CoreOutput:
        self.step_times.append(t_s)
        return CoreOutput(SupervisionState.DISENGAGED, None, (), (), {})


def _daemon() -> tuple[Daemon, StepRecorder]:
    cfg = parse_config(
        {
            "link": {"autopilot": "udpout:127.0.0.1:9", "autopilot_sysid": 1},
            "vehicle": {"profile": "ardupilot", "airspeed_m_s": 20.0, "r_min_m": 60.0},
            "target": {"sysid": 2},
            "output": {"style": "rates", "rate_hz": RATE_HZ},
            "origin": {
                "lat_deg": ORIGIN.origin_lat_deg,
                "lon_deg": ORIGIN.origin_lon_deg,
                "alt_m": ORIGIN.origin_alt_m,
            },
        }
    )
    d = Daemon(cfg, core_factory=StepRecorder)
    d.autopilot = _NoLink()  # type: ignore[assignment]
    d.decoder.handle(wire(heartbeat(15)), 0.0)  # pins the autopilot
    assert isinstance(d.core, StepRecorder)
    return d, d.core


def _feed(d: Daemon, arrivals: list[tuple[float, int]]) -> list[int]:
    """Hand in GLOBAL_POSITION_INT (arrival mono s, time_boot_ms) in order, running the loop's
    step check after each, and between arrivals every millisecond (its select timeouts).
    Returns the stamps (ms) of the samples answered on arrival."""
    answered = []
    mono = arrivals[0][0]
    for arrive, boot_ms in arrivals:
        while mono + 1e-3 < arrive:
            mono += 1e-3
            d._maybe_step(mono)
        mono = arrive
        gpi = mav2.MAVLink_global_position_int_message(
            boot_ms, ORIGIN_LAT_E7, ORIGIN_LON_E7, 684000, 100000, 2000, 0, 0, 9000
        )
        d._dispatch(d.decoder.handle(wire(gpi), mono), mono)
        before = d.steps
        d._maybe_step(mono)
        if d.steps > before:
            answered.append(boot_ms)
    return answered


ORIGIN_LAT_E7 = round(ORIGIN.origin_lat_deg * 1e7)
ORIGIN_LON_E7 = round(ORIGIN.origin_lon_deg * 1e7)


class _NoLink:
    drained = True

    def send(self, msg: Any) -> bytes:
        raise AssertionError(f"nothing is sent by a core that answers None, got {msg}")


def _arrivals(stamps_ms: list[int]) -> list[Any]:
    """Arrival (mono s) = stamp + 0 or 0.6 ms of transport jitter, alternately."""
    return [(1.0 + (s + 0.6 * (k % 2)) / 1000.0, s) for k, s in enumerate(stamps_ms)]


def test_every_sample_at_the_rate_is_answered_on_arrival_even_a_late_one_and_the_next() -> None:
    d, core = _daemon()
    # one sample sent (stamped) 9 ms late: the on-time one after it comes only 11 ms later
    stamps = [s + 9 if s == 1000 else s for s in range(0, 2000, 20)]
    answered = _feed(d, _arrivals(stamps))
    assert answered == stamps
    assert len(core.step_times) == len(stamps)


def test_a_gap_does_not_stop_answering_samples_on_arrival() -> None:
    d, _ = _daemon()
    # four samples lost (a 100 ms gap): the clock steps in the gap, then samples resume
    stamps = [s for s in range(0, 3000, 20) if not 1000 < s < 1100]
    answered = _feed(d, _arrivals(stamps))
    assert answered == stamps


def test_a_faster_stream_is_decimated_to_the_rate() -> None:
    d, core = _daemon()
    stamps = list(range(0, 2000, 10))  # 100 Hz
    answered = _feed(d, _arrivals(stamps))
    gaps = [b - a for a, b in itertools.pairwise(answered)]
    assert gaps and min(gaps) >= 0.75 * PERIOD_S * 1000.0
    # about the rate: every other sample, and no clock steps in between
    assert abs(len(core.step_times) - len(stamps) / 2) <= 2


def test_the_loop_does_not_wait_while_a_read_left_messages_behind() -> None:
    """A read cut by its budget may leave a datagram's rest in pymavlink's buffer, where select
    cannot see it: the loop polls again at once instead of waiting for the next datagram."""
    d, _ = _daemon()
    link = _NoLink()
    d.autopilot = link  # type: ignore[assignment]
    link.drained = False
    assert d._wait_s() == 0.0
    link.drained = True
    assert d._wait_s() > 0.0
