"""The vehicle clock: which stamps feed it, and when a new time base (a reboot) is believed.

Found on PX4 v1.16 SITL: ATTITUDE_TARGET carries the last setpoint's stamp (59,004 ms while
ATTITUDE was past 60,104 ms); fed to the clock it was taken for a reboot 659 times in 150 s.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.core_types import AttitudeTargetEcho, TargetSample, VehicleSample
from companion.geometry.geodesy import LocalFrame
from companion.link.clock import Stamp, VehicleClock
from companion.link.decode import CLOCK_SOURCES, LinkDecoder, LinkEvent
from companion.link.identity import AutopilotPin, TargetFilter

from .helpers import wire

FRAME = LocalFrame(46.5, 6.6, 500.0)


def make_decoder(frame: LocalFrame = FRAME) -> LinkDecoder:
    return LinkDecoder(
        profile="px4",
        style="rates",
        pin=AutopilotPin(1, 1),
        target=TargetFilter(2, None),
        target_source="global_position_int",
        frame=frame,
        default_airspeed_m_s=20.0,
    )


def attitude(t_ms: int) -> Any:
    return wire(mav2.MAVLink_attitude_message(t_ms, 0.1, 0.0, 1.0, 0.0, 0.0, 0.0))


def gpi(t_ms: int) -> Any:
    lat, lon, alt = FRAME.to_geodetic(np.array([100.0, 200.0, 150.0]))
    return wire(
        mav2.MAVLink_global_position_int_message(
            t_ms, round(lat * 1e7), round(lon * 1e7), round(alt * 1e3), 150_000, 2000, 0, 0, 9000
        )
    )


def system_time(t_ms: int) -> Any:
    return wire(mav2.MAVLink_system_time_message(1_767_225_600_000_000 + t_ms * 1000, t_ms))


def attitude_target(t_ms: int) -> Any:
    return wire(mav2.MAVLink_attitude_target_message(t_ms, 0, [1, 0, 0, 0], 0.1, 0.0, 0.0, 0.5))


def position_target_local(t_ms: int) -> Any:
    return wire(mav2.MAVLink_position_target_local_ned_message(t_ms, 1, 0, *[0.0] * 11))


def position_target_global(t_ms: int) -> Any:
    return wire(mav2.MAVLink_position_target_global_int_message(t_ms, 5, 0, 0, 0, *[0.0] * 9))


def reboots(events: list[Any]) -> list[Any]:
    return [e for e in events if isinstance(e, LinkEvent) and e.kind == "reboot"]


def samples(events: list[Any]) -> list[VehicleSample]:
    return [e for e in events if isinstance(e, VehicleSample)]


# -- rule 1: only the vehicle's own state feeds the clock -----------------------------------------
def test_clock_sources_are_state_messages_that_carry_time_boot_ms() -> None:
    for name in CLOCK_SOURCES:
        cls = next(c for c in mav2.mavlink_map.values() if c.msgname == name)
        assert "time_boot_ms" in cls.fieldnames, name
    assert {"ATTITUDE", "GLOBAL_POSITION_INT", "SYSTEM_TIME"} <= CLOCK_SOURCES
    echoes = {"ATTITUDE_TARGET", "POSITION_TARGET_LOCAL_NED", "POSITION_TARGET_GLOBAL_INT"}
    assert not echoes & CLOCK_SOURCES


def test_setpoint_echoes_and_unlisted_messages_never_touch_the_clock() -> None:
    d = make_decoder()
    d.handle(attitude(60_104), 10.0)
    before = d.clock.now(10.0)
    junk = [
        attitude_target(59_004),
        attitude_target(0),
        position_target_local(1_000),
        position_target_global(900_000_000),
        wire(mav2.MAVLink_named_value_float_message(5, b"x", 1.0)),  # time_boot_ms, not state
    ]
    for i in range(300):  # 3 types of echo, all agreeing with each other: still ignored
        for msg in junk:
            # ATTITUDE_TARGET is read for its q alone (the envelope's setpoint check)
            events = d.handle(msg, 10.0 + 0.001 * i)
            if msg.get_type() == "ATTITUDE_TARGET":
                assert len(events) == 1 and isinstance(events[0], AttitudeTargetEcho)
            else:
                assert events == []
    assert not d.clock.candidate_pending
    assert d.clock.now(10.3) == pytest.approx(before + 0.3)
    assert d.last_time_boot_ms == 60_104
    assert "unconfirmed_time_base" not in d.rejected


def test_system_time_is_decoded_and_feeds_the_clock() -> None:
    d = make_decoder()
    assert d.handle(system_time(42_000), 5.0) == []
    assert d.clock.started
    assert d.clock.now(5.5) == pytest.approx(42.5)
    d.handle(system_time(43_000), 6.0)
    assert d.last_time_boot_ms == 43_000


def test_stale_attitude_target_among_state_messages_raises_no_reboot() -> None:
    """PX4 rate mode for 150 s: ATTITUDE 20 Hz, GLOBAL_POSITION_INT 5 Hz, ATTITUDE_TARGET 10 Hz
    frozen at the last setpoint (59,004 ms), then zero (none yet after a mode change)."""
    d = make_decoder()
    events: list[Any] = []
    for k in range(3000):  # 20 Hz ticks of 50 ms
        t_ms = 60_104 + 50 * k
        mono = 1000.0 + 0.05 * k
        events += d.handle(attitude(t_ms), mono)
        if k % 4 == 0:
            events += d.handle(gpi(t_ms), mono + 0.001)
        if k % 2 == 0:
            events += d.handle(attitude_target(59_004 if k < 1500 else 0), mono + 0.002)
        assert abs(d.clock.now(mono + 0.003) - t_ms / 1000.0) < 0.1
    assert reboots(events) == [] and d.clock.reboots == 0
    got = samples(events)
    assert len(got) == 750
    assert [s.t_s for s in got] == pytest.approx([(60_104 + 200 * i) / 1000 for i in range(750)])
    assert "unconfirmed_time_base" not in d.rejected
    assert d.clock.now(1150.0) == pytest.approx(210.104, abs=0.1)


# -- rule 2: a reboot needs agreeing state messages --------------------------------------------
def test_clock_reboot_needs_agreeing_stamps_of_two_types_and_keeps_time_continuous() -> None:
    c = VehicleClock()
    assert c.observe(100_000, 0.0, "ATTITUDE") is Stamp.CURRENT
    assert c.now(0.5) == pytest.approx(100.5)
    assert c.observe(101_000, 1.0, "ATTITUDE") is Stamp.CURRENT
    assert c.observe(100_800, 1.05, "GLOBAL_POSITION_INT") is Stamp.CURRENT  # reordered 0.2 s
    # One stamp ~99 s back is a candidate, not a reboot; the clock runs on the old base.
    assert c.observe(2_000, 2.0, "ATTITUDE") is Stamp.PENDING
    assert c.now(2.0) == pytest.approx(102.0)
    assert c.observe(2_050, 2.05, "ATTITUDE") is Stamp.PENDING
    assert c.observe(2_300, 2.3, "ATTITUDE") is Stamp.PENDING  # one message type only
    assert c.reboots == 0
    assert c.observe(2_310, 2.31, "SYSTEM_TIME") is Stamp.REBOOT
    assert c.reboots == 1
    t = c.now(2.31)
    assert t >= 102.3
    assert c.vehicle_time(3_310) == pytest.approx(t + 1.0)
    assert c.observe(2_400, 2.4, "ATTITUDE") is Stamp.CURRENT
    assert c.now(2.4) >= t


def test_an_advancing_old_base_stamp_discards_the_candidate() -> None:
    c = VehicleClock()
    for i in range(20):
        c.observe(100_000 + 50 * i, 0.05 * i, "ATTITUDE")
    assert c.observe(2_000, 1.0, "ATTITUDE") is Stamp.PENDING
    assert c.observe(2_010, 1.01, "GLOBAL_POSITION_INT") is Stamp.PENDING
    assert c.observe(101_000, 1.02, "ATTITUDE") is Stamp.CURRENT  # the old base is alive
    assert not c.candidate_pending and c.candidates_discarded == 1
    # The candidate starts again from scratch: two more agreeing stamps are not enough.
    assert c.observe(2_300, 1.3, "ATTITUDE") is Stamp.PENDING
    assert c.observe(2_310, 1.31, "GLOBAL_POSITION_INT") is Stamp.PENDING
    assert c.reboots == 0


def test_candidate_stamps_that_disagree_with_each_other_never_confirm() -> None:
    c = VehicleClock()
    c.observe(100_000, 0.0, "ATTITUDE")
    for i, t_ms in enumerate([2_000, 30_000, 7_000, 50_000, 5_000, 3_000, 70_000]):
        source = ("ATTITUDE", "GLOBAL_POSITION_INT", "SYSTEM_TIME")[i % 3]
        assert c.observe(t_ms, 0.5 + 0.01 * i, source) is Stamp.PENDING
    assert c.reboots == 0 and c.now(0.6) == pytest.approx(100.6)


def test_a_real_reboot_is_reported_once_after_the_agreeing_messages() -> None:
    d = make_decoder()
    handed_out: list[float] = []
    before: list[Any] = []
    for k in range(600):  # 30 s at 20 Hz
        t_ms, mono = 30_000 + 50 * k, 0.05 * k
        before += d.handle(attitude(t_ms), mono)
        if k % 4 == 0:
            before += d.handle(gpi(t_ms), mono)
        handed_out.append(d.clock.now(mono))
    assert reboots(before) == []
    last_old_t = handed_out[-1]
    # 2 s of silence, then the new boot from 0 ms: ATTITUDE 20 Hz, GPI 5 Hz, SYSTEM_TIME 1 Hz.
    after: list[tuple[int, list[Any]]] = []
    n = 0
    for k in range(400):
        t_ms, mono = 50 * k, 32.0 + 0.05 * k
        msgs = [attitude(t_ms)]
        if k % 4 == 1:
            msgs.append(gpi(t_ms))
        if k % 20 == 2:
            msgs.append(system_time(t_ms))
        for msg in msgs:
            after.append((n, d.handle(msg, mono)))
            n += 1
        handed_out.append(d.clock.now(mono))
    at = [i for i, ev in after if reboots(ev)]
    assert len(at) == 1 and d.clock.reboots == 1
    # Confirmed on the first message that makes >= 3 stamps of >= 2 types over >= 0.2 s:
    # ATTITUDE 0-200 ms, GPI at 50 ms, SYSTEM_TIME at 100 ms: the ATTITUDE at 200 ms, message 6.
    assert at[0] == 6
    assert d.rejected["unconfirmed_time_base"] == at[0]
    assert all(samples(ev) == [] for i, ev in after if i < at[0])
    new_samples = [s for _, ev in after for s in samples(ev)]
    assert new_samples and all(s.t_s >= last_old_t for s in new_samples)
    assert np.all(np.diff([s.t_s for s in new_samples]) > 0)
    assert handed_out == sorted(handed_out)
    # Vehicle time ran on at the real rate through the silence and the confirmation.
    assert handed_out[-1] - last_old_t == pytest.approx((32.0 + 399 * 0.05) - 599 * 0.05, abs=0.1)


# -- rule 3: back-and-forth streams and forged stamps move no time --------------------------------
@pytest.mark.parametrize("other_base_ms", [5_000, 400_000])
def test_a_back_and_forth_stream_moves_no_time_and_raises_no_reboot(other_base_ms: int) -> None:
    d = make_decoder()
    events: list[Any] = []
    n_other = 0
    mono0 = 500.0
    t_start: float | None = None
    for k in range(1500):  # 30 s: each tick one message on each base, types rotating
        mono = mono0 + 0.02 * k
        make_old, make_new = [(attitude, gpi), (gpi, system_time), (system_time, attitude)][k % 3]
        events += d.handle(make_old(100_000 + 20 * k), mono)
        events += d.handle(make_new(other_base_ms + 20 * k), mono + 0.001)
        n_other += 1
        t = d.clock.now(mono + 0.001)
        t_start = t if t_start is None else t_start
        assert t - t_start <= (mono - mono0) + 1e-9
    assert reboots(events) == [] and d.clock.reboots == 0 and d.clock.forward_jumps == 0
    assert d.clock.now(mono0 + 30.0) == pytest.approx(130.0, abs=0.05)
    assert all(99.9 < s.t_s < 130.1 for s in samples(events))
    assert d.rejected["unconfirmed_time_base"] == n_other


def test_a_forged_future_stamp_does_not_move_time() -> None:
    d = make_decoder()
    for k in range(100):
        d.handle(attitude(10_000 + 50 * k), 0.05 * k)
    t_before = d.clock.now(4.96)
    assert d.handle(gpi(900_000_000), 4.96) == []  # 250 h ahead, one message
    assert d.clock.now(4.97) == pytest.approx(t_before + 0.01)
    assert d.rejected["unconfirmed_time_base"] == 1
    d.handle(attitude(15_000), 5.0)
    assert not d.clock.candidate_pending and d.clock.forward_jumps == 0
    assert d.clock.now(5.0) == pytest.approx(15.0)


def test_a_forward_jump_needs_the_same_agreement() -> None:
    c = VehicleClock()
    for k in range(100):
        c.observe(10_000 + 50 * k, 0.05 * k, "ATTITUDE")
    assert c.observe(1_000_000, 5.0, "ATTITUDE") is Stamp.PENDING
    assert c.observe(1_000_100, 5.1, "GLOBAL_POSITION_INT") is Stamp.PENDING
    assert c.now(5.1) == pytest.approx(15.1)
    assert c.observe(1_000_200, 5.2, "ATTITUDE") is Stamp.JUMP
    assert c.forward_jumps == 1 and c.reboots == 0
    # Absorbed like a reboot: time runs on from where it was, not 1000 s ahead (issue 11).
    assert c.now(5.2) == pytest.approx(15.2)
    assert c.vehicle_time(1_000_200) == pytest.approx(15.2)
    assert c.observe(1_000_300, 5.3, "ATTITUDE") is Stamp.CURRENT
    assert c.now(5.3) == pytest.approx(15.3)


@pytest.mark.parametrize("burst_every", [1, 40])
def test_a_100x_simulator_is_never_a_forward_jump(burst_every: int) -> None:
    """Stamps 100x faster than the monotonic clock, also arriving in bursts of 1 s of sim time
    (rate_max 200: twice the speed-up, as docs/config.md advises)."""
    c = VehicleClock(rate_max=200.0)
    for k in range(20_000):  # 500 s of sim time at 40 Hz, 5 s of monotonic time
        mono = 0.00025 * burst_every * (k // burst_every)
        source = "ATTITUDE" if k % 2 else "GLOBAL_POSITION_INT"
        assert c.observe(25 * k, mono, source) is Stamp.CURRENT
    assert c.rate == pytest.approx(100.0, rel=0.05)
    assert c.candidates_discarded == 0 and c.forward_jumps == 0 and c.over_rate_max == 0


# -- the stub's PX4 stream, stale ATTITUDE_TARGET included -----------------------------------------
def test_decoder_on_the_stub_px4_stream_sees_no_false_reboot() -> None:
    """150 s of the stub's PX4 stream (no sockets): ATTITUDE_TARGET stamped 0 before any
    setpoint, then frozen at the last SET_ATTITUDE_TARGET, as PX4 does; zero reboots."""
    from tests.sitl.conftest import MAV, Harness, hale_vehicle, scenario_dict

    h = Harness(scenario_dict(hale_vehicle("px4"), duration_s=200.0))
    f = h.sim.frame
    d = make_decoder(LocalFrame(f.lat_deg, f.lon_deg, f.alt_m))
    events: list[Any] = []
    rates_sp = MAV.MAVLink_set_attitude_target_message(0, 1, 1, 0x80, [1, 0, 0, 0], 0, 0, 0, 0)

    def fly(seconds: float, setpoint_every: int = 0) -> None:
        for i in range(round(seconds / h.sim.dt_s)):
            if setpoint_every and i % setpoint_every == 0:
                h.send(rates_sp)
            for t, msg in h.run(h.sim.dt_s):
                events.extend(d.handle(msg, 1000.0 + t))

    fly(20.0)
    fly(5.0, setpoint_every=5)
    fly(125.0)
    stamps = [(t, m.time_boot_ms) for t, m in h.received if m.get_type() == "ATTITUDE_TARGET"]
    assert len(stamps) == pytest.approx(10 * 150, abs=3)
    assert {ms for t, ms in stamps if t < 20.0} == {0}
    frozen = {ms for t, ms in stamps if t > 25.5}
    assert len(frozen) == 1 and 24_500 < frozen.pop() <= 25_000
    att_s = h.messages("ATTITUDE")[-1].time_boot_ms / 1000.0
    assert att_s > 149.0
    assert reboots(events) == [] and d.clock.reboots == 0 and d.clock.forward_jumps == 0
    assert "unconfirmed_time_base" not in d.rejected
    assert abs(d.clock.now(1000.0 + h.t_s) - att_s) < 0.1
    assert samples(events)[-1].t_s == pytest.approx(
        h.messages("GLOBAL_POSITION_INT")[-1].time_boot_ms / 1000.0
    )


# -- hostile stamps from the pinned ids: time bounded by the monotonic clock (issue 11) ----------
RATE_MAX = 20.0
SOURCES = ("ATTITUDE", "GLOBAL_POSITION_INT", "SYSTEM_TIME")
Event = tuple[float, int, str]  # (arrival mono s, time_boot_ms, message type)


def genuine(rng: np.random.Generator, rate: float, seconds: float, boot0_ms: int) -> list[Event]:
    """A live autopilot: 50 Hz state messages at ``rate`` x real time, up to 5 ms late."""
    return [
        (0.02 * k + rng.uniform(0.0, 0.005), boot0_ms + round(20_000 * rate * k) // 1000, s)
        for k in range(round(seconds * 50))
        for s in (SOURCES[k % 3],)
    ]


def bursts(rng: np.random.Generator, seconds: float, offset_ms: Any, n: int) -> list[Event]:
    """``n`` forged bursts: 3-5 agreeing stamps of 2-3 types spanning 0.2-0.4 s, all at once."""
    out: list[Event] = []
    for _ in range(n):
        mono = rng.uniform(0.5, seconds)
        base = int(offset_ms(rng, mono))
        for j in range(int(rng.integers(3, 6))):
            out.append((mono + 1e-6 * j, max(0, base + 100 * j), SOURCES[j % 3]))
    return out


def hostile(kind: str, rng: np.random.Generator, rate: float) -> list[Event]:
    """One hostile sequence of ``kind`` (mixed with a genuine stream where it says so)."""
    seconds = 30.0
    live = genuine(rng, rate, seconds, 100_000)
    hour_ms = 3_600_000
    if kind == "genuine":
        return live
    if kind == "forward_hours":
        forged = bursts(
            rng, seconds, lambda r, m: 100_000 + rate * m * 1e3 + r.uniform(1, 9) * hour_ms, 12
        )
        return sorted(live + forged)
    if kind == "backward":
        forged = bursts(rng, seconds, lambda r, m: r.uniform(0.0, 99_000.0), 12)
        return sorted(live + forged)
    if kind == "alternating":
        ahead = int(rng.uniform(5.0, 5000.0) * 1000) * int(rng.choice([-1, 1]))
        forged = [
            (m + 1e-4, max(0, ms + ahead), SOURCES[(i + 1) % 3])
            for i, (m, ms, _) in enumerate(live)
        ]
        return sorted(
            live + forged + bursts(rng, seconds, lambda r, m: 100_000 + ahead + rate * m * 1e3, 6)
        )
    if kind == "slack_steps":
        # Each stamp 1.9 s past the last, 100 per second: every step inside the old per-stamp
        # window (forward_slack_s 2 s), 190 s of stamps per second together. Alone, then mixed.
        steps = [
            (0.01 * k, 100_000 + 1900 * k, SOURCES[k % 3]) for k in range(round(seconds * 100))
        ]
        return steps if rng.integers(2) else sorted(live + [(m + 1e-4, b, s) for m, b, s in steps])
    if kind == "accelerating":
        # Alone on the link: stamps whose rate grows 1.9x per 3 s window (just under the rate
        # estimate's forward_rate_factor), as if the vehicle sped up without end.
        out, boot_ms, r = [], 100_000.0, rate
        for k in range(round(seconds * 50)):
            r = rate * 1.9 ** (0.02 * k / 3.0)
            boot_ms += 20.0 * r
            out.append((0.02 * k, int(boot_ms), SOURCES[k % 3]))
        return out
    if kind == "mixed":
        forged = []
        for _ in range(400):
            m = float(rng.uniform(0.0, seconds))
            move = int(rng.integers(4))
            true_ms = 100_000 + rate * m * 1e3
            ms = [
                true_ms + rng.uniform(1.0, 3.0) * 1e3,
                rng.uniform(0.0, 2e8),
                true_ms - rng.uniform(1.5, 90.0) * 1e3,
                true_ms + rng.uniform(-0.9, 1.9) * 1e3,
            ][move]
            forged.append((m, max(0, int(ms)), SOURCES[int(rng.integers(3))]))
        return sorted(live + forged + bursts(rng, seconds, lambda r, m: r.uniform(0, 2e8), 6))
    raise AssertionError(kind)


def fly_clock(events: list[Event]) -> tuple[VehicleClock, list[tuple[float, float]], list[float]]:
    """Feed ``events``; return the clock, every (mono, time) handed out, and the now() values."""
    c = VehicleClock(rate_max=RATE_MAX)
    handed: list[tuple[float, float]] = []
    nows: list[float] = []
    for mono, ms, source in events:
        if c.observe(ms, mono, source) is not Stamp.PENDING:
            handed.append((mono, c.vehicle_time(ms)))
        t = c.now(mono + 1e-4)
        handed.append((mono + 1e-4, t))
        nows.append(t)
    return c, handed, nows


def assert_time_bounded(handed: list[tuple[float, float]], slack_s: float) -> float:
    """x_j - x_i <= RATE_MAX (m_j - m_i) + slack for every i < j; returns the worst margin."""
    g_min, worst = math.inf, -math.inf
    for mono, t in handed:
        g = t - RATE_MAX * mono
        worst = max(worst, g - g_min)
        g_min = min(g_min, g)
    assert worst <= slack_s + 1e-9
    return worst


KINDS = ("forward_hours", "backward", "alternating", "slack_steps", "accelerating", "mixed")


@pytest.mark.parametrize("kind", ("genuine", *KINDS))
def test_no_stamp_sequence_moves_time_faster_than_rate_max_or_back(kind: str) -> None:
    """Seeded sweeps of hostile sequences: now() never decreases, and nothing handed out (now(),
    the accepted stamps' vehicle_time) runs ahead of RATE_MAX x monotonic elapsed + the slack."""
    for seed in range(6):
        rng = np.random.default_rng([11, seed, KINDS.index(kind) + 1 if kind in KINDS else 0])
        rate = float(rng.choice([1.0, 4.0, 8.0]))
        c, handed, nows = fly_clock(hostile(kind, rng, rate))
        assert nows == sorted(nows), (kind, seed)
        assert_time_bounded(handed, VehicleClock().burst_slack_s)
        assert c.rate <= RATE_MAX
        counted = c.reboots + c.forward_jumps + c.candidates_discarded + c.over_rate_max
        if kind == "genuine":
            # The control: nothing counted, time on the stamps (50 Hz, up to 5 ms late).
            assert counted == 0
            assert nows[-1] == pytest.approx(100.0 + rate * 30.0, abs=0.1 * rate + 0.05)
        else:
            assert counted > 0, (kind, seed)  # every attack leaves a counted reason


def test_forged_bursts_hours_ahead_are_absorbed_and_time_runs_on_at_the_real_rate() -> None:
    rng = np.random.default_rng(3)
    events = hostile("forward_hours", rng, 1.0)
    c, _, nows = fly_clock(events)
    assert c.forward_jumps > 0  # the bursts confirmed (3 agreeing stamps of 2 types)...
    assert c.reboots > 0  # ...and the live base came back as a "reboot", each time absorbed
    # 30 s of monotonic time moved the time handed out by 30 s, not by hours: each confirmed
    # burst adds at most its own spread (the stamps after the confirming one, <= 0.4 s).
    assert 29.9 <= nows[-1] - nows[0] <= 30.0 + 12 * 0.4


def test_stamps_stepping_within_the_slack_are_capped_and_counted() -> None:
    """Before rate_max, 1.9 s steps at 100 Hz ran time 190x real."""
    steps = [(0.01 * k, 100_000 + 1900 * k, SOURCES[k % 3]) for k in range(3000)]
    c, _, nows = fly_clock(steps)
    assert c.over_rate_max > 0
    assert nows[-1] - nows[0] <= RATE_MAX * 30.0 + c.burst_slack_s


def test_a_walked_up_rate_stays_below_rate_max() -> None:
    rng = np.random.default_rng(5)
    c, _, nows = fly_clock(hostile("accelerating", rng, 1.0))
    # The estimate follows the stamps up (6.6x after 20 s) until they outrun what the bound
    # lets it believe; from then on they are candidates (1.9 ** 10 = 613x by 30 s), counted.
    assert 3.0 < c.rate <= RATE_MAX
    assert c.over_rate_max + c.forward_jumps > 0 and c.candidates_discarded > 100
    assert nows[-1] - nows[0] <= RATE_MAX * 30.0 + c.burst_slack_s


def test_a_simulator_faster_than_rate_max_runs_at_rate_max_and_says_so() -> None:
    """Misconfigured (100x against rate_max 20): time is bounded, and the counters show it."""
    c = VehicleClock(rate_max=20.0)
    for k in range(4000):  # 100 s of sim time in 1 s
        c.observe(25 * k, 0.00025 * k, SOURCES[k % 2])
    assert c.rate <= 20.0
    assert c.over_rate_max > 0 and c.forward_jumps > 0
    assert c.now(1.0) <= 20.0 * 1.0 + c.burst_slack_s


@pytest.mark.parametrize(("rate", "stall_s"), [(1.0, 8.0), (8.0, 1.0)])
def test_a_stalled_reader_takes_its_queued_burst_without_a_candidate(
    rate: float, stall_s: float
) -> None:
    """A reader stalled ``stall_s`` gets rate x stall_s of stamps at once (8 s here): within the
    burst slack, so none is refused and no jump is declared."""
    c = VehicleClock(rate_max=RATE_MAX)
    k = 0
    for k in range(500):  # 10 s at 50 Hz
        assert c.observe(100_000 + round(20 * rate * k), 0.02 * k, SOURCES[k % 3]) is Stamp.CURRENT
        c.now(0.02 * k)
    mono = 0.02 * k + stall_s
    for j in range(1, round(stall_s * 50) + 1):  # everything queued in the stall, at once
        stamp = c.observe(100_000 + round(20 * rate * (k + j)), mono, SOURCES[j % 3])
        assert stamp is Stamp.CURRENT
    assert (c.over_rate_max, c.forward_jumps, c.candidates_discarded) == (0, 0, 0)
    assert c.now(mono) == pytest.approx(100.0 + 0.02 * rate * (k + round(stall_s * 50)))


def test_rate_max_below_one_is_refused() -> None:
    with pytest.raises(ValueError, match="rate_max"):
        VehicleClock(rate_max=0.5)
    with pytest.raises(ValueError, match="rate_max"):
        VehicleClock(rate_max=math.nan)


# -- the target link cannot move time: its samples are stamped at arrival ---------------------
def target_gpi(t_ms: int) -> Any:
    lat, lon, alt = FRAME.to_geodetic(np.array([300.0, -50.0, 2.0]))
    msg = mav2.MAVLink_global_position_int_message(
        t_ms, round(lat * 1e7), round(lon * 1e7), round(alt * 1e3), 2000, 500, 0, 0, 9000
    )
    return wire(msg, sysid=2, compid=1)


def follow_target(timestamp_ms: int) -> Any:
    lat, lon, alt = FRAME.to_geodetic(np.array([300.0, -50.0, 2.0]))
    msg = mav2.MAVLink_follow_target_message(
        timestamp_ms,
        3,
        round(lat * 1e7),
        round(lon * 1e7),
        alt,
        [5.0, 1.0, 0.0],
        [0.0] * 3,
        [1.0, 0.0, 0.0, 0.0],
        [0.0] * 3,
        [0.0] * 3,
        1234567890,
    )
    return wire(msg, sysid=2, compid=1)


@pytest.mark.parametrize("source", ["global_position_int", "follow_target"])
def test_target_messages_with_absurd_stamps_change_nothing_about_time(source: str) -> None:
    """Target fields hours ahead / back (time_boot_ms, FOLLOW_TARGET timestamp, custom_state):
    the clock is exactly the one of a decoder that never saw them, and each sample is stamped
    with the vehicle time of its arrival."""
    d, control = make_decoder(), make_decoder()
    d.target_source = control.target_source = source
    make = target_gpi if source == "global_position_int" else follow_target
    absurd = [0, 1, 3_600_000 * 9, 4_294_967_295, 100_000 - 3_600_000 * 0, 50]
    got: list[tuple[float, float]] = []
    for k in range(500):  # 10 s of vehicle stream at 50 Hz, target messages between
        mono = 0.02 * k
        for dec in (d, control):
            dec.handle(attitude(100_000 + 20 * k), mono)
        if k % 5 == 0:
            t_ms = absurd[(k // 5) % len(absurd)]
            for ev in d.handle(make(t_ms), mono + 0.005):
                assert isinstance(ev, TargetSample)
                got.append((ev.t_s, control.clock.now(mono + 0.005)))
        assert d.clock.now(mono + 0.01) == control.clock.now(mono + 0.01)
    assert len(got) == 100 and all(t == want for t, want in got)
    c = d.clock
    assert (c.reboots, c.forward_jumps, c.candidates_discarded, c.over_rate_max) == (0, 0, 0, 0)
    assert not c.candidate_pending and d.last_time_boot_ms == 100_000 + 20 * 499
    assert "unconfirmed_time_base" not in d.rejected
