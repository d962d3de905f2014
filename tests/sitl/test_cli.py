"""``sitl-stub`` / ``python -m sitl_stub`` end to end as subprocesses on 127.0.0.1."""

from __future__ import annotations

import csv
import re
import select
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from tests.sitl.conftest import free_udp_port

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(60)]

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "configs" / "scenarios"


def _run(args: list[str], timeout_s: float = 30.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "sitl_stub", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


def _stop(proc: subprocess.Popen[str]) -> None:
    """SIGTERM, then SIGKILL if the stub has not exited within 10 s: never leak a process."""
    if proc.poll() is None:
        proc.terminate()
    try:
        proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def test_runs_the_scenario_duration_and_exits_by_itself(tmp_path: Path) -> None:
    truth = tmp_path / "truth.csv"
    done = _run(
        [
            "--scenario",
            str(SCENARIOS / "ardupilot_faults.yaml"),
            "--speed",
            "max",
            "--master",
            "udpin:127.0.0.1:0",
            "--duration",
            "40",
            "--truth",
            str(truth),
        ]
    )
    assert done.returncode == 0, done.stderr
    assert re.search(r"vehicle 1 \(ardupilot/hale\): udpin:127\.0\.0\.1:\d+", done.stdout)
    assert "done t=40.00 s" in done.stdout
    rows = _rows(truth)
    assert float(rows[-1]["t_s"]) == pytest.approx(40.0)
    assert len(rows) == 400  # 10 Hz by default
    assert {r["mode"] for r in rows} == {"GUIDED"}
    assert rows[-1]["tgt_e_m"] != ""  # the scenario has a target


def test_sigterm_stops_cleanly_and_flushes_the_truth(tmp_path: Path) -> None:
    truth = tmp_path / "truth.csv"
    port = free_udp_port()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sitl_stub",
            "--scenario",
            str(SCENARIOS / "px4_hale_straight.yaml"),
            "--speed",
            "10",
            "--master",
            f"udpin:127.0.0.1:{port}",
            "--truth",
            str(truth),
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        enc = mavlink2.MAVLink(None, 255, 190)
        parser = mavlink2.MAVLink(None)
        hb = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
        got = []

        def vehicle_heartbeat() -> bool:
            return any(m.get_type() == "HEARTBEAT" and m.autopilot == 12 for m in got)

        for _ in range(150):  # until the stub is up and has learnt our address
            client.sendto(hb.pack(enc), ("127.0.0.1", port))
            if select.select([client], [], [], 0.2)[0]:
                got.extend(parser.parse_buffer(client.recv(65535)) or [])
            if vehicle_heartbeat():
                break
        assert vehicle_heartbeat()  # the PX4 vehicle, not the target (also a HEARTBEAT)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)
    finally:
        client.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "done t=" in out
    rows = _rows(truth)
    assert rows and all(len(r) == len(rows[0]) and r["mode"] for r in rows)


def test_tcp_master_serves_a_pymavlink_client(tmp_path: Path) -> None:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sitl_stub",
            "--scenario",
            str(SCENARIOS / "ardupilot_hale_stationary.yaml"),
            "--speed",
            "10",
            "--master",
            "tcpin:127.0.0.1:0",
            "--duration",
            "60",
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        port = None
        for _ in range(5):
            m = re.search(r"tcpin:127\.0\.0\.1:(\d+)", proc.stdout.readline())
            if m:
                port = int(m.group(1))
                break
        assert port is not None
        with socket.create_connection(("127.0.0.1", port), timeout=5.0) as conn:
            parser = mavlink2.MAVLink(None)
            kinds: set[str] = set()
            while not {"HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE"} <= kinds:
                for msg in parser.parse_buffer(conn.recv(4096)) or []:
                    if msg.get_srcSystem() == 1:
                        kinds.add(msg.get_type())
    finally:
        _stop(proc)


def test_bad_scenario_and_bad_arguments_exit_2_naming_the_problem(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nduration_s: 10\nseed: 1\nvehicles:\n  - profile: px4\n    wings: 2\n")
    done = _run(["--scenario", str(bad)])
    assert done.returncode == 2
    assert "wings" in done.stderr
    done = _run(["--scenario", str(bad), "--speed", "fast"])
    assert done.returncode == 2 and "--speed" in done.stderr
    done = _run(["--scenario", str(SCENARIOS / "px4_hale_straight.yaml"), "--master", "serial:x:1"])
    assert done.returncode == 2 and "serial" in done.stderr
    # a refused run leaves an earlier truth file as it was
    old_truth = tmp_path / "truth.csv"
    old_truth.write_text("t_s\n1.0\n")
    scenario = str(SCENARIOS / "px4_hale_straight.yaml")
    done = _run(["--scenario", scenario, "--truth", str(old_truth), "--master", "garbage"])
    assert done.returncode == 2 and old_truth.read_text() == "t_s\n1.0\n"


def test_console_script_is_installed() -> None:
    exe = Path(sys.executable).parent / "sitl-stub"
    done = subprocess.run([str(exe), "--help"], capture_output=True, text=True, timeout=30)
    assert done.returncode == 0
    for flag in ("--scenario", "--speed", "--master", "--out", "--truth", "--duration"):
        assert flag in done.stdout


def test_paced_and_max_speed_runs_write_the_same_truth(tmp_path: Path) -> None:
    outs = []
    for speed in ("20", "max"):
        truth = tmp_path / f"truth_{speed}.csv"
        done = _run(
            [
                "--scenario",
                str(SCENARIOS / "ardupilot_faults.yaml"),
                "--speed",
                speed,
                "--master",
                "udpin:127.0.0.1:0",
                "--duration",
                "8",
                "--truth",
                str(truth),
                "--quiet",
            ]
        )
        assert done.returncode == 0, done.stderr
        outs.append(truth.read_text())
    assert outs[0] == outs[1]


def test_two_vehicles_each_on_its_own_endpoint_and_sysid() -> None:
    ports = [free_udp_port(), free_udp_port()]
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sitl_stub",
            "--scenario",
            str(SCENARIOS / "two_vehicles_no_target.yaml"),
            "--speed",
            "10",
            "--duration",
            "60",
            "--master",
            f"udpin:127.0.0.1:{ports[0]}",
            "--master",
            f"udpin:127.0.0.1:{ports[1]}",
        ],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in ports]
    try:
        enc = mavlink2.MAVLink(None, 255, 190)
        hb = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
        seen: list[set[tuple[int, int]]] = [set(), set()]
        for _ in range(100):
            for i, (s, port) in enumerate(zip(socks, ports, strict=True)):
                s.sendto(hb.pack(enc), ("127.0.0.1", port))
                if select.select([s], [], [], 0.05)[0]:
                    parser = mavlink2.MAVLink(None)
                    for m in parser.parse_buffer(s.recv(65535)) or []:
                        if m.get_type() == "HEARTBEAT":
                            seen[i].add((m.get_srcSystem(), m.autopilot))
            if all(seen):
                break
        assert seen[0] == {(1, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA)}
        assert seen[1] == {(3, mavlink2.MAV_AUTOPILOT_PX4)}
    finally:
        for s in socks:
            s.close()
        _stop(proc)


@pytest.mark.parametrize("value", ["inf", "nan", "0", "-5"])
def test_duration_must_be_finite_and_positive(
    value: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from sitl_stub.cli import main

    scenario = str(SCENARIOS / "px4_hale_straight.yaml")
    assert main(["--scenario", scenario, "--duration", value, "--quiet"]) == 2
    assert "--duration" in capsys.readouterr().err
