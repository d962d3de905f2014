"""Scenario vehicle faults (issue 13): parsing, and what each does to the airframe and link."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from sitl_stub.faults import VehicleFaults
from sitl_stub.mav import MAV
from sitl_stub.scenario import ScenarioError, VehicleSpec, parse_scenario
from sitl_stub.vehicles import HaleVehicle

V = 20.0


def _scenario(*faults: dict[str, Any], model: str = "hale", profile: str = "ardupilot") -> Any:
    return parse_scenario(
        {"duration_s": 100, "vehicles": [{"profile": profile, "model": model}],
         "faults": {"vehicle_faults": list(faults)}}
    )  # fmt: skip


def test_parsing_defaults_ranges_and_refusals() -> None:
    s = _scenario(
        {"kind": "thrust_loss", "sysid": 1, "start_s": 10},
        {"kind": "roll_stuck", "sysid": 1, "start_s": 5, "end_s": 6, "value": 10},
    )
    a, b = s.faults.vehicle_faults
    assert (a.kind, a.start_s, a.end_s, a.value) == ("thrust_loss", 10.0, 100.0, 0.0)
    assert b.value == pytest.approx(math.radians(10.0))
    assert math.isnan(_scenario({"kind": "roll_stuck", "sysid": 1, "start_s": 1}).faults
                      .vehicle_faults[0].value)  # fmt: skip
    bad = [
        ({"kind": "bogus", "sysid": 1, "start_s": 1}, "kind"),
        ({"kind": "turn_efficiency", "sysid": 1, "start_s": 1}, "value is required"),
        ({"kind": "roll_reversed", "sysid": 1, "start_s": 1, "value": 1}, "takes no value"),
        ({"kind": "thrust_loss", "sysid": 1, "start_s": 5, "end_s": 4}, "end_s"),
        ({"kind": "thrust_loss", "sysid": 3, "start_s": 1}, "sysid"),
    ]
    for item, needle in bad:
        with pytest.raises(ScenarioError, match=needle):
            _scenario(item)
    with pytest.raises(ScenarioError, match="model male"):
        _scenario({"kind": "roll_reversed", "sysid": 1, "start_s": 1}, model="male")
    with pytest.raises(ScenarioError, match=r"px4 vehicle only.*vehicle 1 is ardupilot"):
        _scenario({"kind": "attitude_setpoint_nan", "sysid": 1, "start_s": 1})


def _fly(v: HaleVehicle, seconds: float, bank: float, faults: dict[str, float]) -> None:
    for _ in range(round(seconds * 50)):
        v.set_faults(faults)
        v.step(0.02, np.zeros(3), bank_cmd_rad=bank)


def _hale() -> HaleVehicle:
    return HaleVehicle(VehicleSpec(airspeed_m_s=V, roll_limit_deg=45.0, r_min_m=60.0))


def test_roll_faults_and_turn_efficiency() -> None:
    bank = math.radians(20.0)
    v = _hale()
    _fly(v, 2.0, bank, {"roll_reversed": 0.0})
    assert v.truth().roll_rad == pytest.approx(-bank)
    v = _hale()
    _fly(v, 2.0, bank, {})
    _fly(v, 2.0, -bank, {"roll_stuck": math.nan})  # stuck where it was
    assert v.truth().roll_rad == pytest.approx(bank)
    _fly(v, 2.0, -bank, {})  # released
    assert v.truth().roll_rad == pytest.approx(-bank)
    v = _hale()
    _fly(v, 1.0, bank, {"turn_efficiency": 0.4})
    w = v.truth().turn_rate_rad_s
    assert w == pytest.approx(-0.4 * 9.80665 * math.tan(bank) / V)


def test_attitude_setpoint_nan_holds_the_bank_and_sends_a_nan_q() -> None:
    bank = math.radians(20.0)
    v = _hale()
    _fly(v, 2.0, bank, {})
    _fly(v, 2.0, -bank, {"attitude_setpoint_nan": 0.0})  # PX4 kept its HOLD bank
    assert v.truth().roll_rad == pytest.approx(bank)
    _fly(v, 2.0, -bank, {})
    assert v.truth().roll_rad == pytest.approx(-bank)
    s = _scenario({"kind": "attitude_setpoint_nan", "sysid": 1, "start_s": 10}, profile="px4")
    f = VehicleFaults(s.faults, 1)
    att_sp = MAV.MAVLink_attitude_target_message(1234, 0, [1, 0, 0, 0], 0.1, 0.2, 0.3, 0.5)
    att = MAV.MAVLink_attitude_message(0, 0, 0, 0, 0, 0, 0)
    assert f.outgoing(5.0, [att_sp, att]) == [att_sp, att]
    nan_sp, kept = f.outgoing(15.0, [att_sp, att])
    assert kept is att and all(math.isnan(c) for c in nan_sp.q)
    assert (nan_sp.time_boot_ms, nan_sp.body_yaw_rate, nan_sp.thrust) == (1234, 0.3, 0.5)


def test_thrust_loss_trades_airspeed_and_height() -> None:
    v = _hale()
    _fly(v, 10.0, 0.0, {"thrust_loss": 0.0})
    tr = v.truth()
    assert tr.airspeed_m_s < 0.85 * V and tr.pos_enu_m[2] < 95.0
    v = _hale()
    _fly(v, 10.0, 0.0, {})
    assert v.truth().airspeed_m_s == pytest.approx(V) and v.truth().pos_enu_m[2] == pytest.approx(
        100.0
    )


def test_ignore_setpoints_and_telemetry_stop_filter_the_link() -> None:
    s = _scenario({"kind": "ignore_setpoints", "sysid": 1, "start_s": 10, "end_s": 20},
                  {"kind": "telemetry_stop", "sysid": 1, "start_s": 30, "end_s": 40})  # fmt: skip
    f = VehicleFaults(s.faults, 1)
    sp = MAV.MAVLink_set_attitude_target_message(0, 1, 1, 0xC6, [1, 0, 0, 0], 0, 0, 0, 0)
    repo = MAV.MAVLink_command_int_message(1, 1, 0, 192, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    arm = MAV.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    assert f.incoming(5.0, [sp, repo, arm]) == [sp, repo, arm]
    assert f.incoming(15.0, [sp, repo, arm]) == [arm]
    hb = MAV.MAVLink_heartbeat_message(1, 3, 0, 0, 4, 3)
    att = MAV.MAVLink_attitude_message(0, 0, 0, 0, 0, 0, 0)
    assert f.outgoing(35.0, [hb, att]) == [hb] and f.outgoing(45.0, [hb, att]) == [hb, att]
