"""Independently written MAVLink software against the stub (issue 5, "Real clients").

Each test starts ``python -m sitl_stub`` on 127.0.0.1 with free ports, lets a real client
(pymavlink's mavutil, MAVProxy, MAVSDK-Python 4.x with its bundled C++ core) read position,
heading and flight mode, and checks them against the stub's ground-truth CSV.
"""

from __future__ import annotations

import asyncio
import csv
import math
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from tests.sitl.conftest import free_udp_port, wrap_deg

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(90)]

REPO = Path(__file__).resolve().parents[2]
ORIGIN = (-35.363262, 149.165237, 584.0)


def _scenario(tmp_path: Path, profile: str, mode: str) -> Path:
    path = tmp_path / f"{profile}.yaml"
    path.write_text(
        "name: real_client\nduration_s: 120\nseed: 5\nvehicles:\n"
        f"  - profile: {profile}\n    airspeed_m_s: 20\n    roll_limit_deg: 45\n"
        f"    heading_deg: 40\n    mode: {mode}\n"
    )
    return path


class Stub:
    """``python -m sitl_stub`` as a subprocess; always terminated."""

    def __init__(self, tmp_path: Path, profile: str, mode: str, args: list[str]) -> None:
        self.truth = tmp_path / "truth.csv"
        cmd = [
            sys.executable,
            "-m",
            "sitl_stub",
            "--scenario",
            str(_scenario(tmp_path, profile, mode)),
            "--truth",
            str(self.truth),
            "--truth-rate-hz",
            "50",
            *args,
        ]
        self.proc = subprocess.Popen(
            cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )

    def stop(self) -> str:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            out, _ = self.proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        return out

    def rows(self) -> list[dict[str, str]]:
        with self.truth.open() as f:
            return list(csv.DictReader(f))


@pytest.fixture
def stubs() -> Iterator[list[Stub]]:
    started: list[Stub] = []
    yield started
    for stub in started:
        stub.stop()


def _nearest_row(
    rows: list[dict[str, str]], lat: float, lon: float
) -> tuple[float, dict[str, str]]:
    lats = np.array([float(r["lat_deg"]) for r in rows])
    lons = np.array([float(r["lon_deg"]) for r in rows])
    d_m = np.hypot((lats - lat) * 111_320.0, (lons - lon) * 111_320.0 * math.cos(math.radians(lat)))
    i = int(np.argmin(d_m))
    return float(d_m[i]), rows[i]


def test_pymavlink_mavutil_reads_truth_and_switches_mode(
    tmp_path: Path, stubs: list[Stub], mavlink20_env: None
) -> None:
    from pymavlink import mavutil

    mavutil.set_dialect("ardupilotmega")  # picks the MAVLink 2 module from MAVLINK20
    port = free_udp_port()
    stubs.append(
        Stub(
            tmp_path, "ardupilot", "LOITER", ["--speed", "5", "--master", f"udpin:127.0.0.1:{port}"]
        )
    )
    conn = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=255, source_component=190
    )
    try:
        deadline = time.monotonic() + 20.0
        hb = None
        while hb is None and time.monotonic() < deadline:
            conn.mav.heartbeat_send(
                mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
            )
            hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
        assert hb is not None, "no HEARTBEAT from the stub"
        assert hb.get_srcSystem() == 1 and conn.WIRE_PROTOCOL_VERSION == "2.0"
        assert conn.flightmode == "LOITER"
        samples = []
        for _ in range(5):
            gpi = conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=5.0)
            assert gpi is not None
            samples.append(gpi)
        conn.set_mode("GUIDED")
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=5.0)
        assert ack is not None and ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
        mode = None
        while mode != "GUIDED" and time.monotonic() < deadline + 10.0:
            if conn.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0) is not None:
                mode = conn.flightmode
        assert mode == "GUIDED"
    finally:
        conn.close()
    stubs[0].stop()
    rows = {round(float(r["t_s"]) * 1000): r for r in stubs[0].rows()}
    for gpi in samples:
        row = rows[gpi.time_boot_ms]  # boot time == simulated time without a reboot
        assert gpi.lat * 1e-7 == pytest.approx(float(row["lat_deg"]), abs=2e-7)
        assert gpi.lon * 1e-7 == pytest.approx(float(row["lon_deg"]), abs=2e-7)
        yaw_deg = 90.0 - math.degrees(float(row["heading_rad"]))
        assert wrap_deg(gpi.hdg / 100.0 - yaw_deg) == pytest.approx(0.0, abs=0.02)
        assert row["mode"] == "LOITER"
    assert list(rows.values())[-1]["mode"] == "GUIDED"


def _reader(proc: subprocess.Popen[str], lines: queue.Queue[str]) -> None:
    assert proc.stdout is not None
    for line in proc.stdout:
        lines.put(line)


def _wait_for(lines: queue.Queue[str], text: str, timeout_s: float, seen: list[str]) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=0.2)
        except queue.Empty:
            continue
        seen.append(line)
        if text in line:
            return True
    return False


def test_mavproxy_headless_sees_the_vehicle_and_switches_to_guided(
    tmp_path: Path, stubs: list[Stub]
) -> None:
    port = free_udp_port()
    stubs.append(
        Stub(
            tmp_path,
            "ardupilot",
            "LOITER",
            ["--speed", "5", "--master", "udpin:127.0.0.1:0", "--out", f"udp:127.0.0.1:{port}"],
        )
    )
    state = tmp_path / "mavproxy"
    state.mkdir()
    env = dict(os.environ, HOME=str(tmp_path))
    proc = subprocess.Popen(
        [
            str(Path(sys.executable).parent / "mavproxy.py"),
            "--master",
            f"udpin:127.0.0.1:{port}",
            "--state-basedir",
            str(state),
            "--logfile",
            str(state / "mav.tlog"),
        ],
        cwd=tmp_path,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=_reader, args=(proc, lines), daemon=True).start()
    seen: list[str] = []
    try:
        assert _wait_for(lines, "Mode LOITER", 40.0, seen), "".join(seen)
        assert proc.stdin is not None
        proc.stdin.write("mode GUIDED\n")
        proc.stdin.flush()
        assert _wait_for(lines, "Mode GUIDED", 20.0, seen), "".join(seen)
    finally:
        # MAVProxy takes ~10 s to honour SIGTERM: kill the process we started at once.
        proc.kill()
        proc.wait(timeout=10)
    assert any("Detected vehicle 1:1" in line for line in seen)
    assert not any("fence breach" in line for line in seen)
    stubs[0].stop()
    rows = stubs[0].rows()
    assert rows[-1]["mode"] == "GUIDED" and rows[-1]["last_command"] == "mode GUIDED (command)"


def test_mavsdk_reads_position_heading_mode_and_commands_rtl(
    tmp_path: Path, stubs: list[Stub]
) -> None:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    from mavsdk.plugins.action import OrbitYawBehavior
    from mavsdk.plugins.telemetry import FlightMode

    lat, lon = ORIGIN[0] + 0.003, ORIGIN[1]

    port = free_udp_port()
    stubs.append(
        Stub(
            tmp_path,
            "px4",
            "HOLD",
            ["--speed", "5", "--master", "udpin:127.0.0.1:0", "--out", f"udp:127.0.0.1:{port}"],
        )
    )

    async def session() -> tuple[list[tuple[float, float, float]], list[int]]:
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(cfg) as mavsdk:
            await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = await mavsdk.first_autopilot(timeout_s=20.0)
            assert system is not None
            tel, act = TelemetryAsync(system), ActionAsync(system)
            modes = []
            async for fm in tel.subscribe_flight_mode():
                modes.append(int(fm))
                break
            fixes = []
            async for p in tel.subscribe_position():
                h = await tel.heading()
                fixes.append((p.latitude_deg, p.longitude_deg, h.heading_deg))
                if len(fixes) == 5:
                    break
            await act.do_orbit(
                150.0, 15.0, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, lat, lon, 684.0
            )
            await act.return_to_launch()
            async for fm in tel.subscribe_flight_mode():
                modes.append(int(fm))
                if fm == FlightMode.RETURN_TO_LAUNCH:
                    break
            return fixes, modes

    fixes, modes = asyncio.run(asyncio.wait_for(session(), 60.0))
    assert modes[0] == FlightMode.HOLD and modes[-1] == FlightMode.RETURN_TO_LAUNCH
    stubs[0].stop()
    rows = stubs[0].rows()
    for lat, lon, heading_deg in fixes:
        dist_m, row = _nearest_row(rows, lat, lon)
        assert dist_m < 0.5  # on the true track (MAVSDK gives no timestamp)
        yaw_deg = 90.0 - math.degrees(float(row["heading_rad"]))
        assert wrap_deg(heading_deg - yaw_deg) == pytest.approx(0.0, abs=2.0)
        assert row["mode"] == "HOLD"
    assert rows[-1]["mode"] == "RTL"
    orbit = [r["last_command"] for r in rows if r["last_command"].startswith("DO_ORBIT")]
    assert orbit and orbit[0] == "DO_ORBIT r=150"  # MAVSDK's orbit reached the HOLD orbit
