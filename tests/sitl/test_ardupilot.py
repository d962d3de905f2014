"""ArduPlane profile: the rules a companion meets on the real firmware (docs/design.md, issue 5)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from pymavlink import mavutil

from sitl_stub.autopilot.ardupilot import MODE_NUMBERS, ArduPlane
from sitl_stub.scenario import G_M_S2
from tests.sitl.conftest import (
    MAV,
    Harness,
    angular_momentum_sign,
    hale_vehicle,
    radii_about,
    scenario_dict,
    track,
)

pytestmark = pytest.mark.timeout(60)


def guided(**over: object) -> Harness:
    h = Harness(scenario_dict(hale_vehicle("ardupilot", **over)))
    h.run(1.0)
    return h


def test_heartbeat_encodes_plane_mode_numbers_as_pymavlink_reads_them() -> None:
    h = Harness(scenario_dict(hale_vehicle("ardupilot", mode="LOITER")))
    h.run(1.5)
    hb = h.heartbeat()
    assert hb.type == MAV.MAV_TYPE_FIXED_WING
    assert hb.autopilot == MAV.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == MAV.MAV_COMP_ID_AUTOPILOT1
    assert hb.custom_mode == 12
    expected_flags = (
        MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        | MAV.MAV_MODE_FLAG_GUIDED_ENABLED
        | MAV.MAV_MODE_FLAG_STABILIZE_ENABLED
        | MAV.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        | MAV.MAV_MODE_FLAG_SAFETY_ARMED
    )
    assert hb.base_mode == expected_flags
    # pymavlink's own ArduPlane table agrees with every number the stub uses.
    table = mavutil.mode_mapping_bynumber(MAV.MAV_TYPE_FIXED_WING)
    for name, number in MODE_NUMBERS.items():
        assert table[number] == name
    assert len(h.messages("HEARTBEAT")) == 2  # 1 Hz from t = 0


def test_mode_changes_by_do_set_mode_and_set_mode_are_acked() -> None:
    h = guided(mode="LOITER")
    h.send(h.command_long(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 15))
    h.run(1.1)
    assert h.acks(MAV.MAV_CMD_DO_SET_MODE) == [MAV.MAV_RESULT_ACCEPTED]
    assert h.heartbeat().custom_mode == 15
    h.send(MAV.MAVLink_set_mode_message(1, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 11))
    h.run(1.1)
    assert h.heartbeat().custom_mode == 11
    # GCS_MAVLINK::handle_set_mode acks a SET_MODE with command = its message id, 11.
    assert h.acks(MAV.MAVLINK_MSG_ID_SET_MODE) == [MAV.MAV_RESULT_ACCEPTED]
    h.send(MAV.MAVLink_set_mode_message(1, 0, 12))  # no CUSTOM_MODE flag: not a mode change
    h.run(0.1)
    assert h.acks(MAV.MAVLINK_MSG_ID_SET_MODE)[-1] == MAV.MAV_RESULT_UNSUPPORTED
    assert h.autopilot().mode == "RTL"
    h.send(h.command_long(MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 99))
    h.run(1.1)
    assert h.acks(MAV.MAV_CMD_DO_SET_MODE)[-1] == MAV.MAV_RESULT_FAILED
    assert h.heartbeat().custom_mode == 11


def test_disarm_in_flight_needs_the_force_magic() -> None:
    h = guided()
    h.send(h.command_long(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0))
    h.run(0.1)
    assert h.acks(MAV.MAV_CMD_COMPONENT_ARM_DISARM) == [MAV.MAV_RESULT_FAILED]
    assert h.autopilot().armed
    h.send(h.command_long(MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196))
    h.run(1.1)
    assert not h.heartbeat().base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED


def _eas2tas_sq(h: Harness) -> float:
    """AP_L1_Control::loiter_radius's scale at the harness aircraft's height (ISA)."""
    ap = h.sim.vehicles[0].autopilot
    assert isinstance(ap, ArduPlane)
    return ap.loiter_radius_m(1.0)


def _loiter_radius(commanded_m: float, efficiency: float) -> float:
    h = guided(turn_efficiency=efficiency)
    lat, lon, _ = h.geodetic(400.0, 300.0)
    h.send(h.command_int(MAV.MAV_CMD_DO_REPOSITION, (-1, 0, commanded_m, 0), lat, lon))
    h.run(0.1)
    assert h.acks(MAV.MAV_CMD_DO_REPOSITION) == [MAV.MAV_RESULT_ACCEPTED]
    track(h, 150.0)
    pts = track(h, 60.0)
    return float(np.mean(radii_about(pts, (400.0, 300.0))))


@pytest.mark.parametrize(
    ("commanded_m", "measured_m"), [(40.0, 60.5), (60.0, 78.0), (100.0, 116.0)]
)
def test_do_reposition_loiter_is_enlarged_as_real_arduplane_sitl_flew_it(
    commanded_m: float, measured_m: float
) -> None:
    # Real ArduPlane SITL (docs/design.md): 40 -> 60.5 m, 60 -> 78 m, 100 -> 116 m; the stub
    # with plane.parm's NAVL1_PERIOD (15 s) and the turn efficiency measured on --model plane.
    assert _loiter_radius(commanded_m, 0.70) == pytest.approx(measured_m, rel=0.06)


def test_l1_loiter_is_exact_when_the_airframe_turns_as_told() -> None:
    # Theory: with no turn deficit the steady state of the L1 circle law has zero radial error
    # about the radius it flies, loiter_radius(60 m) = 60 m x EAS2TAS^2 (NAVL1_LIM_BANK 0).
    eas2tas_sq = _eas2tas_sq(guided())
    assert 1.05 < eas2tas_sq < 1.10  # the scenario's 684 m AMSL
    assert _loiter_radius(60.0, 1.0) == pytest.approx(60.0 * eas2tas_sq, abs=1.0)


def test_reposition_direction_param4() -> None:
    for param4, sign in ((0.0, -1.0), (1.0, 1.0)):
        h = guided()
        lat, lon, _ = h.geodetic(0.0, 500.0)
        h.send(h.command_int(MAV.MAV_CMD_DO_REPOSITION, (-1, 0, 80.0, param4), lat, lon))
        track(h, 120.0)
        assert angular_momentum_sign(track(h, 40.0), (0.0, 500.0)) == sign


def test_trailing_a_point_moving_at_5_m_s_like_real_sitl() -> None:
    # Real ArduPlane SITL: ~26 m behind a point moving at 5 m/s, 28 m RMS off its 60 m circle.
    h = guided()
    pts, tgt = [], []
    for k in range(360):
        te = 300.0 + 5.0 * h.t_s
        lat, lon, _ = h.geodetic(te, 0.0)
        h.send(h.command_int(MAV.MAV_CMD_DO_REPOSITION, (-1, 0, 60.0, 0), lat, lon))
        p = track(h, 1.0, every=10)
        if k >= 180:
            pts.append(p)
            tgt.append(
                np.column_stack(
                    [300.0 + 5.0 * (h.t_s - 1.0 + 0.2 * np.arange(len(p))), np.zeros(len(p))]
                )
            )
    d = np.vstack(tgt) - np.vstack(pts)
    trail_m = float(np.mean(d[:, 0]))
    rms_m = float(np.sqrt(np.mean((np.hypot(d[:, 0], d[:, 1]) - 60.0) ** 2)))
    assert 26.0 * 0.6 < trail_m < 26.0 * 1.5
    assert 28.0 * 0.6 < rms_m < 28.0 * 1.5


def test_guided_messages_outside_guided_are_refused_and_change_nothing() -> None:
    data = scenario_dict(hale_vehicle("ardupilot", mode="LOITER"))
    control, h = Harness(data), Harness(data)
    lat, lon, _ = h.geodetic(800.0, 800.0)
    h.send(h.command_int(MAV.MAV_CMD_DO_REPOSITION, (-1, 0, 60.0, 0), lat, lon))
    h.send(
        MAV.MAVLink_mission_item_int_message(
            1,
            1,
            0,
            MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            MAV.MAV_CMD_NAV_WAYPOINT,
            2,
            1,
            0,
            0,
            0,
            0,
            round(lat * 1e7),
            round(lon * 1e7),
            100.0,
        )
    )
    q = [math.cos(0.25), math.sin(0.25), 0.0, 0.0]
    h.send(MAV.MAVLink_set_attitude_target_message(0, 1, 1, 0, q, 0, 0, 0, 0.5))
    h.run(30.0)
    control.run(30.0, decode=False)
    assert h.acks(MAV.MAV_CMD_DO_REPOSITION) == [MAV.MAV_RESULT_FAILED]
    assert [m.type for m in h.messages("MISSION_ACK")] == [MAV.MAV_MISSION_ERROR]
    assert h.autopilot().mode == "LOITER"
    np.testing.assert_array_equal(h.truth().pos_enu_m, control.truth().pos_enu_m)


def test_reposition_with_change_mode_flag_switches_to_guided() -> None:
    h = guided(mode="LOITER")
    lat, lon, _ = h.geodetic(0.0, 600.0)
    flag = MAV.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
    h.send(h.command_int(MAV.MAV_CMD_DO_REPOSITION, (-1, flag, 60.0, 0), lat, lon))
    h.run(1.1)
    assert h.acks(MAV.MAV_CMD_DO_REPOSITION) == [MAV.MAV_RESULT_ACCEPTED]
    assert h.heartbeat().custom_mode == 15


def test_mission_item_int_current_2_flies_to_the_point_in_guided() -> None:
    h = guided()
    lat, lon, _ = h.geodetic(-500.0, 400.0)
    h.send(
        MAV.MAVLink_mission_item_int_message(
            1,
            1,
            0,
            MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            MAV.MAV_CMD_NAV_WAYPOINT,
            2,
            1,
            0,
            0,
            0,
            0,
            round(lat * 1e7),
            round(lon * 1e7),
            100.0,
        )
    )
    h.run(0.1)
    assert [m.type for m in h.messages("MISSION_ACK")] == [MAV.MAV_MISSION_ACCEPTED]
    track(h, 150.0)
    r = radii_about(track(h, 40.0), (-500.0, 400.0))
    assert 60.0 < float(np.mean(r)) < 90.0  # default WP_LOITER_RAD 60 m, enlarged


def test_attitude_target_forces_roll_then_guided_timeout_loiters_at_the_guided_point() -> None:
    h = guided()
    guided_point = (0.0, 0.0)  # GUIDED entry: the guided point is where the plane was
    roll = math.radians(-20.0)  # left bank
    q = [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]
    for _ in range(100):  # 10 s at 10 Hz
        h.send(MAV.MAVLink_set_attitude_target_message(0, 1, 1, 0, q, 0.3, 0.0, 0.0, 0.5))
        h.run(0.1, decode=False)
    assert h.truth().roll_rad == pytest.approx(roll, abs=1e-6)
    h.run(2.5, decode=False)
    assert h.truth().roll_rad == pytest.approx(roll, abs=1e-6)  # still inside GUIDED_TIMEOUT
    h.run(1.0, decode=False)
    assert h.truth().roll_rad != pytest.approx(roll, abs=1e-3)  # lapsed after 3 s
    assert h.autopilot().mode == "GUIDED"
    track(h, 150.0)
    r = radii_about(track(h, 40.0), guided_point)
    assert float(np.mean(r)) == pytest.approx(78.0, rel=0.08)  # default 60 m, enlarged


def quat_ned(roll: float, pitch: float, yaw: float) -> list[float]:
    """Z-Y-X Euler angles (rad, NED/FRD) -> quaternion (w, x, y, z), as a companion builds q."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]


def attitude_target(mask: int, q: list[float], thrust: float = 0.0) -> object:
    return MAV.MAVLink_set_attitude_target_message(0, 1, 1, mask, q, 0.5, 0.2, 0.4, thrust)


ALL_FORCED = {"roll", "pitch", "rudder", "throttle"}


@pytest.mark.parametrize(
    ("mask", "forced"),
    [
        (0x00, ALL_FORCED),
        (0x07, ALL_FORCED),  # rates ignored, 0x80 clear: q forces roll, pitch and yaw
        (0x47, ALL_FORCED - {"throttle"}),  # the daemon's old rate style
        (0x46, ALL_FORCED - {"throttle"}),
        (0x80, ALL_FORCED),  # attitude ignored, but each rate bit clear forces its angle
        (0x83, {"rudder", "throttle"}),  # yaw-rate and throttle bits clear
        (0x87, {"throttle"}),
        (0xC6, {"roll"}),  # the daemon's rate style now: roll alone
        (0xC5, {"pitch"}),
        (0xC3, {"rudder"}),
        (0xC7, set()),
        (0xFF, set()),
    ],
)
def test_attitude_target_mask_forces_inputs_as_handle_set_attitude_target(
    mask: int, forced: set[str]
) -> None:
    # GCS_MAVLINK_Plane::handle_set_attitude_target inverts type_mask; attitude_mask =
    # ~type_mask & 0b10000111; roll when attitude_mask & 0b10000001, pitch & 0b10000010, yaw
    # & 0b10000100 (so a clear 0x80 forces all three); throttle when 0x40 is clear.
    h = guided()
    roll, pitch, yaw = math.radians(25.0), math.radians(5.0), math.radians(20.0)
    h.send(attitude_target(mask, quat_ned(roll, pitch, yaw), thrust=0.3))
    h.run(0.04, decode=False)
    got = h.autopilot().forced_inputs(h.t_s)
    assert set(got) == forced
    expected = {"roll": roll, "pitch": pitch, "rudder": 2000.0 / 4500.0, "throttle": 0.3}
    for axis in forced:
        assert got[axis] == pytest.approx(expected[axis], abs=1e-6)  # float32 q and thrust
    ignored = h.sim.counters()[1]["ignored_messages"]
    assert ignored == (0 if forced else 1)


def test_attitude_target_body_rates_are_never_flown() -> None:
    data = scenario_dict(hale_vehicle("ardupilot"))
    roll = math.radians(25.0)
    q_roll = quat_ned(roll, 0.0, 0.0)
    runs = {}
    for mask in (None, 0xC7, 0xFF, 0xC6):
        h = Harness(data)
        for _ in range(50):
            if mask is not None:
                h.send(attitude_target(mask, q_roll))
            h.run(0.1, decode=False)
        runs[mask] = h
    control = runs[None].truth()
    for mask in (0xC7, 0xFF):  # every input ignored: nothing is forced, the rates neither
        np.testing.assert_array_equal(runs[mask].truth().pos_enu_m, control.pos_enu_m)
        assert runs[mask].sim.counters()[1]["ignored_messages"] == 50
    t = runs[0xC6].truth()  # roll from q; the rates (0.5, 0.2, 0.4 rad/s) are not flown
    assert t.roll_rad == pytest.approx(roll, abs=1e-6)
    assert t.turn_rate_rad_s == pytest.approx(-0.75 * G_M_S2 * math.tan(roll) / 22.0, rel=1e-6)


@pytest.mark.parametrize(
    ("yaw_deg", "rudder"), [(170.0, 1.0), (-170.0, -1.0), (20.0, 20.0 / 45.0), (0.0, 0.0)]
)
def test_forced_yaw_is_a_rudder_deflection_not_a_heading(yaw_deg: float, rudder: float) -> None:
    # Plane::calc_nav_yaw_coordinated: commanded_rudder = forced_rpy_cd.z (centidegrees of the
    # Euler yaw), constrained to +-4500: a yaw of 45 degrees or more is a full rudder.
    h = guided()
    h.send(attitude_target(0xC3, quat_ned(0.0, 0.0, math.radians(yaw_deg))))
    h.run(0.04, decode=False)
    assert h.autopilot().forced_inputs(h.t_s) == {"rudder": pytest.approx(rudder, abs=1e-6)}


def test_forced_inputs_lapse_apart_after_guided_timeout_and_tecs_recovers() -> None:
    h = guided()
    q = quat_ned(math.radians(30.0), 0.0, math.radians(170.0))
    for _ in range(200):  # 20 s of the old rate style: pitch 0 and a full rudder forced
        h.send(attitude_target(0x47, q))
        h.run(0.1, decode=False)
    h.run(0.9, decode=False)
    h.send(attitude_target(0x87, q, thrust=0.8))  # throttle alone, 1 s after the last 0x47
    h.run(0.1, decode=False)
    assert h.truth().pos_enu_m[2] > 105.0  # the skid climbed (see the skid test)
    assert set(h.autopilot().forced_inputs(h.t_s)) == ALL_FORCED
    h.run(2.2, decode=False)  # GUIDED_TIMEOUT (3 s) after the last 0x47, not after the 0x87
    assert set(h.autopilot().forced_inputs(h.t_s)) == {"throttle"}
    h.run(1.0, decode=False)
    assert h.autopilot().forced_inputs(h.t_s) == {}
    h.run(60.0, decode=False)  # TECS again: back to its height and the trim airspeed
    t = h.truth()
    assert float(t.pos_enu_m[2]) == pytest.approx(100.0, abs=0.5)
    assert t.airspeed_m_s == pytest.approx(22.0, rel=0.01)


def test_forced_throttle_alone_leaves_the_pitch_to_tecs_and_moves_the_energy() -> None:
    energy = {}
    for thrust in (0.0, 1.0):
        h = guided()
        for _ in range(100):  # 10 s
            h.send(attitude_target(0x87, quat_ned(0.0, 0.0, 0.0), thrust=thrust))
            h.run(0.1, decode=False)
        t = h.truth()
        energy[thrust] = float(t.pos_enu_m[2]) + t.airspeed_m_s**2 / (2 * G_M_S2)
    e0 = 100.0 + 22.0**2 / (2 * G_M_S2)
    assert energy[0.0] < e0 - 10.0  # idle: TECS's pitch shares the energy loss out
    assert energy[1.0] > e0 + 10.0


def _fly_attitude_targets(
    mask: int, roll_deg: float, yaw_of: Callable[[Harness], float], seconds: float
) -> tuple[Harness, np.ndarray]:
    """Send SET_ATTITUDE_TARGET at 10 Hz as the daemon does, ATTITUDE asked at 10 Hz as it asks
    (ArduPlane streams it at 1 Hz unasked); (t, up, airspeed, heading) rows."""
    h = guided(heading_deg=90.0)
    h.send(h.command_long(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, MAV.MAVLINK_MSG_ID_ATTITUDE, 1e5))
    roll = math.radians(roll_deg)
    rows = []
    for _ in range(round(seconds * 10)):
        h.send(attitude_target(mask, quat_ned(roll, 0.0, yaw_of(h))))
        h.run(0.1)
        t = h.truth()
        rows.append((h.t_s, float(t.pos_enu_m[2]), t.airspeed_m_s, t.heading_rad))
    return h, np.array(rows)


def _mean_turn_rate(rows: np.ndarray, since_s: float) -> float:
    """Mean heading rate (rad/s, > 0 left) from ``since_s`` on, from the unwrapped heading."""
    tail = rows[rows[:, 0] >= since_s]
    psi = np.unwrap(tail[:, 3])
    return float((psi[-1] - psi[0]) / (tail[-1, 0] - tail[0, 0]))


BANK_DEG = 30.0
# eta g tan(bank) / V of the measured airframe (turn efficiency 0.75, 22 m/s); > 0 left.
COORDINATED_RATE = -0.75 * G_M_S2 * math.tan(math.radians(BANK_DEG)) / 22.0


def test_old_rate_style_0x47_with_the_heading_in_q_fails_to_turn_and_leaves_its_height() -> None:
    # The daemon used to send type_mask 0x47 with its roll and the current heading (ATTITUDE
    # yaw) in q: 0x80 clear forces roll, pitch 0 and the yaw, which Plane flies as a rudder.
    # Real ArduPlane SITL: banked 39 deg and flew a straight line, 9.6 km from the target
    # after 360 s, 11 m lower. The stub: the rudder drives the heading to the +-180 deg wrap
    # (due south), where it flips and cancels the bank; pitch 0 is below the trim pitch.
    def heading_yaw(h: Harness) -> float:
        return float(h.messages("ATTITUDE")[-1].yaw)

    _, rows = _fly_attitude_targets(0x47, BANK_DEG, heading_yaw, 180.0)
    assert abs(_mean_turn_rate(rows, 60.0)) < 0.1 * abs(COORDINATED_RATE)
    assert math.cos(rows[-1, 3] + 0.5 * math.pi) > 0.99  # heading south, along the wrap
    assert float(np.max(np.abs(rows[:, 1] - 100.0))) > 5.0  # well within 3 minutes


@pytest.mark.parametrize("yaw_deg", [0.0, 170.0, None])
def test_rate_style_0xc6_turns_at_eta_g_tan_bank_over_v_and_holds_height_and_airspeed(
    yaw_deg: float | None,
) -> None:
    # Real ArduPlane SITL with 0xC6 and any yaw in q: 99.8-100.0 m at 22 m/s, turning at
    # 0.70 g tan(bank) / V (the stub's measured airframe: 0.75).
    def yaw_of(h: Harness) -> float:
        if yaw_deg is None:
            return float(h.messages("ATTITUDE")[-1].yaw)  # the current heading, ignored too
        return math.radians(yaw_deg)

    h, rows = _fly_attitude_targets(0xC6, BANK_DEG, yaw_of, 120.0)
    assert _mean_turn_rate(rows, 10.0) == pytest.approx(COORDINATED_RATE, rel=0.01)
    assert float(np.max(np.abs(rows[:, 1] - 100.0))) < 1.0
    assert float(np.max(np.abs(rows[:, 2] / 22.0 - 1.0))) < 0.05
    assert set(h.autopilot().forced_inputs(h.t_s)) == {"roll"}


def test_forced_yaw_with_the_bank_skids_climbs_and_bleeds_airspeed() -> None:
    # Real ArduPlane SITL, 0x46 (roll, pitch and yaw forced), 30 deg of bank, yaw 170 deg in q:
    # the airspeed fell to 8.3 m/s and the plane climbed 23 m. The stub: a full right rudder in a
    # right bank (a skid) turns tighter, its sideslip lifts the path above the forced pitch, and
    # TECS's throttle holds the energy, so height is bought with airspeed.
    _, rows = _fly_attitude_targets(0x46, BANK_DEG, lambda h: math.radians(170.0), 90.0)
    assert float(rows[-1, 1]) > 105.0
    assert float(rows[-1, 2]) < 0.85 * 22.0
    assert _mean_turn_rate(rows, 30.0) < 1.5 * COORDINATED_RATE  # right, and tighter


def test_guided_change_altitude_is_flown_by_the_hale_tecs() -> None:
    h = guided()
    lat, lon, _ = h.geodetic(0.0, 0.0)
    frame = MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT
    h.send(h.command_int(MAV.MAV_CMD_GUIDED_CHANGE_ALTITUDE, (0, 0, 0, 0), lat, lon, 130.0, frame))
    up = track_up(h, 60.0)
    assert float(np.max(np.diff(up))) <= 5.0 * 0.1 + 1e-9  # TECS_CLMB_MAX, samples every 0.1 s
    assert up[-1] == pytest.approx(130.0, abs=0.1)
    assert h.truth().airspeed_m_s == pytest.approx(22.0, abs=1e-9)


def track_up(h: Harness, seconds: float) -> np.ndarray:
    """Run ``seconds`` and return the true height every 0.1 s."""
    up = []
    for _ in range(round(seconds * 10)):
        h.run(0.1, decode=False)
        up.append(float(h.truth().pos_enu_m[2]))
    return np.array(up)


def test_rtl_command_and_scripted_pilot_mode_change() -> None:
    data = scenario_dict(
        hale_vehicle("ardupilot"),
        faults={"mode_changes": [{"t_s": 5.0, "sysid": 1, "mode": "FBWA"}]},
    )
    h = Harness(data)
    h.run(4.5)
    assert h.heartbeat().custom_mode == 15
    h.run(1.5)
    assert h.heartbeat().custom_mode == MODE_NUMBERS["FBWA"]
    h.send(h.command_long(MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH))
    h.run(1.1)
    assert h.acks(MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH) == [MAV.MAV_RESULT_ACCEPTED]
    assert h.heartbeat().custom_mode == MODE_NUMBERS["RTL"]


def test_request_data_stream_sets_group_rates() -> None:
    h = guided()
    h.send(MAV.MAVLink_request_data_stream_message(1, 1, MAV.MAV_DATA_STREAM_POSITION, 2, 1))
    h.run(0.02)
    t0 = h.t_s
    h.run(10.0)
    assert len(h.messages("GLOBAL_POSITION_INT", since_s=t0 + 1e-6)) == 20
    assert len(h.messages("LOCAL_POSITION_NED", since_s=t0 + 1e-6)) == 20
    h.send(MAV.MAVLink_request_data_stream_message(1, 1, MAV.MAV_DATA_STREAM_POSITION, 0, 0))
    h.run(0.02)
    t1 = h.t_s
    h.run(3.0)
    assert h.messages("GLOBAL_POSITION_INT", since_s=t1 + 1e-6) == []


@pytest.mark.parametrize(
    ("rate_hz", "accepted"), [(40.0, True), (20.0, True), (41.0, False), (50.0, False)]
)
def test_a_stream_faster_than_its_loop_allows_is_denied_and_left_as_it_was(
    rate_hz: float, accepted: bool
) -> None:
    """GCS_MAVLINK::set_message_interval at SCHED_LOOP_RATE 50: an interval whose whole ms
    are under 25 is DENIED, with a STATUSTEXT, and the stream keeps its rate."""
    h = guided()
    h.send(MAV.MAVLink_command_long_message(1, 1, 511, 0, 33, 1e6 / rate_hz, 0, 0, 0, 0, 0))
    h.run(0.02)
    (ack,) = [m for m in h.messages("COMMAND_ACK") if m.command == 511]
    assert ack.result == (MAV.MAV_RESULT_ACCEPTED if accepted else MAV.MAV_RESULT_DENIED)
    texts = [m.text for m in h.messages("STATUSTEXT")]
    assert any("ID 33 too fast. Increas" in t for t in texts) is not accepted  # 50 chars
    t0 = h.t_s
    h.run(2.0)
    got = len(h.messages("GLOBAL_POSITION_INT", since_s=t0 + 1e-6))
    assert got == (round(2.0 * rate_hz) if accepted else 2)  # else its default 1 Hz


def test_wind_message_reports_where_the_wind_comes_from() -> None:
    h = Harness(scenario_dict(hale_vehicle("ardupilot"), wind={"east_m_s": 3.0, "north_m_s": 0.0}))
    h.run(2.0)
    w = h.messages("WIND")[-1]
    assert w.speed == pytest.approx(3.0)
    assert w.direction == pytest.approx(-90.0)  # air moving east comes from the west (270)


def test_loiter_entered_the_wrong_way_round_turns_into_the_commanded_direction() -> None:
    # Heading East at the south point of a circle is counter-clockwise; the loiter is clockwise
    # and the airframe turns only a little tighter than the circle (r_bank ~ 112 m for 150 m).
    h = guided(airspeed_m_s=20.0, roll_limit_deg=20.0, turn_efficiency=1.0)
    lat, lon, _ = h.geodetic(0.0, 150.0)
    h.send(h.command_int(MAV.MAV_CMD_DO_REPOSITION, (-1, 0, 150.0, 0), lat, lon))
    track(h, 150.0)
    pts = track(h, 50.0)
    assert angular_momentum_sign(pts, (0.0, 150.0)) == -1.0
    r = radii_about(pts, (0.0, 150.0)) / _eas2tas_sq(h)  # flown as 150 m x EAS2TAS^2
    assert float(np.sqrt(np.mean((r - 150.0) ** 2))) < 5.0


def test_negative_wp_loiter_radius_loiters_counter_clockwise() -> None:
    for radius_m, sign in ((60.0, -1.0), (-60.0, 1.0)):
        h = Harness(
            scenario_dict(hale_vehicle("ardupilot", mode="LOITER", wp_loiter_radius_m=radius_m))
        )
        h.run(0.1)
        centre = (0.0, 0.0)  # LOITER starts where the plane is: the start point
        pts = track(h, 90.0)[-200:]
        assert angular_momentum_sign(pts, centre) == sign
        assert float(np.median(radii_about(pts, centre))) > 60.0
