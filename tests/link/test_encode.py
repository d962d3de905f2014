"""Encoding setpoints per profile and style (docs/design.md "How the autopilots take commands")."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.core_types import (
    LoiterSetpoint,
    RateSetpoint,
    StatusText,
    SupervisionState,
    VehicleSample,
    WaypointSetpoint,
)
from companion.geometry.frames import quat_to_euler_ned
from companion.geometry.geodesy import LocalFrame
from companion.link.encode import (
    GRAVITY_M_S2,
    STATUSTEXT_LEN,
    SetpointEncoder,
    statustext_messages,
)
from companion.link.guard import ForbiddenMessage, check_outgoing, forbidden_reason

from .helpers import wire

FRAME = LocalFrame(-35.36, 149.16, 600.0)
TRACK = SupervisionState.TRACKING


def enc(profile: str, style: str = "rates", **kw: object) -> SetpointEncoder:
    return SetpointEncoder(
        profile=profile,
        style=style,
        frame=FRAME,
        target_system=1,
        target_component=1,
        airspeed_m_s=20.0,
        roll_limit_deg=60.0,
        **kw,  # type: ignore[arg-type]
    )


def vehicle(heading: float = 0.3, body_to_enu: np.ndarray | None = None) -> VehicleSample:
    return VehicleSample(
        t_s=1.0,
        pos_enu_m=np.zeros(3),
        vel_enu_m_s=np.array([20.0, 0, 0]),
        heading_rad=heading,
        airspeed_m_s=22.0,
        body_to_enu=body_to_enu,
    )


def one(msgs: list[object]) -> object:
    assert len(msgs) == 1
    m = wire(msgs[0], sysid=1, compid=191)
    assert forbidden_reason(m) is None
    return m


@pytest.mark.parametrize("w", [0.2, -0.15, 0.0])
def test_ardupilot_rates_bank_angle(w: float) -> None:
    m = one(
        enc("ardupilot").encode(
            RateSetpoint(w), state=TRACK, t_s=1, time_boot_ms=1000, vehicle=vehicle()
        )
    )
    assert m.get_type() == "SET_ATTITUDE_TARGET"
    # handle_set_attitude_target: attitude ignored with the roll-rate bit clear forces the roll
    # alone (pitch stays TECS's, no yaw becomes a rudder command); throttle stays TECS's.
    assert m.type_mask == 0xC6
    roll, pitch, yaw = quat_to_euler_ned(m.q)
    # positive turn rate = left turn = left wing down = negative FRD roll; V from the vehicle
    assert roll == pytest.approx(-math.atan(22.0 * w / GRAVITY_M_S2), abs=1e-6)
    assert pitch == pytest.approx(0.0, abs=1e-6)
    assert yaw == pytest.approx(0.0, abs=1e-6)


def test_ardupilot_rates_roll_clipped_to_limit() -> None:
    m = one(
        enc("ardupilot").encode(
            RateSetpoint(5.0), state=TRACK, t_s=1, time_boot_ms=1, vehicle=vehicle()
        )
    )
    assert quat_to_euler_ned(m.q)[0] == pytest.approx(-math.radians(60.0), abs=1e-6)


@pytest.mark.parametrize("eta", [1.0, 0.75, 0.5])
def test_ardupilot_rates_bank_compensates_turn_efficiency(eta: float) -> None:
    # The airframe turns at eta g tan(phi) / V: phi = atan(V w / (eta g)) gives back w.
    w = 0.12
    m = one(
        enc("ardupilot", turn_efficiency=eta).encode(
            RateSetpoint(w), state=TRACK, t_s=1, time_boot_ms=1, vehicle=vehicle()
        )
    )
    roll = quat_to_euler_ned(m.q)[0]
    assert roll == pytest.approx(-math.atan(22.0 * w / (eta * GRAVITY_M_S2)), abs=1e-6)
    flown = eta * GRAVITY_M_S2 * math.tan(-roll) / 22.0
    assert flown == pytest.approx(w, rel=1e-6)


def test_ardupilot_rates_turn_efficiency_still_clipped_to_roll_limit() -> None:
    # 22 * 0.4 / (0.5 g) = 1.79 -> 60.8 deg > 60: clipped; with eta 1, 41.9 deg: not clipped.
    sp = RateSetpoint(0.4)
    clipped = one(
        enc("ardupilot", turn_efficiency=0.5).encode(
            sp, state=TRACK, t_s=1, time_boot_ms=1, vehicle=vehicle()
        )
    )
    assert quat_to_euler_ned(clipped.q)[0] == pytest.approx(-math.radians(60.0), abs=1e-6)
    free = one(enc("ardupilot").encode(sp, state=TRACK, t_s=1, time_boot_ms=1, vehicle=vehicle()))
    assert quat_to_euler_ned(free.q)[0] > -math.radians(59.0)


@pytest.mark.parametrize("eta", [0.0, -0.5, 1.5, float("nan")])
def test_turn_efficiency_out_of_range_refused(eta: float) -> None:
    with pytest.raises(ValueError, match="turn_efficiency"):
        enc("ardupilot", turn_efficiency=eta)


def test_px4_rates_ignore_turn_efficiency() -> None:
    sp = RateSetpoint(0.1, body_rates_flu_rad_s=np.array([0.05, 0.02, 0.1]))
    a, b = (
        one(
            enc("px4", turn_efficiency=e).encode(
                sp, state=TRACK, t_s=1, time_boot_ms=1, vehicle=None
            )
        )
        for e in (1.0, 0.6)
    )
    assert (a.body_roll_rate, a.body_pitch_rate, a.body_yaw_rate) == (
        b.body_roll_rate,
        b.body_pitch_rate,
        b.body_yaw_rate,
    )


def test_px4_rates_body_rates_frd() -> None:
    sp = RateSetpoint(0.1, body_rates_flu_rad_s=np.array([0.05, 0.02, 0.1]))
    m = one(enc("px4").encode(sp, state=TRACK, t_s=1, time_boot_ms=1, vehicle=vehicle()))
    assert m.get_type() == "SET_ATTITUDE_TARGET" and m.type_mask == 0x80
    assert (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate) == pytest.approx(
        (0.05, -0.02, -0.1)
    )
    assert 0.0 < m.thrust <= 1.0


def test_px4_rates_2d_turn_rate_seen_in_the_banked_body() -> None:
    # Banked 30 deg right (FRD roll +), level heading east: FLU->ENU = Rx(roll).
    c, s = math.cos(0.5), math.sin(0.5)
    r = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    m = one(
        enc("px4").encode(
            RateSetpoint(-0.2), state=TRACK, t_s=1, time_boot_ms=1, vehicle=vehicle(body_to_enu=r)
        )
    )
    flu = r.T @ np.array([0, 0, -0.2])
    assert (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate) == pytest.approx(
        (flu[0], -flu[1], -flu[2])
    )
    # A right turn: positive FRD yaw rate.
    assert m.body_yaw_rate > 0


def test_ardupilot_waypoint_do_reposition_round_trip_and_no_mode_change() -> None:
    e = enc("ardupilot", "waypoints", command_period_s=1.0)
    p = np.array([500.0, -250.0, 120.0])
    m = one(e.encode(WaypointSetpoint(p), state=TRACK, t_s=10.0, time_boot_ms=1, vehicle=None))
    assert m.get_type() == "COMMAND_INT" and m.command == 192 and m.frame == 0
    assert m.param2 == 0.0  # never MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
    # a 2 m loiter radius: Plane::update_loiter homes on the carrot instead of orbiting it at
    # WP_LOITER_RAD (a radius <= 1 m means "use WP_LOITER_RAD")
    assert m.param3 == 2.0
    back = FRAME.to_enu(m.x * 1e-7, m.y * 1e-7, m.z)
    assert np.allclose(back, p, atol=0.1)
    # re-sent at most every command_period_s, with the same altitude despite 0.5 m of jitter
    assert (
        e.encode(
            WaypointSetpoint(p + np.array([5, 0, 0.5])),
            state=TRACK,
            t_s=10.5,
            time_boot_ms=1,
            vehicle=None,
        )
        == []
    )
    m2 = one(
        e.encode(
            WaypointSetpoint(p + np.array([30, 0, 0.5])),
            state=TRACK,
            t_s=11.0,
            time_boot_ms=1,
            vehicle=None,
        )
    )
    assert m2.z == m.z and m2.x == m.x
    assert m2.y != m.y


def test_ardupilot_waypoint_mission_item_current_2() -> None:
    e = enc("ardupilot", "waypoints", ardupilot_waypoint_message="mission_item_int")
    m = one(
        e.encode(
            WaypointSetpoint(np.array([10.0, 20.0, 100.0])),
            state=TRACK,
            t_s=0,
            time_boot_ms=1,
            vehicle=None,
        )
    )
    assert m.get_type() == "MISSION_ITEM_INT" and m.current == 2 and m.command == 16


def test_px4_waypoint_position_target_every_step() -> None:
    e = enc("px4", "waypoints")
    p = np.array([-100.0, 300.0, 80.0])
    for k in range(3):
        m = one(
            e.encode(WaypointSetpoint(p), state=TRACK, t_s=k * 0.05, time_boot_ms=k, vehicle=None)
        )
        assert m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"
        assert m.type_mask == 0x0DF8 and m.coordinate_frame == 5
        assert np.allclose(FRAME.to_enu(m.lat_int * 1e-7, m.lon_int * 1e-7, m.alt), p, atol=0.1)


@pytest.mark.parametrize("ccw", [True, False])
def test_ardupilot_loiter_radius_and_direction(ccw: bool) -> None:
    e = enc("ardupilot", "autopilot-loiter")
    m = one(
        e.encode(
            LoiterSetpoint(np.array([0.0, 0.0, 100.0]), 75.0, ccw),
            state=TRACK,
            t_s=0,
            time_boot_ms=1,
            vehicle=None,
        )
    )
    assert m.command == 192 and m.param3 == 75.0 and m.param2 == 0.0
    assert (m.param4 != 0) == ccw


@pytest.mark.parametrize("ccw", [True, False])
def test_px4_orbit_sign_is_direction(ccw: bool) -> None:
    e = enc("px4", "autopilot-loiter")
    m = one(
        e.encode(
            LoiterSetpoint(np.array([0.0, 0.0, 100.0]), 75.0, ccw),
            state=TRACK,
            t_s=0,
            time_boot_ms=1,
            vehicle=None,
        )
    )
    assert m.get_type() == "COMMAND_INT" and m.command == 34
    assert m.param1 == (-75.0 if ccw else 75.0)  # positive: clockwise


def test_loiter_resent_only_when_centre_moves() -> None:
    e = enc("ardupilot", "autopilot-loiter", command_period_s=0.5)
    c = np.array([0.0, 0.0, 100.0])
    assert (
        len(
            e.encode(
                LoiterSetpoint(c, 80.0, True), state=TRACK, t_s=0.0, time_boot_ms=1, vehicle=None
            )
        )
        == 1
    )
    assert (
        e.encode(
            LoiterSetpoint(c + np.array([0.3, 0, 0]), 80.0, True),
            state=TRACK,
            t_s=1.0,
            time_boot_ms=1,
            vehicle=None,
        )
        == []
    )
    assert (
        e.encode(
            LoiterSetpoint(c + np.array([5, 0, 0]), 80.0, True),
            state=TRACK,
            t_s=1.2,
            time_boot_ms=1,
            vehicle=None,
        )
        != []
    )
    assert (
        e.encode(
            LoiterSetpoint(c + np.array([9, 0, 0]), 80.0, True),
            state=TRACK,
            t_s=1.3,
            time_boot_ms=1,
            vehicle=None,
        )
        == []
    )


def test_px4_holding_streams_a_position_target() -> None:
    e = enc("px4", "rates")
    m = one(
        e.encode(
            LoiterSetpoint(np.array([1.0, 2.0, 100.0]), 80.0, True),
            state=SupervisionState.HOLDING,
            t_s=0,
            time_boot_ms=1,
            vehicle=None,
        )
    )
    assert m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"


def test_none_sends_nothing_and_resets() -> None:
    e = enc("ardupilot", "waypoints", command_period_s=5.0)
    p = WaypointSetpoint(np.array([0.0, 0.0, 100.0]))
    assert e.encode(p, state=TRACK, t_s=0, time_boot_ms=1, vehicle=None)
    assert (
        e.encode(None, state=SupervisionState.DISENGAGED, t_s=0.1, time_boot_ms=1, vehicle=None)
        == []
    )
    assert e.encode(p, state=TRACK, t_s=0.2, time_boot_ms=1, vehicle=None)  # fresh engagement


def test_statustext_and_named_value() -> None:
    (m,) = statustext_messages(StatusText(4, "target lost"))
    m = wire(m)
    assert m.severity == 4 and m.text == "target lost"
    long = statustext_messages(StatusText(6, "x" * 120))
    assert len(long) == 3 and len({wire(c).id for c in long}) == 1


PX4_LOG_TEXT_MAX = 126  # LogMessage's text[127], zero-terminated


def _shown(chunks: list[object]) -> bytes | None:
    """What a receiver that zero-terminates at the 50th byte of a lone text, and publishes a
    chunked one at its first chunk holding a zero, keeping 126 bytes (PX4's
    MavlinkStatustextHandler), shows; None: held, nothing terminated it."""
    mav = mav2.MAVLink(None)
    fields = []
    for c in chunks:
        frame = c.pack(mav)  # type: ignore[attr-defined]
        # MAVLink 2: 10 header bytes (the payload's length at 1), then severity, text[50];
        # trailing zeros are cut from the payload on the wire
        payload = frame[10 : 10 + frame[1]]
        fields.append(payload[1:51].ljust(STATUSTEXT_LEN, b"\0"))
    if wire(chunks[0]).id == 0:
        return fields[0][: STATUSTEXT_LEN - 1].split(b"\0", 1)[0]
    shown = b""
    for f in fields:
        text, zero, _ = f.partition(b"\0")
        shown = (shown + text)[:PX4_LOG_TEXT_MAX]
        if zero:
            return shown
    return None


@pytest.mark.parametrize("n", [1, 48, 49, 50, 51, 99, 100, 101, 126])
def test_statustext_arrives_whole_at_every_length_px4_keeps(n: int) -> None:
    text = "".join(chr(ord("a") + i % 26) for i in range(n))
    chunks = statustext_messages(StatusText(4, text))
    assert _shown(chunks) == text.encode()
    assert len(chunks) == (1 if n < STATUSTEXT_LEN else n // STATUSTEXT_LEN + 1)
    assert [wire(c).chunk_seq for c in chunks] == list(range(len(chunks)))


def test_statustext_chunks_carry_a_utf8_character_cut_between_them_whole() -> None:
    text = "a" * 49 + "\u00e9" + "b" * 10  # the 2-byte character straddles byte 50
    chunks = statustext_messages(StatusText(4, text))
    shown = _shown(chunks)
    assert shown is not None and shown.decode("utf-8") == text


def test_guard_refuses_arm_mode_param() -> None:

    arm = mav2.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    mode = mav2.MAVLink_command_int_message(1, 1, 0, 176, 0, 0, 1, 15, 0, 0, 0, 0, 0)
    repo = mav2.MAVLink_command_int_message(1, 1, 0, 192, 0, 0, -1, 1, 0, 0, 1, 1, 100)
    for m in (
        arm,
        mode,
        repo,
        mav2.MAVLink_set_mode_message(1, 1, 15),
        mav2.MAVLink_param_set_message(1, 1, b"FOO", 1.0, 9),
    ):
        with pytest.raises(ForbiddenMessage):
            check_outgoing(m)


def test_px4_proof_of_life_before_offboard() -> None:
    v = vehicle(heading=0.0)
    (m,) = enc("px4", "rates").proof_of_life(time_boot_ms=5, vehicle=v)
    m = wire(m)
    assert m.get_type() == "SET_ATTITUDE_TARGET" and m.type_mask == 0x80
    assert (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate) == (0.0, 0.0, 0.0)
    (p,) = enc("px4", "waypoints").proof_of_life(time_boot_ms=5, vehicle=v)
    p = wire(p)
    ahead = FRAME.to_enu(p.lat_int * 1e-7, p.lon_int * 1e-7, p.alt)
    assert np.allclose(ahead, [500.0, 0.0, 0.0], atol=0.1)  # straight ahead (east), same altitude
    # ArduPlane needs no proof of life, and PX4's own orbit is flown in HOLD without one.
    assert enc("ardupilot", "rates").proof_of_life(time_boot_ms=5, vehicle=v) == []
    assert enc("px4", "autopilot-loiter").proof_of_life(time_boot_ms=5, vehicle=v) == []


def px4_curvature(m: object) -> float:
    """The path curvature PX4 v1.16 derives from a trajectory setpoint, as its source does
    (FixedwingPositionControl::Run, offboard branch): NED, > 0 for NPFG's clockwise turn."""
    v = np.array([m.vx, m.vy])  # type: ignore[attr-defined]
    a = np.array([m.afx, m.afy])  # type: ignore[attr-defined]
    v_hat = v / np.linalg.norm(v)
    a_n = a - (a @ v_hat) * v_hat
    if np.linalg.norm(a_n) < 1e-9:
        return 0.0
    a_hat = a_n / np.linalg.norm(a_n)
    direction = -(v_hat[0] * a_hat[1] - v_hat[1] * a_hat[0])
    loiter_radius = direction * float(v @ v) / float(np.linalg.norm(a_n))
    return 1.0 / loiter_radius


@pytest.mark.parametrize("w", [0.15, -0.1, 0.0])
def test_px4_path_carries_point_velocity_and_the_curvature_npfg_flies(w: float) -> None:
    from companion.core_types import PathSetpoint

    heading = 0.4
    e = np.array([math.cos(heading), math.sin(heading), 0.0])
    left = np.array([-math.sin(heading), math.cos(heading), 0.0])
    sp = PathSetpoint(np.array([30.0, -40.0, 120.0]), 20.0 * e, 20.0 * w * left)
    m = one(enc("px4", "path").encode(sp, state=TRACK, t_s=1, time_boot_ms=1000, vehicle=None))
    assert m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"
    assert m.type_mask == 0x0C00 and m.coordinate_frame == 5  # pos + vel + acc, AMSL
    pos = FRAME.to_enu(m.lat_int * 1e-7, m.lon_int * 1e-7, m.alt)
    assert np.allclose(pos, [30.0, -40.0, 120.0], atol=0.02)
    # NED velocity: north = V sin(heading), east = V cos(heading), no climb
    assert (m.vx, m.vy, m.vz) == pytest.approx((20 * math.sin(heading), 20 * math.cos(heading), 0))
    # A left turn (w > 0, ENU) is NPFG's counter-clockwise, negative curvature: -w / V.
    assert px4_curvature(m) == pytest.approx(-w / 20.0, rel=1e-5, abs=1e-9)


def test_px4_path_holding_streams_the_circle_and_proof_of_life_flies_straight() -> None:
    e = enc("px4", "path")
    v = vehicle(heading=0.0)  # at the origin, 100 m east of the centre below
    hold = LoiterSetpoint(np.array([-100.0, 0.0, 150.0]), 100.0, True)
    m = one(e.encode(hold, state=SupervisionState.HOLDING, t_s=0, time_boot_ms=1, vehicle=v))
    assert m.get_type() == "SET_POSITION_TARGET_GLOBAL_INT" and m.type_mask == 0x0C00
    pos = FRAME.to_enu(m.lat_int * 1e-7, m.lon_int * 1e-7, m.alt)
    assert np.allclose(pos, [0.0, 0.0, 150.0], atol=0.02)  # the circle's point nearest the aircraft
    assert (m.vx, m.vy) == pytest.approx((20.0, 0.0), abs=1e-6)  # counter-clockwise: north
    assert px4_curvature(m) == pytest.approx(-1.0 / 100.0, rel=1e-6)
    (p,) = enc("px4", "path").proof_of_life(time_boot_ms=5, vehicle=v)
    p = wire(p)
    assert p.type_mask == 0x0C00 and px4_curvature(p) == 0.0
    assert (p.vx, p.vy) == pytest.approx((0.0, 20.0), abs=1e-6)  # heading east
