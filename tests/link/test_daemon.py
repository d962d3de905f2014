"""The daemon loop against a fake autopilot on loopback, with a scripted core."""

from __future__ import annotations

import math
import re
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.app.daemon import Daemon
from companion.config import parse_config
from companion.core_types import (
    AutopilotStatus,
    CoreOutput,
    RateSetpoint,
    StatusText,
    SupervisionState,
    TargetSample,
    VehicleSample,
)
from companion.link.connection import MAVLINK2_MAGIC

from .fake_autopilot import ORIGIN, FakeAutopilot

pytestmark = pytest.mark.timeout(60)


class ScriptedCore:
    """Engages while armed in the engage mode; records what the loop handed it."""

    def __init__(self, _cfg: object) -> None:
        self.vehicles: list[VehicleSample] = []
        self.targets: list[TargetSample] = []
        self.status: AutopilotStatus | None = None
        self.links: list[bool] = []
        self.step_times: list[float] = []
        self.control_periods_s: list[float] = []
        self._engaged = False

    def on_vehicle(self, s: VehicleSample) -> None:
        self.vehicles.append(s)

    def on_target(self, s: TargetSample) -> None:
        self.targets.append(s)

    def on_autopilot_status(self, s: AutopilotStatus) -> None:
        self.status = s

    def on_attitude_target(self, s: object) -> None: ...

    def on_link(self, connected: bool, t_s: float) -> None:
        self.links.append(connected)

    def set_control_period(self, period_s: float) -> None:
        self.control_periods_s.append(period_s)

    def step(self, t_s: float, *, log_row: bool = True) -> CoreOutput:
        self.step_times.append(t_s)
        st = self.status
        ok = (
            st is not None and st.armed and st.in_engage_mode and (not self.links or self.links[-1])
        )
        texts = ()
        if ok != self._engaged:
            texts = (StatusText(6 if ok else 4, "engaged" if ok else "disengaged"),)
            self._engaged = ok
        return CoreOutput(
            state=SupervisionState.TRACKING if ok else SupervisionState.DISENGAGED,
            setpoint=RateSetpoint(0.1) if ok else None,
            status_texts=texts,
            named_values=(("radial_err", 1.5),) if ok else (),
            log_row={"t_s": t_s, "state": "TRACKING" if ok else "DISENGAGED", "extra_col": 1.0},
        )


class RecordingNotifier:
    def __init__(self) -> None:
        self.events: list[str] = []
        self.watchdog_interval_s: float | None = 0.2

    def ready(self, status: str = "") -> None:
        self.events.append("READY")

    def watchdog(self) -> None:
        self.events.append("WATCHDOG")

    def stopping(self) -> None:
        self.events.append("STOPPING")

    def status(self, text: str) -> None:
        self.events.append("STATUS " + text)


def _config_dict(port: int) -> dict[str, dict[str, object]]:
    return {
        "link": {
            "autopilot": f"udpout:127.0.0.1:{port}",
            "autopilot_sysid": 1,
            "heartbeat_timeout_s": 0.5,
        },
        "vehicle": {"profile": "ardupilot", "airspeed_m_s": 20.0, "r_min_m": 60.0},
        "target": {"sysid": 2},
        "output": {"style": "rates", "rate_hz": 20.0},
        "origin": {
            "lat_deg": ORIGIN.origin_lat_deg,
            "lon_deg": ORIGIN.origin_lon_deg,
            "alt_m": ORIGIN.origin_alt_m,
        },
    }


def _config(port: int) -> object:
    return parse_config(_config_dict(port))


def _read_tlog(path: Path) -> list[tuple[bool, object]]:
    """(sent by the daemon, message) in file order."""
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    while True:
        m = log.recv_match()
        if m is None:
            return out
        out.append((m.get_srcComponent() == 191, m))


def test_loop_engages_streams_stops_on_mode_change_and_survives_link_loss(tmp_path: Path) -> None:
    fake = FakeAutopilot(custom_mode=15)
    cfg = _config(fake.port)
    notifier = RecordingNotifier()
    daemon = Daemon(cfg, log_dir=tmp_path, notifier=notifier, core_factory=ScriptedCore)
    core = daemon.core
    assert isinstance(core, ScriptedCore)
    stop = threading.Event()
    rc: list[int] = []
    th = threading.Thread(target=lambda: rc.append(daemon.run(stop)), daemon=True)
    th.start()
    try:
        fake.wait_for_peer()
        assert fake.raw_first is not None and fake.raw_first[0] == MAVLINK2_MAGIC
        fake.fly(1.5)
        # pilot takes over: LOITER
        fake.custom_mode = 12
        fake.fly(0.6)
        # link loss: no heartbeats for longer than heartbeat_timeout_s, then recovery
        fake.heartbeats_on = False
        fake.fly(1.0)
        fake.heartbeats_on = True
        fake.custom_mode = 15
        fake.fly(1.0)
    finally:
        stop.set()
        th.join(10)
        fake.close()
    assert rc == [0]
    types = [m.get_type() for m in fake.received]
    first = fake.received[0]
    assert (first.get_srcSystem(), first.get_srcComponent()) == (1, 191)
    assert "HEARTBEAT" in types and "SET_ATTITUDE_TARGET" in types
    assert "STATUSTEXT" in types and "NAMED_VALUE_FLOAT" in types
    asked = {
        int(m.param1) for m in fake.received if m.get_type() == "COMMAND_LONG" and m.command == 511
    }
    assert {33, 30, 74} <= asked
    assert "REQUEST_DATA_STREAM" not in types  # it raises whole ArduPilot groups
    hb = [m for m in fake.received if m.get_type() == "HEARTBEAT"]
    assert all(m.type == 18 and m.autopilot == 8 for m in hb)
    # vehicle state decoded on the mission's plane; target arrivals on the vehicle time base
    assert core.vehicles and abs(core.vehicles[-1].pos_enu_m[1] - 100.0) < 0.05
    assert core.targets and np.allclose(core.targets[-1].pos_enu_m, [300, 300, 0], atol=0.05)
    assert core.step_times == sorted(core.step_times)
    assert core.links[:2] == [False, True]
    # systemd: READY once, before any watchdog-irrelevant STOPPING at the very end
    assert notifier.events.count("READY") == 1 and notifier.events[-1] == "STOPPING"
    assert "WATCHDOG" in notifier.events
    # The tlog: after the LOITER heartbeat was received, no setpoint until GUIDED again.
    log = _read_tlog(tmp_path / "companion.tlog")
    assert log and any(sent for sent, _ in log) and any(not sent for sent, _ in log)
    in_loiter = False
    setpoints_in_loiter = 0
    for sent, m in log:
        if not sent and m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
            in_loiter = m.custom_mode == 12
        if sent and in_loiter and m.get_type() == "SET_ATTITUDE_TARGET":
            setpoints_in_loiter += 1
    assert setpoints_in_loiter == 0
    steps = (tmp_path / "steps.csv").read_text().splitlines()
    assert steps[0].startswith("t_s,state,veh_e_m") and steps[0].endswith("extra_col")
    assert len(steps) > 20


def test_latching_target_link_and_reboot(tmp_path: Path) -> None:
    """sysid null: latch the only autopilot heard; target from a second endpoint; a reboot
    (time_boot_ms going backwards) re-requests the streams and keeps core time monotonic."""

    from .fake_autopilot import FakeAutopilot as Fake

    fake = Fake(sysid=7, custom_mode=15)
    target = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target.bind(("127.0.0.1", 0))
    # the daemon listens for the target on its own port; it learns it from us
    lport = free_port()
    cfg = parse_config(
        {
            "link": {"autopilot": f"udpin:127.0.0.1:{free_port()}"},
            "target": {"sysid": 9, "link": f"udpin:127.0.0.1:{lport}"},
            "origin": {
                "lat_deg": ORIGIN.origin_lat_deg,
                "lon_deg": ORIGIN.origin_lon_deg,
                "alt_m": ORIGIN.origin_alt_m,
            },
        }
    )
    daemon = Daemon(cfg, log_dir=tmp_path, core_factory=ScriptedCore)
    core = daemon.core
    assert isinstance(core, ScriptedCore)
    stop = threading.Event()
    th = threading.Thread(target=lambda: daemon.run(stop), daemon=True)
    th.start()
    try:
        # udpin: the autopilot speaks first (the daemon never talks before it latched)
        port = int(cfg.link.autopilot.rsplit(":", 1)[1])
        fake.peer = ("127.0.0.1", port)
        tenc = mav2.MAVLink(None, srcSystem=9, srcComponent=1)
        lat, lon, alt = ORIGIN.to_geodetic(np.array([-50.0, 80.0, 0.0]))
        tmsg = mav2.MAVLink_global_position_int_message(
            0, round(lat * 1e7), round(lon * 1e7), round(alt * 1e3), 0, 0, 0, 0, 0
        )
        for _ in range(4):
            fake.fly(0.5)
            target.sendto(tmsg.pack(tenc), ("127.0.0.1", lport))
        asked_before = sum(1 for m in fake.received if m.get_type() == "COMMAND_LONG")
        t_before = core.step_times[-1]
        fake.boot_offset_ms = -int((time.monotonic() - fake.t0) * 1000) + 500  # reboot
        fake.fly(1.0)
    finally:
        stop.set()
        th.join(10)
        fake.close()
        target.close()
    assert daemon.decoder.pin.pinned == (7, 1)
    first = fake.received[0]
    assert first.get_srcSystem() == 7  # our heartbeat carries the latched vehicle's sysid
    assert core.targets and np.allclose(core.targets[-1].pos_enu_m, [-50, 80, 0], atol=0.05)
    # target sysid 2 on the autopilot link is not the configured target (9): never believed
    assert all(abs(t.pos_enu_m[0] + 50.0) < 0.1 for t in core.targets)
    asked_after = sum(1 for m in fake.received if m.get_type() == "COMMAND_LONG")
    assert asked_after > asked_before
    assert daemon.decoder.clock.reboots == 1
    assert core.step_times == sorted(core.step_times) and core.step_times[-1] > t_before
    # the reboot starts the streams again from output.rate_hz, and tells the core its period
    assert core.control_periods_s == [1.0 / cfg.output.rate_hz] * 2


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_latency_ring_keeps_the_last_n_in_a_buffer_allocated_at_start() -> None:
    from companion.app.daemon import LatencyRing, _percentiles_ms

    ring = LatencyRing(5)
    assert len(ring) == 0 and ring.values() == []
    assert all(math.isnan(x) for x in _percentiles_ms(ring))
    for k in range(1, 4):
        ring.append(k * 1e-3)
    assert ring.values() == [1e-3, 2e-3, 3e-3]
    for k in range(4, 9):
        ring.append(k * 1e-3)
    assert len(ring) == 5 and sorted(ring.values()) == pytest.approx([4e-3, 5e-3, 6e-3, 7e-3, 8e-3])
    p50, p99 = _percentiles_ms(ring)
    assert p50 == pytest.approx(6.0) and p99 == pytest.approx(8.0)


def test_a_log_directory_that_cannot_be_made_refuses_the_start(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """A regular file where the directory should be: named, exit 2, no traceback, nothing made."""
    from companion.app.daemon import run

    (tmp_path / "file").write_text("not a directory\n")
    where = tmp_path / "file" / "sub"
    with caplog.at_level("DEBUG"):
        assert run(_config(9), log_dir=where, core_factory=ScriptedCore) == 2
    assert f"log directory {str(where)!r} (log.dir or --log-dir): cannot write there" in caplog.text
    assert "Traceback" not in caplog.text and "daemon failed" not in caplog.text
    assert (tmp_path / "file").read_text() == "not a directory\n"


def test_a_refused_stream_rate_is_logged_naming_the_rate_and_the_cause(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """ArduPlane DENIES an interval under 1.25 loop periods (sitl_stub models it): the daemon
    says so, for its own requests only (another component's refusal is not reported)."""
    fake = FakeAutopilot(custom_mode=15)
    daemon = Daemon(_config(fake.port), core_factory=ScriptedCore)
    stop = threading.Event()
    th = threading.Thread(target=lambda: daemon.run(stop), daemon=True)
    with caplog.at_level("WARNING", logger="companion"):
        th.start()
        try:
            fake.wait_for_peer()
            fake.fly(0.5)
            fake.send(mav2.MAVLink_command_ack_message(511, 4, 0, 0, 1, 190))  # not ours
            fake.send(mav2.MAVLink_command_ack_message(511, 4, 0, 0, 255, 0))  # a GCS's
            fake.send(mav2.MAVLink_command_ack_message(511, 0, 0, 0, 1, 191))  # accepted
            for _ in range(12):  # ours, DENIED: logged the 1st and the 10th time
                fake.send(mav2.MAVLink_command_ack_message(511, 2, 0, 0, 1, 191))
            fake.send(mav2.MAVLink_command_ack_message(400, 4, 0, 0, 1, 191))  # another command
            fake.fly(0.5)
        finally:
            stop.set()
            th.join(10)
            fake.close()
    refusals = [r.getMessage() for r in caplog.records if "refused" in r.getMessage()]
    stream = "autopilot refused a stream rate (MAV_CMD_SET_MESSAGE_INTERVAL: MAV_RESULT_DENIED)"
    assert refusals == [
        stream + ": a stream is not at the rate asked",
        stream + " (10 times so far): a stream is not at the rate asked",
        "autopilot refused MAV_CMD_COMPONENT_ARM_DISARM: MAV_RESULT_FAILED",
    ]
    assert daemon.refusals == {(511, 2): 12, (400, 4): 1}


def test_a_stream_rate_above_arduplane_s_cap_is_named_as_the_cause(
    caplog: pytest.LogCaptureFixture,
) -> None:
    from companion.link.decode import Refusal

    cfg = parse_config({**_config_dict(9), "output": {"style": "rates", "rate_hz": 50.0}})
    daemon = Daemon(cfg, core_factory=ScriptedCore)
    daemon.autopilot = type("Conn", (), {"source_system": 1})()  # type: ignore[assignment]
    with caplog.at_level("WARNING", logger="companion"):
        daemon._refused(Refusal(511, 2, 1, 191))
    assert "output.rate_hz = 50 Hz is above ArduPlane's 0.8 x SCHED_LOOP_RATE" in caplog.text


def test_a_refused_stream_rate_is_lowered_while_the_positions_stay_slow(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """The fake refuses intervals under 25 ms as ArduPlane does at SCHED_LOOP_RATE 50 and keeps
    streaming at 5 Hz: the daemon asks 40 Hz about JUDGE_AFTER_S later, position and attitude
    only (HOME_POSITION's requests are not repeated), and then stops lowering."""
    fake = FakeAutopilot(custom_mode=15)
    cfg = parse_config({**_config_dict(fake.port), "output": {"style": "rates", "rate_hz": 50.0}})
    daemon = Daemon(cfg, core_factory=ScriptedCore)
    stop = threading.Event()
    th = threading.Thread(target=lambda: daemon.run(stop), daemon=True)
    answered = 0
    with caplog.at_level("INFO", logger="companion"):
        th.start()
        try:
            fake.wait_for_peer()
            end = time.monotonic() + 4.0
            while time.monotonic() < end:
                fake.fly(0.2, rate_hz=5.0, heartbeat_every=1, steady=True)
                asks = [m for m in fake.received if m.get_type() == "COMMAND_LONG"]
                for m in asks[answered:]:
                    result = 2 if m.command == 511 and 0 < m.param2 < 25_000 else 0
                    fake.send(mav2.MAVLink_command_ack_message(m.command, result, 0, 0, 1, 191))
                answered = len(asks)
        finally:
            stop.set()
            th.join(10)
            fake.close()
    intervals = [
        (int(m.param1), m.param2)
        for m in fake.received
        if m.get_type() == "COMMAND_LONG" and m.command == 511
    ]
    position_us = [us for mid, us in intervals if mid == 33]
    assert position_us[0] == 20_000 and position_us[-1] == 25_000
    assert set(position_us) == {20_000.0, 25_000.0}  # lowered once, to ArduPlane's fastest
    first_lowered = intervals.index((33, 25_000.0))
    assert (242, 2e6) not in intervals[first_lowered:]  # HOME_POSITION's are not asked again
    assert (30, 25_000.0) in intervals[first_lowered:]  # attitude with the position
    lowered = [r.getMessage() for r in caplog.records if "asking" in r.getMessage()]
    assert len(lowered) == 1, lowered
    found = re.fullmatch(
        r"positions at ([0-9.]+) Hz after a refused stream rate of 50 Hz: asking 40 Hz",
        lowered[0],
    )
    assert found is not None, lowered[0]
    assert 4.0 <= float(found.group(1)) <= 5.1  # the fake's 5 Hz, judged on their stamps
    assert daemon.stream_rate.asked_hz == 40.0 and not daemon.stream_rate.exhausted
    assert daemon.period_s == pytest.approx(1 / 40.0)  # steps on the 40 Hz samples
    core = daemon.core
    assert isinstance(core, ScriptedCore)
    assert core.control_periods_s == [1 / 50.0, 1 / 40.0]  # and flies each command for 25 ms
