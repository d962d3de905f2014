"""PX4 profile: ATTITUDE_TARGET is stamped with the last setpoint's time, as PX4 sends it.

PX4's MavlinkStreamAttitudeTarget (src/modules/mavlink/streams/ATTITUDE_TARGET.hpp) sends
``att_sp.timestamp / 1000`` and, with no new attitude setpoint for 500 ms, the last one again
(zeroed if none): on v1.16 SITL 59,004 ms while ATTITUDE was past 60,104 ms.
"""

from __future__ import annotations

import pytest

from tests.sitl.conftest import MAV, Harness, hale_vehicle, scenario_dict

pytestmark = pytest.mark.timeout(60)


def stamps(h: Harness, since_s: float, until_s: float) -> set[int]:
    return {
        m.time_boot_ms
        for t, m in h.received
        if m.get_type() == "ATTITUDE_TARGET" and since_s < t <= until_s
    }


def test_attitude_target_carries_the_last_setpoint_time_frozen_between_setpoints() -> None:
    h = Harness(scenario_dict(hale_vehicle("px4")))
    h.run(10.0)
    assert len(h.messages("ATTITUDE_TARGET")) == pytest.approx(100, abs=1)  # 10 Hz
    assert stamps(h, 0.0, 10.0) == {0}  # no setpoint yet
    rates = MAV.MAVLink_set_attitude_target_message(0, 1, 1, 0x80, [1, 0, 0, 0], 0.0, 0.0, 0.0, 0.5)
    h.send(rates)  # handled at the next step, boot time 10.0 s
    h.run(10.02)
    (frozen,) = stamps(h, 10.5, 20.02)
    assert frozen == pytest.approx(10_000, abs=20)
    assert h.messages("ATTITUDE")[-1].time_boot_ms > frozen + 9_000
    lat, lon, _ = h.geodetic(300.0, 400.0)
    point = MAV.MAVLink_set_position_target_global_int_message(
        0, 1, 1, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0x0FF8,
        round(lat * 1e7), round(lon * 1e7), 100.0, *[0.0] * 8,
    )  # fmt: skip
    h.send(point)  # a position setpoint counts too
    h.run(5.0)
    (later,) = stamps(h, 20.6, h.t_s)
    assert later == pytest.approx(20_020, abs=20)


def test_attitude_target_stamp_restarts_at_zero_after_a_reboot() -> None:
    data = scenario_dict(hale_vehicle("px4"), faults={"reboots": [{"t_s": 10.0, "sysid": 1}]})
    h = Harness(data)
    h.run(5.0)
    h.send(MAV.MAVLink_set_attitude_target_message(0, 1, 1, 0x80, [1, 0, 0, 0], 0, 0, 0, 0.5))
    h.run(10.0)
    (before,) = stamps(h, 5.5, 10.0)
    assert before == pytest.approx(5_000, abs=20)
    assert stamps(h, 12.0, 15.0) == {0}
