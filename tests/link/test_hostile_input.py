"""Spoofing on the receive path (issue 11): nothing a second sender says changes a belief.

Without MAVLink 2 signing a (sysid, compid) is a claim. Each test flies a genuine stream (the
pinned autopilot 1/1, the target 2/x) through two decoders, one of them also fed a spoofer's
messages, and asserts that both decoders end up believing exactly the same things (every decoded
sample, mode and engagement status, event, clock reading, home, pin, last stamp), and that each
spoofed message was counted by type in ``decoder.rejected``.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from collections.abc import Iterable
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.core_types import AutopilotStatus, VehicleSample
from companion.geometry.geodesy import LocalFrame
from companion.link.decode import BELIEF_TYPES, LinkDecoder, LinkEvent
from companion.link.identity import AutopilotPin, TargetFilter
from companion.link.modes import ARDUPLANE_NUMBERS, px4_custom_mode

from .helpers import wire

FRAME = LocalFrame(46.5, 6.6, 500.0)
GUIDED = ARDUPLANE_NUMBERS["GUIDED"]
AUTOPILOT = (1, 1)
TARGET_SYSID = 2
Timed = tuple[float, Any, bool]  # (arrival mono s, parsed message, arrived on the target link)


def make_decoder(
    *,
    sysid: int | None = 1,
    target_compid: int | None = None,
    source: str = "global_position_int",
    profile: str = "ardupilot",
) -> LinkDecoder:
    return LinkDecoder(
        profile=profile,
        style="rates",
        pin=AutopilotPin(sysid, 1, exclude_sysids=frozenset({TARGET_SYSID})),
        target=TargetFilter(TARGET_SYSID, target_compid),
        target_source=source,
        frame=FRAME,
        default_airspeed_m_s=20.0,
    )


# -- messages ----------------------------------------------------------------------------------
def _lat_lon_alt(pos_enu: Iterable[float]) -> tuple[int, int, int]:
    lat, lon, alt = FRAME.to_geodetic(np.array(list(pos_enu), dtype=float))
    return round(lat * 1e7), round(lon * 1e7), round(alt * 1e3)


def heartbeat(custom_mode: int, armed: bool, mav_type: int = 1, autopilot: int = 3) -> Any:
    base = (128 | 1) if armed else 1
    return mav2.MAVLink_heartbeat_message(mav_type, autopilot, base, custom_mode, 4, 3)


def gpi(t_ms: int, pos_enu: Iterable[float], vel_ned: Iterable[float] = (0.0, 20.0, 0.0)) -> Any:
    lat, lon, alt = _lat_lon_alt(pos_enu)
    vn, ve, vd = (round(v * 100) for v in vel_ned)
    return mav2.MAVLink_global_position_int_message(t_ms, lat, lon, alt, 0, vn, ve, vd, 9000)


def attitude(t_ms: int, roll: float, yaw: float) -> Any:
    return mav2.MAVLink_attitude_message(t_ms, roll, 0.0, yaw, 0.0, 0.0, 0.0)


def vfr_hud(airspeed: float) -> Any:
    return mav2.MAVLink_vfr_hud_message(airspeed, airspeed, 90, 50, 100.0, 0.0)


def home(pos_enu: Iterable[float]) -> Any:
    lat, lon, alt = _lat_lon_alt(pos_enu)
    return mav2.MAVLink_home_position_message(lat, lon, alt, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)


def system_time(t_ms: int) -> Any:
    return mav2.MAVLink_system_time_message(1_767_225_600_000_000 + t_ms * 1000, t_ms)


def follow_target(timestamp_ms: int, pos_enu: Iterable[float]) -> Any:
    lat, lon, _ = _lat_lon_alt(pos_enu)
    alt = float(list(pos_enu)[2]) + 500.0
    return mav2.MAVLink_follow_target_message(
        timestamp_ms, 3, lat, lon, alt, [4.0, 1.0, 0.0], [0.0] * 3, [1, 0, 0, 0],
        [0.0] * 3, [0.0] * 3, 0,
    )  # fmt: skip


def genuine(seconds: float, source: str, target_compid: int = 1) -> list[Timed]:
    """The pinned autopilot (1/1) in GUIDED, armed, flying east at 20 m/s, and the target."""
    out: list[Timed] = [(0.0, wire(home((0.0, 0.0, 0.0)), *AUTOPILOT), False)]
    for k in range(round(seconds * 50)):  # 50 Hz ticks
        mono, t_ms = 0.02 * k + 0.001, 200_000 + 20 * k
        east = 20.0 * 0.02 * k
        msgs = [attitude(t_ms, 0.1, math.pi / 2)]
        if k % 5 == 0:
            msgs.append(gpi(t_ms, (east, 0.0, 100.0)))
        if k % 10 == 0:
            msgs.append(vfr_hud(21.0))
        if k % 50 == 0:
            msgs += [heartbeat(GUIDED, True), system_time(t_ms)]
        out += [(mono + 1e-5 * i, wire(m, *AUTOPILOT), False) for i, m in enumerate(msgs)]
        if k % 10 == 5:
            pos = (300.0 + 4.0 * 0.02 * k, 50.0, 0.0)
            tmsg = gpi(9, pos) if source == "global_position_int" else follow_target(9, pos)
            out.append((mono + 0.005, wire(tmsg, TARGET_SYSID, target_compid), False))
    return out


def spoof(ids: tuple[int, int], seconds: float, *, on_target_link: bool = False) -> list[Timed]:
    """Everything a second sender could say, from ``ids``: a vehicle 1 km off in LOITER and
    disarmed, hours-ahead and back stamps, another home, airspeed, and a target elsewhere."""
    out: list[Timed] = []
    rng = np.random.default_rng(list(ids))
    for k in range(round(seconds * 20)):  # 20 Hz, between the genuine ticks
        mono = 0.05 * k + 0.0123
        t_ms = int(rng.choice([0, 5_000, 200_000 + 50 * k + 900, 3_600_000 * 7]))
        far = (1000.0 + k, -800.0, 30.0)
        msgs = [
            gpi(t_ms, far, (5.0, -5.0, 1.0)),
            attitude(t_ms, -0.7, 0.0),
            heartbeat(ARDUPLANE_NUMBERS["LOITER"], k % 2 == 0),
            heartbeat(px4_custom_mode(4, 3), False),
            vfr_hud(5.0),
            home((5000.0, 5000.0, 10.0)),
            system_time(t_ms),
            follow_target(t_ms, far),
        ]
        out += [(mono + 1e-5 * i, wire(m, *ids), on_target_link) for i, m in enumerate(msgs)]
    return out


# -- comparing beliefs -------------------------------------------------------------------------
def norm(value: Any) -> Any:
    """A comparable form of a decoded value (dataclasses and arrays included)."""
    if isinstance(value, np.ndarray):
        return ("array", value.shape, tuple(value.ravel().tolist()))
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = dataclasses.fields(value)
        return (type(value).__name__, *((f.name, norm(getattr(value, f.name))) for f in fields))
    if isinstance(value, tuple | list):
        return tuple(norm(v) for v in value)
    return value


def fly(decoder: LinkDecoder, live: list[Timed], forged: Iterable[Timed] = ()) -> list[Any]:
    """Feed both streams in arrival order; return what the decoder believed after each live
    message (its outputs and its clock reading), for comparison."""
    record = {id(m) for _, m, _ in live}
    seen: list[Any] = []
    for mono, msg, on_target_link in sorted([*live, *forged], key=lambda e: e[0]):
        out = decoder.handle(msg, mono, from_target_link=on_target_link)
        if id(msg) in record:
            clock = decoder.clock.now(mono) if decoder.clock.started else None
            seen.append((mono, norm(out), clock))
    return seen


def beliefs(d: LinkDecoder) -> Any:
    return (
        d.pin.pinned,
        d.home,
        norm(d.last_vehicle),
        d.last_time_boot_ms,
        d.clock.reboots,
        d.clock.forward_jumps,
        d.clock.candidate_pending,
    )


def expected_counts(stream: list[Timed], prefix: str) -> Counter[str]:
    return Counter(
        prefix + m.get_type().lower() for _, m, _ in stream if m.get_type() in BELIEF_TYPES
    )


def foreign_counts(d: LinkDecoder) -> Counter[str]:
    return Counter({k: v for k, v in d.rejected.items() if k.startswith("foreign_")})


SPOOFERS = {
    "autopilot_other_compid": (1, 50),
    "autopilot_other_sysid": (7, 1),
    "target_other_sysid": (3, 1),
    "target_sysid_other_compid": (TARGET_SYSID, 9),
    "gcs_ids": (255, 190),
}


@pytest.mark.parametrize("source", ["global_position_int", "follow_target"])
@pytest.mark.parametrize("who", list(SPOOFERS))
def test_a_second_sender_changes_no_belief_and_is_counted(who: str, source: str) -> None:
    target_compid = 1  # configured: the target's other components are not the target
    live = genuine(6.0, source, target_compid)
    forged = spoof(SPOOFERS[who], 6.0)
    clean, attacked = (make_decoder(target_compid=target_compid, source=source) for _ in "ab")
    want = fly(clean, live)
    got = fly(attacked, live, forged)
    assert got == want
    assert beliefs(attacked) == beliefs(clean)
    assert foreign_counts(clean) == Counter()
    assert foreign_counts(attacked) == expected_counts(forged, "foreign_")
    # The genuine stream was believed: GUIDED, armed, engaged; the vehicle flying east.
    statuses = [e for _, out, _ in want for e in out if e[0] == "AutopilotStatus"]
    assert statuses and all(
        dict(s[1:])["mode"] == "GUIDED" and dict(s[1:])["armed"] for s in statuses
    )
    assert clean.last_vehicle is not None and clean.last_vehicle.pos_enu_m[0] > 100.0
    assert clean.home is not None


@pytest.mark.parametrize("who", ["autopilot", "autopilot_other_compid", "target_other_compid"])
def test_the_target_link_only_moves_the_target(who: str) -> None:
    """On the separate target link even the pinned autopilot's ids are a claim: counted."""
    ids = {"autopilot": AUTOPILOT, "autopilot_other_compid": (1, 50),
           "target_other_compid": (TARGET_SYSID, 9)}[who]  # fmt: skip
    live = genuine(4.0, "global_position_int")
    forged = spoof(ids, 4.0, on_target_link=True)
    clean, attacked = make_decoder(target_compid=1), make_decoder(target_compid=1)
    assert fly(attacked, live, forged) == fly(clean, live)
    assert beliefs(attacked) == beliefs(clean)
    assert foreign_counts(attacked) == expected_counts(forged, "foreign_target_link_")


def test_fake_mode_heartbeats_never_disengage_or_arm() -> None:
    """HEARTBEATs claiming LOITER / HOLD / disarmed from 8 other ids, 50 per genuine one."""
    d = make_decoder(profile="px4")
    offboard = px4_custom_mode(6)
    d.handle(wire(gpi(1000, (0.0, 0.0, 100.0))), 0.0)
    statuses: list[AutopilotStatus] = []
    n_fake = 0
    for k in range(500):
        mono = 0.02 * k
        if k % 50 == 0:
            statuses += _statuses(d.handle(wire(heartbeat(offboard, True)), mono))
        sysid, compid = [(1, 2), (1, 50), (1, 191), (2, 1), (3, 1), (7, 1), (255, 190), (1, 0)][
            k % 8
        ]
        fake = heartbeat([px4_custom_mode(4, 3), px4_custom_mode(2)][k % 2], k % 3 == 0)
        statuses += _statuses(d.handle(wire(fake, sysid, compid), mono + 0.001))
        n_fake += 1
    assert len(statuses) == 10
    assert all(s.armed and s.mode == "OFFBOARD" and s.in_engage_mode for s in statuses)
    assert d.rejected["foreign_heartbeat"] == n_fake


def _statuses(events: list[Any]) -> list[AutopilotStatus]:
    return [e for e in events if isinstance(e, AutopilotStatus)]


# -- latching (autopilot_sysid null) under a heartbeat storm ------------------------------------
@pytest.mark.parametrize("spoofer", [(1, 50), (9, 1)])
@pytest.mark.parametrize("genuine_phase_s", [0.05, 0.5, 0.99])
def test_a_heartbeat_storm_before_latching_is_refused_not_latched(
    spoofer: tuple[int, int], genuine_phase_s: float
) -> None:
    """A spoofer storms 100 Hz heartbeats from the start; the real autopilot's 1 Hz heartbeat
    comes up to a second later. Before the span rule the storm latched in 10 ms, before the
    autopilot was heard. Now: ambiguous while both are heard, nothing believed; the autopilot
    latches once the storm has been quiet for the window."""
    d = make_decoder(sysid=None)
    stream: list[tuple[float, Any]] = []
    for k in range(1000):  # 10 s of storm
        stream.append((0.01 * k, wire(heartbeat(GUIDED, True), *spoofer)))
        stream.append((0.01 * k + 0.002, wire(gpi(1000 + 10 * k, (900.0, 0.0, 50.0)), *spoofer)))
    for k in range(16):
        mono = genuine_phase_s + k
        stream.append((mono, wire(heartbeat(GUIDED, True), *AUTOPILOT)))
        stream.append((mono + 0.003, wire(gpi(50_000 + 1000 * k, (0.0, 0.0, 100.0)), *AUTOPILOT)))
    events: list[Any] = []
    latched_at = None
    for mono, msg in sorted(stream, key=lambda e: e[0]):
        out = d.handle(msg, mono)
        events += out
        if latched_at is None and d.pin.pinned is not None:
            latched_at = mono
        if mono < 10.0:
            assert d.pin.pinned is None, (mono, d.pin.pinned)
    assert d.pin.ambiguous is False and d.pin.pinned == AUTOPILOT
    assert latched_at is not None and 10.0 < latched_at <= 10.0 + d.pin.window_s + 1.0
    assert d.rejected["latch_ambiguous_heartbeat"] > 900
    # Before the latch nothing was believed, and no sample ever came from the spoofer.
    kinds = [type(e).__name__ if not isinstance(e, LinkEvent) else e.kind for e in events]
    assert kinds.index("latched") < min(
        (i for i, k in enumerate(kinds) if k in ("VehicleSample", "AutopilotStatus")),
        default=len(kinds),
    )
    assert all(
        e.pos_enu_m[0] < 1.0 for e in events if isinstance(e, VehicleSample)
    )  # the autopilot's, not the spoofer's 900 m east


def test_the_storm_was_refused_because_both_were_heard() -> None:
    """The same storm while the real autopilot is heard: ambiguous throughout."""
    d = make_decoder(sysid=None)
    ambiguous_after_first_genuine: list[bool] = []
    heard = False
    for k in range(500):
        mono = 0.01 * k
        d.handle(wire(heartbeat(GUIDED, True), 9, 1), mono)
        if k % 100 == 30:
            d.handle(wire(heartbeat(GUIDED, True), *AUTOPILOT), mono + 0.001)
            heard = True
        if heard:
            ambiguous_after_first_genuine.append(d.pin.ambiguous)
    assert d.pin.pinned is None
    assert all(ambiguous_after_first_genuine)
