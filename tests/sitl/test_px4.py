"""PX4 profile: OFFBOARD entry and loss, setpoint styles, HOLD orbit (docs/design.md, issue 5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink import mavutil

from sitl_stub.autopilot.px4 import MODE_CODES, custom_mode_of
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


def px4(**over: object) -> Harness:
    over.setdefault("turn_efficiency", 1.0)
    h = Harness(scenario_dict(hale_vehicle("px4", **over)))
    h.run(1.0)
    return h


def rates_sp(turn_rate_right: float, airspeed_m_s: float = 22.0) -> object:
    """Coordinated-turn body rates (FRD): (0, w sin phi, w cos phi), tan phi = V w / g."""
    phi = math.atan(airspeed_m_s * turn_rate_right / 9.80665)
    w = turn_rate_right
    return MAV.MAVLink_set_attitude_target_message(
        0, 1, 1, 0x80 | 0x40, [1, 0, 0, 0], 0.0, w * math.sin(phi), w * math.cos(phi), 0.5
    )


def request_offboard(h: Harness) -> None:
    base = MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    h.send(h.command_long(MAV.MAV_CMD_DO_SET_MODE, base, 6, 0))


def stream(h: Harness, msg: object, seconds: float, hz: float = 10.0) -> None:
    for _ in range(round(seconds * hz)):
        h.send(msg)
        h.run(1.0 / hz)


def test_heartbeat_packs_main_and_sub_mode_as_px4() -> None:
    h = px4()
    hb = h.heartbeat()
    assert hb.autopilot == MAV.MAV_AUTOPILOT_PX4 and hb.type == MAV.MAV_TYPE_FIXED_WING
    assert hb.custom_mode == (4 << 16) | (3 << 24)  # AUTO / LOITER
    assert custom_mode_of(6, 0) == 6 << 16
    assert custom_mode_of(4, 5) == (4 << 16) | (5 << 24)
    assert hb.base_mode & MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED
    # pymavlink's independent PX4 decoder names every mode the same way.
    names = {
        "HOLD": "LOITER",
        "OFFBOARD": "OFFBOARD",
        "RTL": "RTL",
        "MISSION": "MISSION",
        "POSCTL": "POSCTL",
        "ALTCTL": "ALTCTL",
        "MANUAL": "MANUAL",
        "STABILIZED": "STABILIZED",
    }
    for name, (main, sub) in MODE_CODES.items():
        assert mavutil.interpret_px4_mode(1, custom_mode_of(main, sub)) == names[name]


def test_offboard_refused_silently_before_the_stream_has_run_long_enough() -> None:
    h = px4()
    stream(h, rates_sp(0.0), 1.5)
    request_offboard(h)
    h.run(1.05)
    # Accepted on the wire, mode unchanged: a companion must read HEARTBEAT.
    assert h.acks(MAV.MAV_CMD_DO_SET_MODE) == [MAV.MAV_RESULT_ACCEPTED]
    assert h.heartbeat().custom_mode == custom_mode_of(4, 3)
    stream(h, rates_sp(0.0), 2.5)  # the gap above broke the stream: it restarts from zero
    request_offboard(h)
    h.send(rates_sp(0.0))
    h.run(1.0)
    assert h.heartbeat().custom_mode == custom_mode_of(6, 0)


def test_offboard_needs_more_than_2_hz() -> None:
    h = px4()
    stream(h, rates_sp(0.0), 6.0, hz=1.5)
    request_offboard(h)
    h.run(1.05)
    assert h.autopilot().mode == "HOLD"


def _in_offboard(h: Harness, msg: object) -> None:
    stream(h, msg, 2.5)
    request_offboard(h)
    h.send(msg)
    h.run(0.1)
    assert h.autopilot().mode == "OFFBOARD"


def test_setpoint_loss_falls_back_to_hold_after_com_of_loss_t() -> None:
    h = px4()
    _in_offboard(h, rates_sp(0.0))
    t_last = h.t_s - 0.1
    while h.autopilot().mode == "OFFBOARD" and h.t_s < t_last + 5.0:
        h.run(0.02, decode=False)
    assert h.autopilot().mode == "HOLD"
    assert h.t_s - t_last == pytest.approx(1.0, abs=0.05)


def test_body_rate_setpoint_turns_at_the_commanded_rate() -> None:
    h = px4()
    _in_offboard(h, rates_sp(0.1))  # FRD yaw rate > 0: turn right
    stream(h, rates_sp(0.1), 3.0)
    assert h.truth().turn_rate_rad_s == pytest.approx(-0.1, rel=1e-5)


def _position_sp(h: Harness, e: float, n: float, type_mask: int) -> object:
    lat, lon, _ = h.geodetic(e, n)
    return MAV.MAVLink_set_position_target_global_int_message(
        0,
        1,
        1,
        MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        type_mask,
        round(lat * 1e7),
        round(lon * 1e7),
        100.0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
        0,
    )


def test_position_setpoint_circles_over_the_point_and_loiter_bits_are_dropped() -> None:
    finals = []
    for mask in (0x0FF8, 0x0FF8 | 0x3000):
        h = px4()
        sp = _position_sp(h, 600.0, 400.0, mask)
        _in_offboard(h, sp)
        for _ in range(20):
            stream(h, sp, 5.0, hz=5.0)
        pts = track(h, 0.5)
        h.send(sp)
        spec = h.sim.vehicle(1).spec
        r = radii_about(np.vstack([pts, track(h, 0.9)]), (600.0, 400.0))
        assert float(np.max(r)) < 2.0 * spec.r_min_m + 5.0  # over the point, tightest turn
        assert abs(h.truth().roll_rad) == pytest.approx(math.radians(spec.roll_limit_deg))
        finals.append(h.truth().pos_enu_m.copy())
    np.testing.assert_array_equal(finals[0], finals[1])


def _global_sp(
    h: Harness,
    type_mask: int,
    frame: int = MAV.MAV_FRAME_GLOBAL_INT,
    alt: float | None = None,
    e: float = 600.0,
    n: float = 400.0,
    vel_ned: tuple[float, float, float] = (22.0, 0.0, 0.0),
    acc_ned: tuple[float, float, float] = (0.0, -(22.0**2) / 150.0, 0.0),
) -> object:
    lat, lon, _ = h.geodetic(e, n)
    if alt is None:
        alt = h.sim.frame.alt_m + 100.0
    return MAV.MAVLink_set_position_target_global_int_message(
        0, 1, 1, frame, type_mask, round(lat * 1e7), round(lon * 1e7), alt,
        *vel_ned, *acc_ned, 0.0, 0.0,
    )  # fmt: skip


def _local_sp(h: Harness, type_mask: int, x: float, y: float, z: float) -> object:
    return MAV.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, MAV.MAV_FRAME_LOCAL_NED, type_mask, x, y, z,
        22.0, 0.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0,
    )  # fmt: skip


@pytest.mark.parametrize("frame", ["GLOBAL_INT", "GLOBAL_RELATIVE_ALT_INT", "LOCAL_NED"])
def test_path_setpoint_altitude_goes_to_the_height_hold_from_every_frame(frame: str) -> None:
    """pos_sp.alt = ref_alt - z, z from the receiver's per-frame formula (home = EKF origin)."""
    h = px4()
    if frame == "GLOBAL_INT":
        msg = _global_sp(h, 0x0C00, alt=h.sim.frame.alt_m + 130.0)  # AMSL
    elif frame == "GLOBAL_RELATIVE_ALT_INT":
        msg = _global_sp(h, 0x0C00, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, alt=130.0)
    else:
        msg = _local_sp(h, 0x0C00, 400.0, 600.0, -130.0)
    _in_offboard(h, msg)
    ap = h.autopilot()
    assert ap.last_command.endswith(" path")
    demand = ap.guided_demand(h.t_s, h.truth(), h.sim.dt_s)
    assert demand.altitude_m == pytest.approx(130.0, abs=1e-3)


def test_type_mask_chooses_auto_path_go_to_point_or_course() -> None:
    """set_control_mode_current: position + all-finite velocity = AUTO_PATH, position = AUTO."""
    h = px4()
    ap = h.autopilot()
    for mask, what in [
        (0x0C00, "path"),
        (0x0DC0, "path"),  # no acceleration: loiter_radius NaN, curvature 0
        (0x0C20, "point"),  # vz ignored: the velocity is not all finite
        (0x0DF8, "point"),
        (0x0C04, "velocity"),  # GLOBAL_INT: any of X/Y/Z ignored drops the whole position
    ]:
        h.send(_global_sp(h, mask))
        h.run(0.05)
        assert ap.last_command.endswith(" " + what), (hex(mask), ap.last_command)
    h.send(_local_sp(h, 0x0C04, 400.0, 600.0, -100.0))  # LOCAL_NED z ignored: not all finite
    h.run(0.05)
    assert ap.last_command.endswith(" velocity")


def test_refused_setpoints_are_no_proof_of_life() -> None:
    """Receiver: a position in a frame other than 5/6/11 and an acceleration with the FORCE bit
    are refused before offboard_control_mode is published: OFFBOARD stays unavailable."""
    for msg_of in (
        lambda h: _global_sp(h, 0x0C00, MAV.MAV_FRAME_GLOBAL),
        lambda h: _global_sp(h, 0x0C00, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT),
        lambda h: _global_sp(h, 0x0C00 | 0x200),
    ):
        h = px4()
        before = h.autopilot().counters["ignored_messages"]
        stream(h, msg_of(h), 3.0)
        request_offboard(h)
        h.run(1.05)
        assert h.autopilot().mode == "HOLD"
        assert h.autopilot().counters["ignored_messages"] - before == 30
    h = px4()
    h.send(_global_sp(h, 0x0DF8 | 0x200))  # FORCE without an acceleration: a plain point
    h.run(0.05)
    assert h.autopilot().last_command.endswith(" point")
    h.send(_global_sp(h, 0x0C07, MAV.MAV_FRAME_GLOBAL))  # no position: the frame is not checked
    h.run(0.05)
    assert h.autopilot().last_command.endswith(" velocity")


def test_path_setpoint_flies_the_line_and_a_male_climbs_to_its_altitude() -> None:
    male = {"profile": "px4", "model": "male", "airspeed_m_s": 20.0, "roll_limit_deg": 30.0}
    h = Harness(scenario_dict({**male, "mode": "HOLD"}))
    h.run(1.0)
    alt = h.sim.frame.alt_m + 120.0
    msg = _global_sp(
        h, 0x0C00, alt=alt, e=300.0, n=0.0, vel_ned=(20.0, 0.0, 0.0), acc_ned=(0, 0, 0)
    )
    _in_offboard(h, msg)
    for _ in range(12):
        stream(h, msg, 10.0)
    tr = h.truth()
    assert float(tr.pos_enu_m[2]) == pytest.approx(120.0, abs=1.0)
    assert float(tr.pos_enu_m[0]) == pytest.approx(300.0, abs=1.0)  # on the northbound line
    assert float(tr.vel_enu_m_s[1]) > 19.0


def _orbit(h: Harness, e: float, n: float, radius: float) -> None:
    lat, lon, _ = h.geodetic(e, n)
    h.send(h.command_int(MAV.MAV_CMD_DO_ORBIT, (radius, 0, 0, 0), lat, lon))
    h.run(0.1)


@pytest.mark.parametrize("efficiency, outside_m", [(1.0, (-0.1, 0.1)), (0.75, (1.0, 5.0))])
def test_do_orbit_in_hold_settles_on_the_circle_as_npfg_does(
    efficiency: float, outside_m: tuple[float, float]
) -> None:
    # NPFG has no integral: an airframe that turns 0.75 of what it is asked settles outside,
    # where the track-error feedback asks the rest (PX4 SITL, efficiency ~1: 0.7 m RMS)
    h = px4(turn_efficiency=efficiency)
    _orbit(h, 300.0, -200.0, 150.0)
    assert h.acks(MAV.MAV_CMD_DO_ORBIT) == [MAV.MAV_RESULT_ACCEPTED]
    track(h, 300.0)
    pts = track(h, 60.0)
    err = radii_about(pts, (300.0, -200.0)) - 150.0
    assert outside_m[0] <= float(np.mean(err)) <= outside_m[1]
    assert float(np.std(err)) < 0.5
    assert angular_momentum_sign(pts, (300.0, -200.0)) == -1.0  # positive radius: clockwise


def test_do_orbit_negative_radius_is_counter_clockwise_and_resending_recentres() -> None:
    h = px4()
    _orbit(h, 0.0, 300.0, -120.0)
    track(h, 120.0)
    assert angular_momentum_sign(track(h, 30.0), (0.0, 300.0)) == 1.0
    _orbit(h, 500.0, 300.0, -120.0)
    track(h, 200.0)
    r = radii_about(track(h, 40.0), (500.0, 300.0))
    assert float(np.mean(r)) == pytest.approx(120.0, abs=2.0)


def test_do_orbit_outside_hold_is_rejected_and_changes_nothing() -> None:
    h = px4(mode="POSCTL")
    before = h.autopilot().mode
    _orbit(h, 0.0, 300.0, 100.0)
    assert h.acks(MAV.MAV_CMD_DO_ORBIT) == [MAV.MAV_RESULT_TEMPORARILY_REJECTED]
    assert h.autopilot().mode == before
    assert h.truth().roll_rad == 0.0


def test_scripted_pilot_mode_change_takes_the_vehicle_out_of_offboard_and_rtl_flies_home() -> None:
    h = Harness(
        scenario_dict(
            hale_vehicle("px4", turn_efficiency=1.0, start_lat_deg=-35.3560),  # ~800 m north
            faults={"mode_changes": [{"t_s": 6.0, "sysid": 1, "mode": "POSCTL"}]},
        )
    )
    h.run(1.0)
    _in_offboard(h, rates_sp(0.0))
    assert h.t_s < 6.0
    stream(h, rates_sp(0.0), 7.2 - h.t_s)  # the companion keeps streaming through the switch
    assert h.autopilot().mode == "POSCTL"  # the pilot wins; setpoints no longer fly the plane
    assert h.heartbeat().custom_mode == custom_mode_of(*MODE_CODES["POSCTL"])
    h.send(h.command_long(MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH))
    h.run(1.05)
    assert h.acks(MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH) == [MAV.MAV_RESULT_ACCEPTED]
    assert h.heartbeat().custom_mode == custom_mode_of(*MODE_CODES["RTL"])
    start_m = float(np.hypot(*h.truth().pos_enu_m[:2]))
    assert start_m > 600.0
    r = radii_about(track(h, 240.0)[-300:], (0.0, 0.0))  # the last minute: loitering over home
    assert float(np.sqrt(np.mean((r - 80.0) ** 2))) < 5.0  # NAV_LOITER_RAD default


def test_the_position_controller_roll_slew_starts_from_the_roll_flown_and_carries_over() -> None:
    """Run()'s roll slew: forced to the roll flown while no position control runs (attitude or
    rate setpoints, manual modes), carried over between the path and the loiter (HOLD)."""
    h = px4()
    ap = h.autopilot()
    step = math.radians(90.0) * 0.02  # FW_PN_R_SLEW_MAX over one 50 Hz period
    rates = rates_sp(0.15)
    _in_offboard(h, rates)
    stream(h, rates, 3.0)
    assert ap.mode == "OFFBOARD" and not ap._position_control  # rates: no slew
    roll = h.truth().roll_rad
    assert abs(roll) > 0.2
    assert ap.position_roll(roll + 1.0, h.truth(), 0.02) == pytest.approx(roll + step)
    assert ap.position_roll(roll - 1.0, h.truth(), 0.02) == pytest.approx(roll)  # slewing
    # a path, then its loss: HOLD's loiter takes the slew over, the value carried
    path = _global_sp(h, 0x0C00)
    for _ in range(3):
        stream(h, path, 1.0)
    assert h.autopilot().mode == "OFFBOARD" and ap._position_control
    forced: list[float] = []
    force = ap._roll_slew.set_forced_value
    ap._roll_slew.set_forced_value = lambda v: (forced.append(v), force(v))
    h.run(2.0)  # COM_OF_LOSS_T without a setpoint: HOLD
    assert ap.mode == "HOLD" and ap._position_control
    assert forced == []  # never reset: from the path to the loiter the slew runs on
    ap.pilot_mode("STABILIZED", h.t_s, h.truth())
    h.run(0.1)
    assert not ap._position_control  # a manual mode: the next position control starts afresh
