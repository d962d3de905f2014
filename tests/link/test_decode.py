"""Decoding: units to SI, NED to ENU, pinning, target ids, rejection of poisonous input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.core_types import AttitudeTargetEcho, AutopilotStatus, TargetSample, VehicleSample
from companion.geometry import frames as F
from companion.geometry.geodesy import LocalFrame
from companion.link.clock import VehicleClock
from companion.link.decode import LinkDecoder, LinkEvent, Refusal
from companion.link.identity import AutopilotPin, TargetFilter
from companion.link.modes import ARDUPLANE_NUMBERS, mode_name, px4_custom_mode

from .helpers import heartbeat, wire

FRAME = LocalFrame(46.5, 6.6, 500.0)


def make_decoder(
    profile: str = "ardupilot",
    sysid: int | None = 1,
    source: str = "global_position_int",
    style: str = "rates",
) -> LinkDecoder:
    return LinkDecoder(
        profile=profile,
        style=style,
        pin=AutopilotPin(sysid, 1, exclude_sysids=frozenset({2})),
        target=TargetFilter(2, None),
        target_source=source,
        frame=FRAME,
        default_airspeed_m_s=20.0,
    )


def gpi(
    pos_enu: tuple[float, float, float], vel_ned: tuple[float, float, float], t_ms: int
) -> object:
    lat, lon, alt = FRAME.to_geodetic(np.array(pos_enu))
    return mav2.MAVLink_global_position_int_message(
        t_ms,
        round(lat * 1e7),
        round(lon * 1e7),
        round(alt * 1e3),
        round((alt - 500.0) * 1e3),
        round(vel_ned[0] * 100),
        round(vel_ned[1] * 100),
        round(vel_ned[2] * 100),
        9000,
    )


def test_modes_per_profile() -> None:
    assert mode_name("ardupilot", 15) == "GUIDED"
    assert mode_name("ardupilot", 12) == "LOITER"
    assert mode_name("ardupilot", 11) == "RTL"
    assert ARDUPLANE_NUMBERS["CIRCLE"] == 1 and ARDUPLANE_NUMBERS["AUTO"] == 10
    assert mode_name("px4", px4_custom_mode(6)) == "OFFBOARD"
    assert mode_name("px4", px4_custom_mode(4, 3)) == "HOLD"
    assert mode_name("px4", px4_custom_mode(4, 5)) == "RTL"
    assert mode_name("px4", px4_custom_mode(4, 4)) == "MISSION"
    # bits 16-23 main, 24-31 sub: OFFBOARD is 6 << 16
    assert px4_custom_mode(6) == 6 << 16 and px4_custom_mode(4, 3) == (4 << 16) | (3 << 24)
    with pytest.raises(ValueError, match="profile"):
        mode_name("inav", 0)


def test_vehicle_position_units_and_frames() -> None:
    d = make_decoder()
    d.handle(wire(mav2.MAVLink_vfr_hud_message(21.5, 20.0, 90, 50, 0.0, 0.0)), 0.0)
    # ATTITUDE yaw 0 (north) -> heading pi/2
    d.handle(wire(mav2.MAVLink_attitude_message(1000, 0.2, 0.0, 0.0, 0, 0, 0)), 0.0)
    out = d.handle(wire(gpi((1234.5, -678.9, 120.0), (20.0, -3.0, 1.5), 1000)), 0.0)
    (s,) = out
    assert isinstance(s, VehicleSample)
    assert np.allclose(s.pos_enu_m, [1234.5, -678.9, 120.0], atol=0.02)  # degE7 ~ 1.1 cm
    assert np.allclose(s.vel_enu_m_s, [-3.0, 20.0, -1.5])
    assert s.heading_rad == pytest.approx(math.pi / 2)
    assert s.airspeed_m_s == pytest.approx(21.5)
    assert s.t_s == pytest.approx(1.0)
    assert s.body_to_enu is not None and s.body_to_enu[2, 1] == pytest.approx(math.sin(0.2))


@pytest.mark.parametrize("quaternion", [False, True])
@pytest.mark.parametrize("gpi_ms", [1100, 1000, 930])
def test_heading_is_carried_to_the_positions_instant(quaternion: bool, gpi_ms: int) -> None:
    # ATTITUDE and GLOBAL_POSITION_INT are separate streams: an attitude 100 ms older than the
    # position turned the stub's turning centre 2 m (CI, 2026-12-25). Banked right, turning
    # right (FRD yaw rate > 0): the heading (CCW) falls at (q sin phi + r cos phi) / cos theta.
    roll, pitch, yaw, q, r = 0.4, 0.05, 0.3, 0.02, 0.25
    d = make_decoder()
    if quaternion:
        att = mav2.MAVLink_attitude_quaternion_message(
            1000, *F.euler_ned_to_quat(roll, pitch, yaw), 0.0, q, r, [0.0] * 4
        )
    else:
        att = mav2.MAVLink_attitude_message(1000, roll, pitch, yaw, 0.0, q, r)
    d.handle(wire(att), 0.0)
    (s,) = d.handle(wire(gpi((0, 0, 100), (20, 0, 0), gpi_ms)), 0.0)
    assert isinstance(s, VehicleSample) and s.body_to_enu is not None
    rate = -(q * math.sin(roll) + r * math.cos(roll)) / math.cos(pitch)
    want = math.pi / 2 - yaw + rate * (gpi_ms - 1000) * 1e-3
    assert s.heading_rad == pytest.approx(want, abs=1e-6)
    # the attitude turns with it, about the vertical: its nose keeps the heading, its bank
    nose = s.body_to_enu[:, 0]
    assert math.atan2(nose[1], nose[0]) == pytest.approx(want, abs=1e-6)
    assert s.body_to_enu[2, 1] == pytest.approx(math.sin(roll) * math.cos(pitch), abs=1e-6)


def test_attitude_target_echo_says_whether_the_autopilots_q_is_finite() -> None:
    def att_target(q: list[float], t_ms: int = 5000) -> object:
        return mav2.MAVLink_attitude_target_message(t_ms, 0, q, 0.0, 0.0, 0.0, 0.5)

    d = make_decoder(profile="px4", style="path")
    assert d.handle(wire(att_target([1.0, 0.0, 0.0, 0.0])), 0.0) == []  # no vehicle time yet
    assert d.rejected["attitude_target_before_vehicle_time"] == 1
    d.handle(wire(gpi((0, 0, 100), (0, 20, 0), 1000)), 0.0)
    # the arrival in vehicle time, and the stamp (PX4's: the setpoint's, maybe frozen)
    (e,) = d.handle(wire(att_target([1.0, 0.0, 0.0, 0.0], t_ms=200)), 0.5)
    assert e == AttitudeTargetEcho(1.5, True, 0.2)
    assert d.clock.now(0.5) == 1.5  # the stamp did not move the clock
    (e,) = d.handle(wire(att_target([math.nan] * 4)), 0.6)
    assert isinstance(e, AttitudeTargetEcho) and not e.q_finite
    assert d.handle(wire(att_target([math.nan] * 4), sysid=9), 0.7) == []  # not the autopilot's
    assert d.rejected["foreign_attitude_target"] == 1


def test_attitude_with_nonfinite_rates_rejected_and_counted() -> None:
    d = make_decoder()
    d.handle(wire(mav2.MAVLink_attitude_message(1000, 0.2, 0.0, 0.0, 0.0, 0.0, math.nan)), 0.0)
    bad_q = mav2.MAVLink_attitude_quaternion_message(
        1000, 1.0, 0.0, 0.0, 0.0, 0.0, math.inf, 0.0, [0.0] * 4
    )
    d.handle(wire(bad_q), 0.0)
    assert d.rejected["nonfinite_attitude"] == 1
    assert d.rejected["nonfinite_attitude_quaternion"] == 1
    (s,) = d.handle(wire(gpi((0, 0, 100), (0, 20, 0), 1000)), 0.0)
    assert isinstance(s, VehicleSample) and s.body_to_enu is None  # GPI's hdg, east
    assert s.heading_rad == pytest.approx(0.0, abs=1e-12)


def test_heading_falls_back_to_gpi_hdg_without_attitude() -> None:
    d = make_decoder()
    (s,) = d.handle(wire(gpi((0, 0, 100), (0, 20, 0), 5000)), 0.0)
    # hdg 9000 cdeg = east = heading 0
    assert isinstance(s, VehicleSample)
    assert s.heading_rad == pytest.approx(0.0, abs=1e-12)
    assert s.body_to_enu is None
    assert s.airspeed_m_s == 20.0  # configured default until VFR_HUD arrives


def test_lat_lon_zero_and_nonfinite_rejected_and_counted() -> None:
    d = make_decoder()
    bad = mav2.MAVLink_global_position_int_message(1000, 0, 0, 100000, 0, 0, 0, 0, 0)
    assert d.handle(wire(bad), 0.0) == []
    assert d.rejected["vehicle_lat_lon_zero"] == 1
    assert d.handle(wire(mav2.MAVLink_vfr_hud_message(math.nan, 0, 0, 0, 0, 0)), 0.0) == []
    assert d.rejected["nonfinite_vfr_hud"] == 1
    assert d.handle(wire(mav2.MAVLink_vfr_hud_message(3.4e38, 0, 0, 0, 0, 0)), 0.0) == []
    assert d.rejected["implausible_vfr_hud"] == 1
    d.handle(wire(gpi((0, 0, 100), (0, 0, 0), 1000)), 0.0)
    (s,) = d.handle(wire(gpi((0, 0, 100), (0, 0, 0), 1100)), 0.0)
    assert isinstance(s, VehicleSample) and s.airspeed_m_s == 20.0  # the default, not 3.4e38
    ft = mav2.MAVLink_follow_target_message(
        0, 3, 465000000, 66000000, math.nan, [0, 0, 0], [0, 0, 0], [1, 0, 0, 0], [0] * 3, [0] * 3, 0
    )
    dft = make_decoder(source="follow_target")
    dft.handle(wire(gpi((0, 0, 100), (0, 0, 0), 1000)), 0.0)
    assert dft.handle(wire(ft, sysid=2), 0.0) == []
    assert dft.rejected["target_nonfinite"] == 1


def test_only_pinned_autopilot_moves_vehicle() -> None:
    d = make_decoder(sysid=1)
    assert d.handle(wire(gpi((10, 10, 100), (0, 0, 0), 1000), sysid=7), 0.0) == []
    assert d.handle(wire(gpi((10, 10, 100), (0, 0, 0), 1000), sysid=1, compid=50), 0.0) == []
    assert d.rejected["foreign_global_position_int"] == 2
    assert d.last_vehicle is None
    assert len(d.handle(wire(gpi((10, 10, 100), (0, 0, 0), 1000)), 0.0)) == 1


def test_target_ids_filtered_and_arrival_in_vehicle_time() -> None:
    d = make_decoder()
    d.handle(wire(gpi((0, 0, 100), (0, 0, 0), 50_000)), 10.0)
    assert d.handle(wire(gpi((300, 40, 0), (1, 2, 0), 999), sysid=3), 10.5) == []
    (t,) = d.handle(wire(gpi((300, 40, 0), (1, 2, 0), 999), sysid=2, compid=9), 10.5)
    assert isinstance(t, TargetSample)
    assert np.allclose(t.pos_enu_m, [300, 40, 0], atol=0.02)
    assert np.allclose(t.vel_enu_m_s, [2, 1, 0])
    # The target's own stamp (999 ms) is ignored: arrival 0.5 s after the vehicle's 50 s.
    assert t.t_s == pytest.approx(50.5)


def test_follow_target_capabilities() -> None:
    d = make_decoder(source="follow_target")
    d.handle(wire(gpi((0, 0, 100), (0, 0, 0), 1000)), 0.0)
    lat, lon, alt = FRAME.to_geodetic(np.array([50.0, 60.0, 0.0]))

    def ft(caps: int) -> object:
        return mav2.MAVLink_follow_target_message(
            0,
            caps,
            round(lat * 1e7),
            round(lon * 1e7),
            alt,
            [3.0, 4.0, 0.0],
            [0, 0, 0],
            [1, 0, 0, 0],
            [0] * 3,
            [0] * 3,
            0,
        )

    assert d.handle(wire(ft(2), sysid=2), 0.0) == []  # velocity only: no position
    assert d.rejected["follow_target_no_position"] == 1
    (pos_only,) = d.handle(wire(ft(1), sysid=2), 0.0)
    assert isinstance(pos_only, TargetSample) and pos_only.vel_enu_m_s is None
    (both,) = d.handle(wire(ft(3), sysid=2), 0.0)
    assert isinstance(both, TargetSample)
    assert np.allclose(both.vel_enu_m_s, [4.0, 3.0, 0.0])
    assert np.allclose(both.pos_enu_m, [50, 60, 0], atol=0.02)
    # GLOBAL_POSITION_INT from the target is not the configured source here.
    assert d.handle(wire(gpi((1, 1, 0), (0, 0, 0), 5), sysid=2), 0.0) == []


def test_heartbeat_status_per_profile() -> None:
    d = make_decoder(profile="px4")
    assert [type(e) for e in d.handle(wire(heartbeat(px4_custom_mode(6))), 0.0)] == [LinkEvent]
    d.handle(wire(gpi((0, 0, 100), (0, 0, 0), 1000)), 0.0)
    events = d.handle(wire(heartbeat(px4_custom_mode(6), armed=True)), 0.1)
    st = next(e for e in events if isinstance(e, AutopilotStatus))
    assert st.armed and st.mode == "OFFBOARD" and st.in_engage_mode
    events = d.handle(wire(heartbeat(px4_custom_mode(4, 3), armed=False)), 0.2)
    st = next(e for e in events if isinstance(e, AutopilotStatus))
    assert not st.armed and st.mode == "HOLD" and not st.in_engage_mode
    # A GCS heartbeat from another id says nothing about the vehicle.
    assert d.handle(wire(heartbeat(0, autopilot=8), sysid=255), 0.3) == []


def test_px4_autopilot_loiter_engages_in_hold() -> None:
    d = make_decoder(profile="px4", style="autopilot-loiter")
    d.handle(wire(gpi((0, 0, 100), (0, 0, 0), 1000)), 0.0)
    events = d.handle(wire(heartbeat(px4_custom_mode(4, 3))), 0.1)
    st = next(e for e in events if isinstance(e, AutopilotStatus))
    assert st.in_engage_mode and st.mode == "HOLD"


def test_latching_needs_exactly_one_autopilot() -> None:
    d = make_decoder(sysid=None)
    hb = heartbeat(ARDUPLANE_NUMBERS["GUIDED"])
    assert d.handle(wire(hb, sysid=5), 0.0) == []
    assert d.handle(wire(hb, sysid=6), 0.1) == []  # a second autopilot: refuse to guess
    assert d.handle(wire(hb, sysid=5), 1.0) == []
    assert d.pin.pinned is None and d.pin.ambiguous
    # the target's own heartbeat (sysid 2) never latches; after sysid 6 goes quiet 5 latches
    assert d.handle(wire(hb, sysid=2), 3.5) == []
    events = d.handle(wire(hb, sysid=5), 4.0)
    assert LinkEvent("latched", 5, 1) in events
    assert d.pin.pinned == (5, 1)
    assert d.handle(wire(hb, sysid=6), 4.1) == []


def test_clock_follows_a_faster_than_real_time_vehicle() -> None:
    c = VehicleClock()
    for i in range(400):  # vehicle runs 5x: 0.1 s of vehicle time every 0.02 s
        c.observe(100 * i, 0.02 * i)
    assert c.rate == pytest.approx(5.0, rel=0.02)
    t0 = c.now(399 * 0.02)
    assert c.now(399 * 0.02 + 0.01) - t0 == pytest.approx(0.05, rel=0.05)
    assert c.mono_at(t0 + 0.05) == pytest.approx(399 * 0.02 + 0.01, abs=1e-3)


def test_latching_needs_heartbeats_spanning_the_min_span() -> None:
    """A lone sender latches only once its heartbeats span min_span_s (a 1 Hz autopilot: on its
    second or third), so a storm cannot latch before another autopilot's 1 Hz one is heard."""
    pin = AutopilotPin(None, 1)
    assert pin.min_span_s == pytest.approx(1.1)
    for k in range(110):  # 100 Hz for 1.09 s: not yet
        assert not pin.offer_heartbeat(9, 1, 3, 1, 0.01 * k * 0.99)
    assert pin.pinned is None
    assert pin.offer_heartbeat(9, 1, 3, 1, 1.1)
    assert pin.pinned == (9, 1)
    slow = AutopilotPin(None, 1)
    assert not slow.offer_heartbeat(1, 1, 3, 1, 0.0)
    assert not slow.offer_heartbeat(1, 1, 3, 1, 1.0)
    assert slow.offer_heartbeat(1, 1, 3, 1, 2.0)


def test_duplicated_and_reordered_target_packets_are_refused_by_their_own_stamps() -> None:
    """Stamped on arrival, a duplicate or a late packet would be a fresh sample: the target's
    own stamp tells them (counted); a restarted target clock or a 0 stamp is never refused."""
    d = make_decoder()
    d.handle(wire(gpi((0, 0, 100), (0, 0, 0), 50_000)), 10.0)

    def target(e_m: float, stamp_ms: int, mono_s: float) -> list[object]:
        return d.handle(wire(gpi((e_m, 0, 0), (0, 0, 0), stamp_ms), sysid=2), mono_s)

    assert len(target(10.0, 5_000, 10.1)) == 1
    assert target(10.0, 5_000, 10.15) == []  # the same packet again
    assert len(target(11.0, 5_200, 10.3)) == 1
    assert target(10.5, 5_100, 10.35) == []  # overtaken by the 5.2 s one
    assert d.rejected["target_duplicate"] == 1 and d.rejected["target_reordered"] == 1
    assert len(target(12.0, 5_200, 10.4)) == 1  # a frozen stamp with a new position: taken
    assert len(target(0.0, 300, 10.5)) == 1  # 4.9 s behind: the target restarted its clock
    assert len(target(1.0, 400, 10.6)) == 1
    assert len(target(1.0, 0, 10.7)) == 1 and len(target(1.0, 0, 10.8)) == 1  # no clock: 0
    # a forged stamp hours ahead does not lock the genuine stream out
    assert len(target(2.0, 3_600_000, 10.9)) == 1
    assert len(target(3.0, 800, 11.0)) == 1
    assert d.rejected["target_duplicate"] == 1 and d.rejected["target_reordered"] == 1


def test_a_refused_command_of_the_pinned_autopilot_is_reported_and_nothing_else() -> None:
    d = make_decoder(sysid=1)
    denied = mav2.MAVLink_command_ack_message(511, 2, 0, 0, 1, 191)
    (ev,) = d.handle(wire(denied), 0.0)
    assert ev == LinkEvent("refused", 1, 1, Refusal(511, 2, 1, 191))
    assert (ev.detail.command_name, ev.detail.result_name) == (
        "MAV_CMD_SET_MESSAGE_INTERVAL",
        "MAV_RESULT_DENIED",
    )
    for result in (0, 5):  # ACCEPTED, IN_PROGRESS
        assert (
            d.handle(wire(mav2.MAVLink_command_ack_message(511, result, 0, 0, 1, 191)), 0.0) == []
        )
    assert d.handle(wire(denied, sysid=7), 0.0) == []  # another system's refusal is not ours
    assert d.last_vehicle is None and d.clock.started is False
