"""The guard on outgoing messages: the forbid-list (issue 6) and the allow-list (issue 11)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.core_types import (
    LoiterSetpoint,
    PathSetpoint,
    RateSetpoint,
    StatusText,
    SupervisionState,
    VehicleSample,
    WaypointSetpoint,
)
from companion.geometry.geodesy import LocalFrame
from companion.link.encode import SetpointEncoder, named_value_message, statustext_messages
from companion.link.guard import (
    STYLES,
    ForbiddenMessage,
    allowed_types,
    check_outgoing,
    not_allowed_reason,
)
from companion.link.requests import heartbeat_message, stream_requests

from .helpers import wire

FRAME = LocalFrame(47.0, 8.0, 500.0)
VEHICLE = VehicleSample(
    t_s=1.0,
    pos_enu_m=np.array([0.0, 0.0, 100.0]),
    vel_enu_m_s=np.array([20.0, 0.0, 0.0]),
    heading_rad=0.0,
    airspeed_m_s=20.0,
    body_to_enu=np.eye(3),
)
# What encode.SetpointEncoder can be asked to send in each style (the tracker's setpoint and
# the HOLD loiter every style may fall back to).
SETPOINTS: dict[str, list[Any]] = {
    "rates": [RateSetpoint(0.1), RateSetpoint(0.1, np.array([0.0, 0.01, 0.1]))],
    "waypoints": [WaypointSetpoint(np.array([100.0, 50.0, 100.0]))],
    "path": [PathSetpoint(np.zeros(3), np.array([20.0, 0, 0]), np.array([0, 5.0, 0]))],
    "autopilot-loiter": [],
}
HOLD = LoiterSetpoint(np.array([300.0, 250.0, 100.0]), 80.0, True)
COMBOS = [
    ("ardupilot", "rates"),
    ("ardupilot", "waypoints"),
    ("ardupilot", "autopilot-loiter"),
    ("px4", "path"),
    ("px4", "autopilot-loiter"),
    ("px4", "rates"),  # not a shipped config, but the encoder writes it (real_sitl tests)
    ("px4", "waypoints"),
]


def everything_sent(profile: str, style: str, waypoint_message: str = "do_reposition") -> list[Any]:
    """Every message the daemon's send paths produce for ``profile`` / ``style``."""
    enc = SetpointEncoder(
        profile=profile, style=style, frame=FRAME, target_system=1, target_component=1,
        airspeed_m_s=20.0, ardupilot_waypoint_message=waypoint_message,
    )  # fmt: skip
    out: list[Any] = [heartbeat_message(), *stream_requests((1, 1), 20.0)]
    out += statustext_messages(StatusText(4, "disengaged: mode changed by pilot " * 3))
    out.append(named_value_message("radial_err", 1.5, 10))
    for i, sp in enumerate([*SETPOINTS[style], HOLD]):
        enc.reset()
        out += enc.encode(
            sp, state=SupervisionState.TRACKING, t_s=10.0 * i, time_boot_ms=i, vehicle=VEHICLE
        )
    out += enc.proof_of_life(time_boot_ms=5, vehicle=VEHICLE)
    return [wire(m, sysid=1, compid=191) for m in out]


@pytest.mark.parametrize(("profile", "style"), COMBOS)
def test_everything_the_daemon_sends_is_allowed(profile: str, style: str) -> None:
    sent = everything_sent(profile, style)
    for m in sent:
        check_outgoing(m, profile, style)
        check_outgoing(m)  # and in the union over profiles
    types = {m.get_type() for m in sent}
    assert types <= allowed_types(profile, style)
    assert {"HEARTBEAT", "COMMAND_LONG", "STATUSTEXT", "NAMED_VALUE_FLOAT"} <= types


def test_mission_item_int_waypoints_are_allowed() -> None:
    for m in everything_sent("ardupilot", "waypoints", "mission_item_int"):
        check_outgoing(m, "ardupilot", "waypoints")


def _cmd_long(command: int) -> Any:
    return mav2.MAVLink_command_long_message(1, 1, command, 0, 0, 0, 0, 0, 0, 0, 0)


def _cmd_int(command: int) -> Any:
    return mav2.MAVLink_command_int_message(1, 1, 0, command, 0, 0, 80.0, 0, 0, 0, 1, 1, 100.0)


@pytest.mark.parametrize(
    ("msg", "profile", "style", "why"),
    [
        (mav2.MAVLink_param_request_read_message(1, 1, b"FOO", -1), None, None, "PARAM_REQUEST"),
        (mav2.MAVLink_mission_count_message(1, 1, 3, 0), None, None, "MISSION_COUNT"),
        (_cmd_long(20), None, None, "command 20"),  # NAV_RETURN_TO_LAUNCH
        (_cmd_long(246), None, None, "command 246"),  # PREFLIGHT_REBOOT_SHUTDOWN
        (_cmd_int(34), "ardupilot", "autopilot-loiter", "command 34"),  # DO_ORBIT on ArduPlane
        (_cmd_int(192), "px4", "autopilot-loiter", "command 192"),  # DO_REPOSITION on PX4
        (_cmd_int(21), None, None, "command 21"),  # NAV_LAND
        (
            mav2.MAVLink_mission_item_int_message(1, 1, 0, 0, 16, 0, 0, 0, 0, 0, 0, 1, 1, 100, 0),
            "ardupilot",
            "waypoints",
            "current=0",
        ),
        (
            mav2.MAVLink_set_attitude_target_message(0, 1, 1, 0xC6, [1.0, 0, 0, 0], 0, 0, 0, 0),
            "ardupilot",
            "autopilot-loiter",
            "SET_ATTITUDE_TARGET",
        ),
        (
            mav2.MAVLink_request_data_stream_message(1, 1, 6, 10, 1),
            "ardupilot",
            "rates",
            "REQUEST_DATA_STREAM",
        ),
    ],
)
def test_outside_the_allow_list_is_refused(
    msg: Any, profile: str | None, style: str | None, why: str
) -> None:
    reason = not_allowed_reason(msg, profile, style)
    assert reason is not None and why in reason
    with pytest.raises(ForbiddenMessage, match=why):
        check_outgoing(msg, profile, style)


def test_the_forbid_list_wins_over_the_allow_list() -> None:
    arm = _cmd_long(400)
    change_mode = mav2.MAVLink_command_int_message(1, 1, 0, 192, 0, 0, -1, 1, 0, 0, 1, 1, 100)
    for m in (arm, change_mode):
        with pytest.raises(ForbiddenMessage, match=r"never sent|CHANGE_MODE"):
            check_outgoing(m, "ardupilot", "waypoints")


def test_allow_lists_differ_where_the_profile_matters() -> None:
    # REQUEST_DATA_STREAM raises a whole ArduPilot stream group: never sent (requests.py)
    assert "REQUEST_DATA_STREAM" not in allowed_types()
    assert "SET_ATTITUDE_TARGET" not in allowed_types("px4", "path")
    assert "COMMAND_INT" not in allowed_types("px4", "path")
    union = allowed_types()
    assert all(allowed_types(p, s) <= union for p in ("ardupilot", "px4") for s in STYLES)


def test_unknown_profile_or_style_is_named() -> None:
    with pytest.raises(ValueError, match="'inav'"):
        allowed_types("inav", "rates")
    with pytest.raises(ValueError, match="'orbit'"):
        allowed_types("px4", "orbit")


def test_the_connection_refuses_a_message_outside_the_allow_list() -> None:
    from companion.link.connection import MavConnection

    conn = MavConnection("udpout:127.0.0.1:9", source_system=1, source_component=191)
    try:
        with pytest.raises(ForbiddenMessage, match="MISSION_CLEAR_ALL"):
            conn.send(mav2.MAVLink_mission_clear_all_message(1, 1, 0))
        assert conn.sent == 0
        assert conn.send(heartbeat_message())  # to the discard port
        assert conn.sent == 1
    finally:
        conn.close()
