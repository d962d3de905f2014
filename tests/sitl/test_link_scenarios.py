"""Every example scenario runs through the autopilots and the link; MALE airframes fly them too."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sitl_stub.runner import Simulation
from sitl_stub.scenario import load_scenario
from tests.sitl.conftest import MAV, Harness, radii_about, scenario_dict, track

pytestmark = pytest.mark.timeout(60)

SCENARIOS = sorted((Path(__file__).resolve().parents[2] / "configs" / "scenarios").glob("*.yaml"))


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_example_scenario_streams_each_vehicle_under_its_own_id(path: Path) -> None:
    scenario = load_scenario(path)
    sim = Simulation(scenario)
    parser = MAV.MAVLink(None)
    seen: dict[int, set[int]] = {}
    for _ in range(round(15.0 / sim.dt_s)):
        for sysid, frames in sim.step().items():
            for frame in frames:
                for msg in parser.parse_buffer(frame) or []:
                    if msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == sysid:
                        seen.setdefault(sysid, set()).add(msg.autopilot)
    for spec in scenario.vehicles:
        want = MAV.MAV_AUTOPILOT_PX4 if spec.profile == "px4" else MAV.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert seen[spec.sysid] == {want}
        truth = sim.vehicle(spec.sysid).truth
        assert np.all(np.isfinite(truth.pos_enu_m))


def male(profile: str, mode: str) -> Harness:
    v = {
        "profile": profile,
        "model": "male",
        "airspeed_m_s": 20.0,
        "roll_limit_deg": 30.0,
        "r_min_m": 80.0,
        "body_rate_limits_rad_s": [0.5, 0.2, 0.3],
        "mode": mode,
    }
    h = Harness(scenario_dict(v))
    h.run(1.0)
    return h


def test_male_airframe_holds_the_px4_orbit_and_its_altitude() -> None:
    h = male("px4", "HOLD")
    lat, lon, _ = h.geodetic(0.0, 400.0)
    h.send(h.command_int(MAV.MAV_CMD_DO_ORBIT, (150.0, 0, 0, 0), lat, lon))
    track(h, 300.0)
    r = radii_about(track(h, 60.0), (0.0, 400.0))
    assert float(np.sqrt(np.mean((r - 150.0) ** 2))) < 3.0
    assert float(h.truth().pos_enu_m[2]) == pytest.approx(100.0, abs=3.0)


def test_male_airframe_takes_ardupilot_attitude_targets() -> None:
    h = male("ardupilot", "GUIDED")
    roll = math.radians(20.0)
    q = [math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]
    for _ in range(50):
        h.send(MAV.MAVLink_set_attitude_target_message(0, 1, 1, 0, q, 0, 0, 0, 0.5))
        h.run(0.1, decode=False)
    assert h.truth().roll_rad == pytest.approx(roll, abs=math.radians(1.0))
    assert h.truth().turn_rate_rad_s < 0.0  # right bank turns right


def test_male_airframe_takes_px4_body_rates_directly() -> None:
    h = male("px4", "HOLD")
    sp = MAV.MAVLink_set_attitude_target_message(0, 1, 1, 0x80, [1, 0, 0, 0], 0.1, 0.0, 0.0, 0.5)
    for _ in range(30):
        h.send(sp)
        h.run(0.1, decode=False)
    h.send(h.command_long(MAV.MAV_CMD_DO_SET_MODE, 1, 6, 0))
    h.send(sp)
    h.run(0.1, decode=False)
    assert h.autopilot().mode == "OFFBOARD"
    np.testing.assert_allclose(h.truth().body_rates_flu_rad_s, [0.1, 0.0, 0.0])
