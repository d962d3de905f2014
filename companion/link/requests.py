"""What the daemon asks of the autopilot, and its own HEARTBEAT.

docs/design.md "Identity on the link".

Streams are asked for one message at a time with MAV_CMD_SET_MESSAGE_INTERVAL (both firmwares;
ArduPilot since its GCS_MAVLink commit ef46acda71 of May 2018). Not with ArduPilot's
REQUEST_DATA_STREAM: a group's rate is every message of the group
(``GCS_MAVLINK::initialise_message_intervals_for_stream``), and real ArduPlane SITL, asked for
POSITION, EXTRA1 and EXTRA2 at the step rate, sent 8.7 messages per step (AHRS2, SIMSTATE,
LOCAL_POSITION_NED, AOA_SSA, ESC_TELEMETRY_1_TO_4 besides ours), each one parsed. These,
HOME_POSITION requests and the heartbeat are the only non-setpoint messages the daemon sends: it
never arms, never changes modes, never sends PARAM_SET.
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.link.guard import MAV_CMD_REQUEST_MESSAGE, MAV_CMD_SET_MESSAGE_INTERVAL

MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4

MSG_ATTITUDE = 30
MSG_ATTITUDE_QUATERNION = 31
MSG_GLOBAL_POSITION_INT = 33
MSG_VFR_HUD = 74
MSG_HOME_POSITION = 242

# The airspeed joins each position report as the latest one: it changes slowly (a fixed-wing
# cruise) and feeds the wind fit and the envelope's airspeed check, not the step's geometry.
# Asked at the step rate it was a third of the messages parsed (issue 12 §4).
AIRSPEED_RATE_HZ = 10.0


def heartbeat_message() -> Any:
    """HEARTBEAT of an onboard controller: MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID."""
    return mav2.MAVLink_heartbeat_message(
        MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE, 3
    )


def _command_long(target: tuple[int, int], command: int, *params: float) -> Any:
    p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
    return mav2.MAVLink_command_long_message(target[0], target[1], command, 0, *p)


def airspeed_rate_hz(rate_hz: float) -> float:
    """VFR_HUD's rate for a step rate: at most ``AIRSPEED_RATE_HZ``."""
    return min(rate_hz, AIRSPEED_RATE_HZ)


def stream_requests(target: tuple[int, int], rate_hz: float, *, home: bool = True) -> list[Any]:
    """Ask for position and attitude at ``rate_hz``, airspeed (VFR_HUD) at
    ``airspeed_rate_hz(rate_hz)`` and (``home``) HOME_POSITION at 0.5 Hz and once now."""
    if not rate_hz > 0.0:
        raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
    rates = (
        (MSG_GLOBAL_POSITION_INT, rate_hz),
        (MSG_ATTITUDE, rate_hz),
        (MSG_VFR_HUD, airspeed_rate_hz(rate_hz)),
    )
    msgs = [
        _command_long(target, MAV_CMD_SET_MESSAGE_INTERVAL, float(mid), float(round(1e6 / hz)))
        for mid, hz in rates
    ]
    if home:
        msgs.append(
            _command_long(target, MAV_CMD_SET_MESSAGE_INTERVAL, float(MSG_HOME_POSITION), 2e6)
        )
        msgs.append(_command_long(target, MAV_CMD_REQUEST_MESSAGE, float(MSG_HOME_POSITION)))
    return msgs
