"""ArduPlane profile: the rules a companion meets on the real firmware (docs/design.md, issue 5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink import mavutil

from sitl_stub.autopilot.ardupilot import MODE_NUMBERS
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
    # Real ArduPlane SITL (docs/design.md): 40 -> 60.5 m, 60 -> 78 m, 100 -> 116 m.
    assert _loiter_radius(commanded_m, 0.75) == pytest.approx(measured_m, rel=0.06)


def test_l1_loiter_is_exact_when_the_airframe_turns_as_told() -> None:
    # Theory: with no turn deficit the steady state of the L1 circle law has zero radial error.
    assert _loiter_radius(60.0, 1.0) == pytest.approx(60.0, abs=1.0)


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


def test_attitude_target_body_rates_are_never_flown_and_the_mask_picks_axes_as_plane() -> None:
    # GCS_MAVLINK_Plane inverts type_mask: roll comes from q unless BOTH the attitude bit (0x80)
    # and the roll-rate bit (0x01) are set; body rates themselves are never flown.
    data = scenario_dict(hale_vehicle("ardupilot"))
    roll = math.radians(25.0)
    q_roll = [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]
    runs = {}
    for mask in (None, 0x83, 0x87, 0x80, 0x82):
        h = Harness(data)
        for _ in range(50):
            if mask is not None:
                sp = MAV.MAVLink_set_attitude_target_message(
                    0, 1, 1, mask, q_roll, 0.5, 0.2, 0.4, 0.5
                )
                h.send(sp)
            h.run(0.1, decode=False)
        runs[mask] = h
    control = runs[None].truth()
    for mask in (0x83, 0x87):  # q and the roll/pitch rates ignored: nothing is forced
        np.testing.assert_array_equal(runs[mask].truth().pos_enu_m, control.pos_enu_m)
        assert runs[mask].sim.counters()[1]["ignored_messages"] == 50
    for mask in (0x80, 0x82):  # roll-rate bit clear: the roll is taken from q, rates are not
        assert runs[mask].truth().roll_rad == pytest.approx(roll, abs=1e-6)  # float32 q
        assert runs[mask].autopilot().last_command == "SET_ATTITUDE_TARGET"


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
    r = radii_about(pts, (0.0, 150.0))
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
