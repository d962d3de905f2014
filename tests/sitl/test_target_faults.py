"""Target teleports and bad-field windows (issue 11 "Faults it survives"): what the stub sends."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from sitl_stub.scenario import ScenarioError, parse_scenario
from tests.sitl.conftest import Harness, hale_vehicle, scenario_dict

_TARGET = {
    "sysid": 2,
    "rate_hz": 5,
    "pos_noise_std_m": 0.0,
    "vel_noise_std_m_s": 0.0,
    "motion": {"kind": "stationary"},
}


def _harness(faults: dict[str, Any]) -> Harness:
    return Harness(
        scenario_dict(hale_vehicle("ardupilot"), duration_s=60.0, target=_TARGET, faults=faults)
    )


def _target_positions(h: Harness, since_s: float = -1.0) -> list[tuple[int, int]]:
    msgs = [m for t, m in h.received if t >= since_s and m.get_srcSystem() == 2]
    return [(m.lat, m.lon) for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]


def test_a_teleport_moves_the_truth_and_the_reports_and_stays() -> None:
    h = _harness({"target_teleports": [{"t_s": 5.0, "east_m": 300.0, "north_m": -400.0}]})
    h.run(4.9)
    before = h.sim.target_truth()
    assert before is not None
    h.run(5.0)
    after = h.sim.target_truth()
    assert after is not None
    np.testing.assert_allclose(after.pos_enu_m - before.pos_enu_m, [300.0, -400.0, 0.0])
    lat0, lon0 = _target_positions(h)[0]
    lat1, lon1 = _target_positions(h, since_s=6.0)[-1]
    d_north = (lat1 - lat0) * 1e-7 * math.pi / 180.0 * 6_378_137.0
    assert d_north == pytest.approx(-400.0, abs=2.0)  # 500 m in all
    assert lon1 > lon0


def test_bad_fields_follow_every_state_message_with_a_poisoned_copy_inside_the_window() -> None:
    h = _harness({"bad_fields": [[2.0, 4.0]]})
    h.run(6.0)
    inside = [m for t, m in h.received if 2.0 <= t < 4.0]
    outside = [m for t, m in h.received if t < 2.0 or t >= 4.1]

    def poisoned(m: Any) -> bool:
        kind = m.get_type()
        if kind == "GLOBAL_POSITION_INT":
            return (m.lat == 0 and m.lon == 0) or abs(m.lat) > 900_000_000
        if kind == "ATTITUDE":
            return not (math.isfinite(m.roll) and math.isfinite(m.yaw))
        if kind == "VFR_HUD":
            return not math.isfinite(m.airspeed)
        return False

    assert not any(poisoned(m) for m in outside)
    for kind, sysid in (("GLOBAL_POSITION_INT", 1), ("GLOBAL_POSITION_INT", 2), ("ATTITUDE", 1),
                        ("VFR_HUD", 1)):  # fmt: skip
        msgs = [m for m in inside if m.get_type() == kind and m.get_srcSystem() == sysid]
        bad = [m for m in msgs if poisoned(m)]
        assert msgs and len(bad) == len(msgs) // 2, (kind, sysid, len(bad), len(msgs))
    assert h.sim.bad_fields.injected > 0


@pytest.mark.parametrize(
    ("faults", "path"),
    [
        ({"target_teleports": [{"t_s": 99.0}]}, "faults.target_teleports[0].t_s"),
        ({"target_teleports": [{"t_s": 1.0, "up_m": 3}]}, "faults.target_teleports[0].up_m"),
        ({"bad_fields": [[5, 2]]}, "faults.bad_fields"),
    ],
)
def test_bad_fault_entries_are_refused_by_path(faults: dict[str, Any], path: str) -> None:
    data = scenario_dict(hale_vehicle("ardupilot"), duration_s=60.0, target=_TARGET, faults=faults)
    with pytest.raises(ScenarioError, match=path.replace("[", r"\[").replace("]", r"\]")):
        parse_scenario(data)
