"""Link-level behaviour shared by both profiles: streams, TIMESYNC, reboot, faults, bad input."""

from __future__ import annotations

import math
import select
import socket

import numpy as np
import pytest

from sitl_stub import mav
from sitl_stub.autopilot.streams import Streams
from sitl_stub.autopilot.wgs84 import LocalFrame
from sitl_stub.geo import Origin, enu_to_geodetic, geodetic_to_enu
from sitl_stub.mav import Link, open_endpoint
from sitl_stub.runner import Simulation
from sitl_stub.scenario import parse_scenario
from tests.sitl.conftest import MAV, Harness, hale_vehicle, scenario_dict, wrap_deg

pytestmark = pytest.mark.timeout(60)


@pytest.mark.parametrize("profile", ["ardupilot", "px4"])
def test_set_message_interval_sets_stops_and_restores_a_stream(profile: str) -> None:
    h = Harness(scenario_dict(hale_vehicle(profile)))
    h.run(1.0)
    h.send(h.command_long(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 25000))  # ATTITUDE at 40 Hz
    h.run(0.02)
    t0 = h.t_s
    h.run(10.0)
    assert len(h.messages("ATTITUDE", since_s=t0 + 1e-6)) == 400
    h.send(h.command_long(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 30, -1))
    h.run(0.02)
    t1 = h.t_s
    h.run(2.0)
    assert h.messages("ATTITUDE", since_s=t1 + 1e-6) == []
    h.send(h.command_long(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 0))
    h.send(h.command_long(MAV.MAV_CMD_GET_MESSAGE_INTERVAL, 30))
    h.run(0.02)
    t2 = h.t_s
    h.run(10.0)
    default_hz = h.autopilot().default_rates_hz["ATTITUDE"]
    assert len(h.messages("ATTITUDE", since_s=t2 + 1e-6)) == pytest.approx(10 * default_hz, abs=1)
    assert h.messages("MESSAGE_INTERVAL")[-1].interval_us == round(1e6 / default_hz)
    assert h.acks(MAV.MAV_CMD_SET_MESSAGE_INTERVAL) == [MAV.MAV_RESULT_ACCEPTED] * 3


@pytest.mark.parametrize("profile", ["ardupilot", "px4"])
def test_attitude_and_position_leave_together_on_ardupilot_only(profile: str) -> None:
    # ArduPilot's buckets (GCS_MAVLINK::set_ap_message_interval): one interval, one schedule,
    # ATTITUDE before GLOBAL_POSITION_INT with the same stamp, as real ArduPlane SITL sent them
    # (2026-12-25). PX4 runs each stream from its own request: 20-80 ms apart here.
    h = Harness(scenario_dict(hale_vehicle(profile)))
    h.run(1.0)
    h.send(h.command_long(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 33, 50000))  # GPI at 20 Hz
    h.run(0.02)
    h.send(h.command_long(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 50000))  # ATTITUDE, a tick later
    h.run(0.04)
    t0 = h.t_s
    out = [m for _, m in h.run(3.0) if m.get_type() in ("ATTITUDE", "GLOBAL_POSITION_INT")]
    ages = []
    last_att_ms = None
    for m in out:
        if m.get_type() == "ATTITUDE":
            last_att_ms = m.time_boot_ms
        elif last_att_ms is not None:
            ages.append(m.time_boot_ms - last_att_ms)
    assert len(ages) >= 55 and t0 > 1.0
    if profile == "ardupilot":
        assert set(ages) == {0}
    else:
        assert min(ages) > 0


def test_every_command_gets_an_ack_unknown_ones_unsupported() -> None:
    h = Harness(scenario_dict(hale_vehicle("ardupilot")))
    h.run(0.5)
    h.send(h.command_long(31010, 1, 2, 3))
    h.send(h.command_long(MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
    h.send(h.command_long(MAV.MAV_CMD_REQUEST_MESSAGE, MAV.MAVLINK_MSG_ID_HOME_POSITION))
    h.run(0.1)
    assert h.acks(31010) == [MAV.MAV_RESULT_UNSUPPORTED]
    assert h.acks(MAV.MAV_CMD_REQUEST_MESSAGE) == [MAV.MAV_RESULT_ACCEPTED] * 2
    assert h.messages("AUTOPILOT_VERSION")[0].capabilities & MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    home = h.messages("HOME_POSITION")[-1]
    assert (home.latitude, home.longitude) == (round(-35.363262 * 1e7), round(149.165237 * 1e7))
    ack = h.messages("COMMAND_ACK")[0]
    assert (ack.target_system, ack.target_component) == (255, 190)


def test_timesync_is_answered_with_the_boot_clock() -> None:
    h = Harness(scenario_dict(hale_vehicle("px4")))
    h.run(3.0)
    h.send(MAV.MAVLink_timesync_message(0, 123456789))
    h.send(MAV.MAVLink_timesync_message(5, 6))  # a reply from someone else: not answered
    h.run(0.02)
    (reply,) = h.messages("TIMESYNC")
    assert reply.ts1 == 123456789
    assert reply.tc1 == pytest.approx(3.0e9, abs=0.03e9)


@pytest.mark.parametrize("profile", ["ardupilot", "px4"])
def test_telemetry_matches_the_ground_truth(profile: str) -> None:
    h = Harness(scenario_dict(hale_vehicle(profile, heading_deg=30.0), wind={"east_m_s": 4.0}))
    h.run(20.0)
    gpi = h.messages("GLOBAL_POSITION_INT")[-1]
    t_s = gpi.time_boot_ms / 1000.0
    assert t_s == pytest.approx(h.t_s, abs=0.02)
    truth = h.truth()
    origin = Origin(-35.363262, 149.165237, 584.0)
    e, n, u = geodetic_to_enu(gpi.lat * 1e-7, gpi.lon * 1e-7, gpi.alt * 1e-3, origin)
    assert e == pytest.approx(truth.pos_enu_m[0], abs=0.02)
    assert n == pytest.approx(truth.pos_enu_m[1], abs=0.02)
    assert u == pytest.approx(truth.pos_enu_m[2], abs=0.01)
    assert gpi.relative_alt == pytest.approx(100_000, abs=1)
    assert (gpi.vx, gpi.vy) == (
        round(truth.vel_enu_m_s[1] * 100),
        round(truth.vel_enu_m_s[0] * 100),
    )
    assert wrap_deg(gpi.hdg / 100.0 - (90.0 - math.degrees(truth.heading_rad))) == pytest.approx(
        0.0, abs=0.01
    )
    att = [m for m in h.messages("ATTITUDE") if m.time_boot_ms == gpi.time_boot_ms][-1]
    assert att.roll == pytest.approx(truth.roll_rad, abs=1e-6)
    assert att.yaw == pytest.approx(math.pi / 2 - truth.heading_rad, abs=1e-6)
    lp = [m for m in h.messages("LOCAL_POSITION_NED") if m.time_boot_ms == gpi.time_boot_ms][-1]
    assert (lp.x, lp.y, lp.z) == pytest.approx(
        (truth.pos_enu_m[1], truth.pos_enu_m[0], -truth.pos_enu_m[2]), abs=1e-3
    )
    hud = h.messages("VFR_HUD")[-1]
    # an equivalent airspeed, as both autopilots report: TAS sqrt(rho / rho_0) (ISA)
    alt = gpi.alt * 1e-3
    rho_ratio = (1.0 - 2.25577e-5 * alt) ** 4.2559
    assert hud.airspeed == pytest.approx(22.0 * math.sqrt(rho_ratio), rel=1e-4)
    assert hud.airspeed < 0.975 * 22.0  # 684 m: 3.4 % below the true airspeed


def test_fast_wgs84_agrees_with_pymap3d() -> None:
    origin = Origin(47.4, 8.5, 400.0)
    frame = LocalFrame(47.4, 8.5, 400.0)
    for enu in [(0.0, 0.0, 0.0), (1234.5, -876.0, 150.0), (-40_000.0, 60_000.0, 3000.0)]:
        ref = enu_to_geodetic(*enu, origin)
        got = frame.to_geodetic(*enu)
        assert got[0] == pytest.approx(ref[0], abs=1e-10)
        assert got[1] == pytest.approx(ref[1], abs=1e-10)
        assert got[2] == pytest.approx(ref[2], abs=1e-5)
        np.testing.assert_allclose(frame.to_enu(*ref), enu, atol=1e-5)


def test_reboot_restarts_time_boot_ms_after_a_silence_and_resets_the_mode() -> None:
    data = scenario_dict(hale_vehicle("ardupilot"), faults={"reboots": [{"t_s": 10.0, "sysid": 1}]})
    h = Harness(data)
    h.run(9.0)
    h.send(h.command_long(MAV.MAV_CMD_DO_SET_MODE, 1, 11))  # RTL before the reboot
    h.run(4.0)
    silent = [t for t, _ in h.received if 10.0 < t < 11.99]
    assert silent == []
    after = [m.time_boot_ms for m in h.messages("ATTITUDE", since_s=12.0)]
    assert after[0] < 100 and after == sorted(after)
    assert h.heartbeat().custom_mode == 15  # back in the scenario's start mode (GUIDED)


def test_reboot_command_is_acked_first() -> None:
    h = Harness(scenario_dict(hale_vehicle("px4")))
    h.run(5.0)
    h.send(h.command_long(MAV.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1))
    h.run(4.0)
    assert h.acks(MAV.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN) == [MAV.MAV_RESULT_ACCEPTED]
    assert h.messages("ATTITUDE")[-1].time_boot_ms < 2000


def test_bad_input_is_counted_refused_and_never_stops_the_stream() -> None:
    h = Harness(scenario_dict(hale_vehicle("ardupilot")))
    h.run(1.0)
    good = h.command_long(MAV.MAV_CMD_DO_SET_MODE, 1, 12).pack(h.enc)
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    h.send_raw(bytes(bad_crc))
    h.send_raw(b"\xfd\x09garbage\x00\xff" * 20)
    h.send_raw(np.random.default_rng(1).bytes(3000))
    h.send(h.command_long(MAV.MAV_CMD_DO_SET_MODE, 1, 12, target=7))  # another system
    h.send(h.command_long(MAV.MAV_CMD_DO_SET_MODE, 1, math.nan))
    h.send(h.command_long(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, math.nan, 1000))
    h.send(MAV.MAVLink_set_attitude_target_message(0, 1, 1, 0, [math.nan] * 4, 0, 0, 0, 0.5))
    h.send(MAV.MAVLink_rc_channels_override_message(1, 1, *([1500] * 8)))  # not handled
    h.run(2.0)
    counters = h.sim.counters()[1]
    assert counters["bad_frames"] >= 2
    assert counters["not_for_us"] == 1
    assert counters["nan_fields"] == 3
    assert counters["ignored_messages"] == 1
    assert h.acks(MAV.MAV_CMD_DO_SET_MODE) == [MAV.MAV_RESULT_DENIED]  # the NaN one only
    assert h.acks(MAV.MAV_CMD_SET_MESSAGE_INTERVAL) == [MAV.MAV_RESULT_DENIED]
    assert h.autopilot().mode == "GUIDED"
    assert len(h.messages("HEARTBEAT", since_s=1.5)) == 2  # still streaming
    h.send_raw(good)  # a good frame after all that is still understood
    h.run(0.1)
    assert h.autopilot().mode == "LOITER"


def test_link_drop_window_silences_both_directions() -> None:
    data = scenario_dict(hale_vehicle("ardupilot"), faults={"link_drops": [[5.0, 8.0]]})
    h = Harness(data)
    h.run(6.0)
    h.send(h.command_long(MAV.MAV_CMD_DO_SET_MODE, 1, 12))
    h.run(4.0)
    assert [t for t, _ in h.received if 5.0 <= t < 8.0] == []
    assert h.messages("HEARTBEAT", since_s=8.0)
    assert h.autopilot().mode == "GUIDED"  # the command sent inside the window was lost
    assert h.sim.counters()[1]["dropped_in"] == 1


def test_duplicates_and_reordering_show_in_sequence_numbers() -> None:
    data = scenario_dict(
        hale_vehicle("ardupilot"), faults={"duplicate_prob": 0.2, "reorder_prob": 0.2}
    )
    h = Harness(data)
    h.run(10.0)
    seqs = [m.get_seq() for _, m in h.received if m.get_srcSystem() == 1]
    diffs = np.diff(seqs) % 256
    assert np.any(diffs == 0)  # duplicated
    assert np.any(diffs == 255)  # one step back: reordered
    c = h.sim.counters()[1]
    assert c["duplicated"] > 0 and c["reordered"] > 0


def test_same_seed_same_bytes() -> None:
    data = scenario_dict(
        hale_vehicle("px4", bank_lag_s=0.5),
        wind={"east_m_s": 2.0, "gust_std_m_s": 1.0},
        target={"motion": {"kind": "random"}, "dropout_prob": 0.2},
        faults={"duplicate_prob": 0.1, "reorder_prob": 0.1},
    )
    runs = []
    for seed in (3, 3, 4):
        sim = Simulation(parse_scenario({**data, "seed": seed}))
        runs.append(b"".join(b"".join(sim.step()[1]) for _ in range(1000)))
    assert runs[0] == runs[1]
    assert runs[2] != runs[0]  # the seed does reach the random parts


def test_target_is_its_own_system_with_its_own_clock() -> None:
    data = scenario_dict(
        hale_vehicle("ardupilot"),
        target={"sysid": 2, "rate_hz": 5, "pos_noise_std_m": 0.0, "vel_noise_std_m_s": 0.0,
                "latency_s": 0.0, "motion": {"kind": "straight", "speed_m_s": 5.0}},
    )  # fmt: skip
    h = Harness(data)
    h.run(10.0)
    tgt = [m for _, m in h.received if m.get_srcSystem() == 2]
    hb = [m for m in tgt if m.get_type() == "HEARTBEAT"]
    assert hb and hb[0].type == MAV.MAV_TYPE_GROUND_ROVER
    pos = [m for m in tgt if m.get_type() == "GLOBAL_POSITION_INT"]
    assert len(pos) == pytest.approx(50, abs=1)
    assert pos[-1].time_boot_ms == pytest.approx(1000_000 + 10_000, abs=250)
    assert (pos[-1].vx, pos[-1].vy) == (0, 500)  # NED cm/s: 5 m/s east
    truth = h.sim.target_truth()
    assert truth is not None
    e, _n, _ = h.sim.frame.to_enu(pos[-1].lat * 1e-7, pos[-1].lon * 1e-7, pos[-1].alt * 1e-3)
    assert e == pytest.approx(float(truth.pos_enu_m[0]), abs=1.1)  # one 0.2 s report behind


def test_follow_target_from_a_tracker() -> None:
    data = scenario_dict(
        hale_vehicle("px4"),
        target={"sysid": 9, "compid": 7, "message": "follow_target", "rate_hz": 2,
                "motion": {"kind": "stationary"}},
    )  # fmt: skip
    h = Harness(data)
    h.run(5.0)
    ft = [m for _, m in h.received if m.get_type() == "FOLLOW_TARGET"]
    assert len(ft) == pytest.approx(10, abs=1)
    assert (ft[0].get_srcSystem(), ft[0].get_srcComponent()) == (9, 7)
    assert ft[0].est_capabilities == 0b11


def test_endpoints_udpin_replies_to_last_sender_and_udpout_pushes() -> None:
    server = open_endpoint("udpin:127.0.0.1:0")
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.settimeout(2.0)
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(2.0)
    out = open_endpoint(f"udp:127.0.0.1:{listener.getsockname()[1]}", "out")
    try:
        server.send(b"nobody yet")  # no peer: dropped, no error
        client.sendto(b"hello", ("127.0.0.1", server.port))  # type: ignore[attr-defined]
        select.select(server.sockets(), [], [], 2.0)
        assert server.recv()[0][0] == b"hello"
        server.send(b"reply")
        assert client.recvfrom(100)[0] == b"reply"
        out.send(b"pushed")
        data, addr = listener.recvfrom(100)
        assert data == b"pushed"
        listener.sendto(b"back", addr)
        select.select(out.sockets(), [], [], 2.0)
        assert out.recv()[0][0] == b"back"
        with pytest.raises(ValueError, match="kind 'serial'"):
            open_endpoint("serial:/dev/tty:1")
        with pytest.raises(ValueError, match="port"):
            open_endpoint("udpin:127.0.0.1:notaport")
    finally:
        for s in (client, listener):
            s.close()
        server.close()
        out.close()


def test_link_decode_keeps_a_good_frame_after_junk() -> None:
    link = Link(sysid=1)
    enc = MAV.MAVLink(None, 255, 190)
    frame = MAV.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(enc)
    assert [m.get_type() for m in link.decode(b"junk\x00\x01" + frame)] == ["HEARTBEAT"]
    assert link.counters.bad_frames >= 1


def test_parameters_are_readable_by_list_name_and_index() -> None:
    h = Harness(scenario_dict(hale_vehicle("ardupilot", wp_loiter_radius_m=75.0)))
    h.run(0.5)
    h.send(MAV.MAVLink_param_request_list_message(1, 1))
    h.send(MAV.MAVLink_param_request_read_message(1, 1, b"WP_LOITER_RAD", -1))
    h.send(MAV.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1))
    h.run(0.1)
    values = h.messages("PARAM_VALUE")
    listed = {m.param_id: m.param_value for m in values[:-1]}
    assert len(listed) == values[0].param_count
    assert listed["WP_LOITER_RAD"] == 75.0
    assert values[-1].param_id == "WP_LOITER_RAD"
    h.send(MAV.MAVLink_param_request_read_message(1, 1, b"", values[-1].param_index))
    h.run(0.1)
    assert h.messages("PARAM_VALUE")[-1].param_id == "WP_LOITER_RAD"


def test_a_flood_is_read_in_bounded_batches(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(mav, "_MAX_READS_PER_POLL", 50)
    server = open_endpoint("udpin:127.0.0.1:0")
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
    try:
        for i in range(120):
            client.sendto(i.to_bytes(2, "big"), ("127.0.0.1", server.port))  # type: ignore[attr-defined]
        select.select(server.sockets(), [], [], 2.0)
        first = server.recv()
        rest = server.recv()
        assert len(first) == 50  # one poll never loops without bound
        assert len(rest) == 50
        assert [int.from_bytes(d, "big") for d, _ in first[:3]] == [0, 1, 2]
    finally:
        client.close()
        server.close()


@pytest.mark.parametrize("profile", ["ardupilot", "px4"])
def test_default_streams_rates_and_status_contents(profile: str) -> None:
    h = Harness(scenario_dict(hale_vehicle(profile)))
    h.run(1.0)
    h.send(h.command_long(MAV.MAV_CMD_DO_SET_MODE, 1, 12, target=9))  # another system: bad input
    h.run(20.0)
    rates = h.autopilot().default_rates_hz
    for name, hz in rates.items():
        got = len(h.messages(name, since_s=1.0 + 1e-6))
        assert got == pytest.approx(20.0 * hz, abs=1), name
    status = h.messages("SYS_STATUS")[-1]
    assert status.errors_comm == 1  # the misaddressed command, as SYS_STATUS reports it
    assert status.onboard_control_sensors_health & MAV.MAV_SYS_STATUS_SENSOR_GPS
    st = h.messages("SYSTEM_TIME")[-1]
    # Simulated Unix time: 2026-01-01T00:00:00Z plus simulated seconds, boot clock alongside.
    assert st.time_unix_usec - 1_767_225_600_000_000 == pytest.approx(st.time_boot_ms * 1e3, abs=1)
    home = h.messages("HOME_POSITION")[-1]
    assert (home.latitude, home.longitude, home.altitude) == (
        round(-35.363262 * 1e7),
        round(149.165237 * 1e7),
        584_000,
    )
    assert bool(h.messages("WIND")) == (profile == "ardupilot")


@pytest.mark.parametrize("profile", ["ardupilot", "px4"])
def test_every_command_long_and_int_gets_exactly_one_ack_in_order(profile: str) -> None:
    h = Harness(scenario_dict(hale_vehicle(profile)))
    h.run(1.0)
    lat, lon, _ = h.geodetic(0.0, 300.0)
    commands = [
        (MAV.MAV_CMD_SET_MESSAGE_INTERVAL, (MAV.MAVLINK_MSG_ID_ATTITUDE, 1e5)),
        (MAV.MAV_CMD_GET_MESSAGE_INTERVAL, (MAV.MAVLINK_MSG_ID_ATTITUDE,)),
        (MAV.MAV_CMD_REQUEST_MESSAGE, (MAV.MAVLINK_MSG_ID_HOME_POSITION,)),
        (MAV.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (1,)),
        (MAV.MAV_CMD_GET_HOME_POSITION, ()),
        (MAV.MAV_CMD_COMPONENT_ARM_DISARM, (0,)),  # disarm in flight: refused, still acked
        (MAV.MAV_CMD_DO_SET_MODE, (1, 99)),  # no such mode
        (MAV.MAV_CMD_DO_CHANGE_SPEED, (0, 20, -1)),
        (MAV.MAV_CMD_NAV_LOITER_UNLIM, ()),
        (MAV.MAV_CMD_DO_ORBIT, (120.0,)),
        (MAV.MAV_CMD_DO_REPOSITION, (-1, 0, 80.0, 0, lat, lon, 100.0)),
        (MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH, ()),
        (31010, (1, 2, 3)),  # a user command nobody implements
        (MAV.MAV_CMD_DO_SET_MODE, (1, math.nan)),  # NaN: denied
    ]
    sent = []
    for command, params in commands:
        h.send(h.command_long(command, *params))
        sent.append(command)
    for command in (MAV.MAV_CMD_DO_REPOSITION, MAV.MAV_CMD_DO_ORBIT, 31011):
        h.send(h.command_int(command, (150.0, 0, 80.0, 0), lat, lon))
        sent.append(command)
    h.run(0.2)
    acks = h.messages("COMMAND_ACK")
    assert [a.command for a in acks] == sent
    assert all((a.target_system, a.target_component) == (255, 190) for a in acks)
    unsupported = [a.command for a in acks if a.result == MAV.MAV_RESULT_UNSUPPORTED]
    assert 31010 in unsupported and 31011 in unsupported


def test_duplicated_frames_held_for_reordering_keep_their_copy() -> None:
    from sitl_stub.faults import LinkFaults
    from sitl_stub.scenario import FaultSpec, component_rng

    faults = LinkFaults(FaultSpec(duplicate_prob=0.5, reorder_prob=0.5), component_rng(1, "link"))
    sent = 0
    out: list[bytes] = []
    for step in range(400):
        frames = [bytes([step % 256, k]) for k in range(3)]
        sent += len(frames)
        out += faults.outgoing(step * 0.02, frames)
    out += faults.outgoing(9.0, [b"last"])  # flushes a frame still held back
    sent += 1
    assert faults.duplicated > 50 and faults.reordered > 50
    assert len(out) == sent + faults.duplicated  # nothing lost, every counted copy sent
    assert sorted(set(out)) == sorted(
        {bytes([s % 256, k]) for s in range(400) for k in range(3)} | {b"last"}
    )


def test_a_new_tcp_client_never_inherits_a_dropped_clients_partial_frame() -> None:
    server = open_endpoint("tcpin:127.0.0.1:0")
    link = Link(sysid=1, endpoints=[server])
    enc = MAV.MAVLink(None, 255, 190)
    frame = MAV.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(enc)
    port = server.port  # type: ignore[attr-defined]
    try:
        for _ in range(5):  # the OS tends to hand out the freed descriptor again
            with socket.create_connection(("127.0.0.1", port), timeout=2.0) as first:
                first.sendall(frame[:7])  # half a frame, then the client goes away
                for _ in range(50):
                    link.poll()
                    if select.select(server.sockets(), [], [], 0.02)[0] == []:
                        break
            for _ in range(20):  # let the server notice the close
                link.poll()
                select.select(server.sockets(), [], [], 0.01)
            with socket.create_connection(("127.0.0.1", port), timeout=2.0) as second:
                second.sendall(frame)
                got: list[object] = []
                for _ in range(100):
                    select.select(server.sockets(), [], [], 0.02)
                    got += link.poll()
                    if got:
                        break
                assert [m.get_type() for m in got] == ["HEARTBEAT"]  # type: ignore[attr-defined]
    finally:
        link.close()


def test_ardupilot_buckets_are_whole_ms_and_a_same_interval_request_moves_nothing() -> None:
    s = Streams({"ATTITUDE": 3.0, "GLOBAL_POSITION_INT": 1.0}, 50.0, buckets=True)
    s.set_interval_us("GLOBAL_POSITION_INT", 333_333, 0.1)  # 1 / 3 Hz and 333,333 us: 333 ms
    assert s.interval_us("GLOBAL_POSITION_INT") == s.interval_us("ATTITUDE") == 333_000
    assert s.due(0.0) == ["ATTITUDE", "GLOBAL_POSITION_INT"]  # the bucket's schedule: t = 0
    s.set_interval_us("ATTITUDE", 333_000, 0.2)  # already in that bucket: left alone
    assert s.due(0.34) == ["ATTITUDE", "GLOBAL_POSITION_INT"]
    s.set_interval_us("ATTITUDE", 100_000, 0.5)  # leaves for a bucket of its own, from now
    assert s.due(0.5) == s.due(0.6) == ["ATTITUDE"] and s.due(0.67) == ["GLOBAL_POSITION_INT"]
    s.reset(1.0)
    assert s.due(1.0) == ["ATTITUDE", "GLOBAL_POSITION_INT"]
    px4 = Streams({"ATTITUDE": 3.0, "GLOBAL_POSITION_INT": 3.0}, 50.0)
    px4.set_interval_us("ATTITUDE", 333_333, 0.1)  # PX4: its own schedule, from the request
    assert px4.due(0.0) == ["GLOBAL_POSITION_INT"] and px4.due(0.1) == ["ATTITUDE"]
