"""The daemon's stream requests (link/requests.py) as the autopilots take them: position and
attitude at the step rate, the airspeed at most at AIRSPEED_RATE_HZ (issue 12 §4), one message
at a time. No REQUEST_DATA_STREAM: on ArduPilot a group's rate is every message of the group
(real ArduPlane SITL sent 8.7 messages per step for POSITION, EXTRA1 and EXTRA2 at the rate)."""

from __future__ import annotations

import pytest

from companion.link.requests import AIRSPEED_RATE_HZ, airspeed_rate_hz, stream_requests
from tests.sitl.conftest import MAV, Harness, hale_vehicle, scenario_dict


def test_airspeed_rate_is_capped_not_raised() -> None:
    assert airspeed_rate_hz(50.0) == AIRSPEED_RATE_HZ == 10.0
    assert airspeed_rate_hz(4.0) == 4.0
    with pytest.raises(ValueError, match="rate_hz"):
        stream_requests((1, 1), 0.0)


@pytest.mark.parametrize("profile", ["ardupilot", "px4"])
def test_the_autopilot_streams_what_the_daemon_asks_for_and_no_more(profile: str) -> None:
    h = Harness(scenario_dict(hale_vehicle(profile)))
    h.run(1.0)
    msgs = stream_requests((1, 1), 40.0)  # ArduPlane's fastest at SCHED_LOOP_RATE 50
    assert {m.get_type() for m in msgs} == {"COMMAND_LONG"}
    for m in msgs:
        h.send(m)
    h.run(0.1)
    t0 = h.t_s
    h.run(10.0)
    names = ("GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "LOCAL_POSITION_NED", "AHRS2")
    count = {n: len(h.messages(n, since_s=t0 + 1e-6)) for n in names}
    defaults = h.autopilot().default_rates_hz
    # ArduPilot's group neighbours of ours (POSITION: LOCAL_POSITION_NED; EXTRA1: AHRS2) stay
    # at their defaults (PX4 sends no AHRS2)
    assert count == {
        "GLOBAL_POSITION_INT": 400,
        "ATTITUDE": 400,
        "VFR_HUD": 100,
        "LOCAL_POSITION_NED": pytest.approx(10 * defaults.get("LOCAL_POSITION_NED", 0.0), abs=1),
        "AHRS2": pytest.approx(10 * defaults.get("AHRS2", 0.0), abs=1),
    }
    assert (count["AHRS2"] > 0) == (profile == "ardupilot")


def test_a_stream_group_request_raises_its_neighbours_too() -> None:
    """Why the daemon sends no REQUEST_DATA_STREAM: ArduPilot (and the stub) set every message
    of the group (GCS_MAVLINK::initialise_message_intervals_for_stream)."""
    h = Harness(scenario_dict(hale_vehicle("ardupilot")))
    h.run(1.0)
    for group in (MAV.MAV_DATA_STREAM_POSITION, MAV.MAV_DATA_STREAM_EXTRA1):
        h.send(MAV.MAVLink_request_data_stream_message(1, 1, group, 50, 1))
    h.run(0.1)
    t0 = h.t_s
    h.run(2.0)
    for name in ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE", "AHRS2"):
        assert len(h.messages(name, since_s=t0 + 1e-6)) == 100, name
