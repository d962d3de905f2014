"""Several vehicles in one run on real loopback sockets: each its own sysid and endpoint, each
commanded on its own link, and an ``--out`` client that watches both and commands one back."""

from __future__ import annotations

import select
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from sitl_stub.mav import UdpIn
from sitl_stub.runner import Runner
from sitl_stub.scenario import load_scenario
from tests.sitl.conftest import MAV

pytestmark = pytest.mark.timeout(60)

SCENARIO = Path(__file__).resolve().parents[2] / "configs/scenarios/two_vehicles_no_target.yaml"


@pytest.fixture
def sockets() -> Iterator[list[socket.socket]]:
    made: list[socket.socket] = []
    yield made
    for s in made:
        s.close()


def client(made: list[socket.socket]) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    made.append(s)
    return s


def drain(s: socket.socket) -> list[tuple[Any, tuple[str, int]]]:
    """Every decoded message queued on ``s`` with the address it came from."""
    out = []
    parser = MAV.MAVLink(None)
    while select.select([s], [], [], 0.0)[0]:
        data, addr = s.recvfrom(65535)
        out.extend((m, addr) for m in parser.parse_buffer(data) or [])
    return out


def test_each_vehicle_is_commanded_on_its_own_endpoint_and_out_takes_commands_back(
    sockets: list[socket.socket],
) -> None:
    watcher = client(sockets)  # a GCS on --out: sees both vehicles
    runner = Runner(
        load_scenario(SCENARIO),
        speed=None,
        masters=["udpin:127.0.0.1:0", "udpin:127.0.0.1:0"],
        outs=[f"udp:127.0.0.1:{watcher.getsockname()[1]}"],
    )
    try:
        masters = [run.link.endpoints[0] for run in runner.sim.vehicles]
        assert all(isinstance(m, UdpIn) for m in masters)
        ports = [m.port for m in masters]  # type: ignore[attr-defined]
        assert ports[0] != ports[1]
        gcs = [client(sockets), client(sockets)]
        enc = MAV.MAVLink(None, srcSystem=255, srcComponent=190)
        hello = MAV.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
        for s, port in zip(gcs, ports, strict=True):
            s.sendto(hello.pack(enc), ("127.0.0.1", port))
        runner.run(2.0)
        got = [drain(s) for s in gcs]
        for seen, sysid in zip(got, (1, 3), strict=True):
            assert {m.get_srcSystem() for m, _ in seen if m.get_type() == "HEARTBEAT"} == {sysid}
        watched = drain(watcher)
        out_addr = {m.get_srcSystem(): a for m, a in watched if m.get_type() == "HEARTBEAT"}
        assert set(out_addr) == {1, 3} and out_addr[1] != out_addr[3]

        # Vehicle 3 (px4) on its own link: RTL. The same kind of command for sysid 3 arriving on
        # vehicle 1's link is not vehicle 1's: ignored and counted, never acked.
        rtl = MAV.MAVLink_command_long_message(3, 1, MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, *[0] * 7)
        gcs[1].sendto(rtl.pack(enc), ("127.0.0.1", ports[1]))
        gcs[0].sendto(rtl.pack(enc), ("127.0.0.1", ports[0]))
        # Vehicle 1 commanded back through the --out client's address: CIRCLE (Plane mode 1).
        circle = MAV.MAVLink_command_long_message(
            1,
            1,
            MAV.MAV_CMD_DO_SET_MODE,
            0,
            MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            1,
            0,
            0,
            0,
            0,
            0,
        )
        watcher.sendto(circle.pack(enc), out_addr[1])
        runner.run(2.5)  # absolute simulated time: half a second more
        got = [drain(s) for s in gcs]
        acks = [
            [(m.get_srcSystem(), m.command) for m, _ in g if m.get_type() == "COMMAND_ACK"]
            for g in got
        ]
        assert (3, MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH) in acks[1]
        assert not any(c == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH for _, c in acks[0])
        out_acks = [
            (m.get_srcSystem(), m.command, m.result)
            for m, _ in drain(watcher)
            if m.get_type() == "COMMAND_ACK"
        ]
        assert (1, MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_RESULT_ACCEPTED) in out_acks
        v1, v3 = runner.sim.vehicle(1), runner.sim.vehicle(3)
        assert v3.autopilot.mode == "RTL"
        assert v1.autopilot.mode == "CIRCLE"
        assert runner.sim.counters()[1]["not_for_us"] == 1
        assert runner.sim.counters()[3]["not_for_us"] == 0
    finally:
        runner.close()
