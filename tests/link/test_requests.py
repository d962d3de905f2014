"""The daemon's stream requests (link/requests.py) as the autopilots take them: position and
attitude at the step rate, the airspeed at most at AIRSPEED_RATE_HZ (issue 12 §4), also on
ArduPilot, whose REQUEST_DATA_STREAM resets each message of its group to the group's rate."""

from __future__ import annotations

import pytest

from companion.link.requests import AIRSPEED_RATE_HZ, airspeed_rate_hz, stream_requests
from tests.sitl.conftest import Harness, hale_vehicle, scenario_dict


def test_airspeed_rate_is_capped_not_raised() -> None:
    assert airspeed_rate_hz(50.0) == AIRSPEED_RATE_HZ == 10.0
    assert airspeed_rate_hz(4.0) == 4.0
    with pytest.raises(ValueError, match="rate_hz"):
        stream_requests("px4", (1, 1), 0.0)


@pytest.mark.parametrize("profile", ["ardupilot", "px4"])
def test_the_autopilot_streams_what_the_daemon_asks_for(profile: str) -> None:
    h = Harness(scenario_dict(hale_vehicle(profile)))
    h.run(1.0)
    msgs = stream_requests(profile, (1, 1), 50.0)
    # the ArduPilot groups come after the intervals, as the daemon sends them
    assert [m.get_type() for m in msgs][-3:] == (
        ["REQUEST_DATA_STREAM"] * 3 if profile == "ardupilot" else ["COMMAND_LONG"] * 3
    )
    for m in msgs:
        h.send(m)
    h.run(0.1)
    t0 = h.t_s
    h.run(10.0)
    count = {
        n: len(h.messages(n, since_s=t0 + 1e-6))
        for n in ("GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD")
    }
    assert count == {"GLOBAL_POSITION_INT": 500, "ATTITUDE": 500, "VFR_HUD": 100}
