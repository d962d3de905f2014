"""`companion demo` end to end, shortened: real daemon and simulator on 127.0.0.1."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from companion.app import demo

pytestmark = pytest.mark.e2e


def _processes_mentioning(text: str) -> list[int]:
    """Pids whose command line contains ``text`` (the run's own files are in both children's)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if text in cmdline:
            found.append(int(entry.name))
    return found


def test_short_demo_writes_logs_scores_and_cleans_up(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_dir = tmp_path / "run"
    rc = demo.main(["--duration", "40", "--speed", "4", "--out-dir", str(out_dir)])
    text = capsys.readouterr().out
    # 40 s is too short to capture (that needs 60 s on the circle): a failed mission, no crash.
    assert rc == 1, text
    assert "MISSION FAILED" in text and "not captured" in text
    assert "crash" not in text and "exited with status" not in text, text
    for name in ("steps.csv", "truth.csv", "companion.tlog", "daemon.log", "scenario.yaml"):
        assert (out_dir / name).stat().st_size > 0, name
        assert str(out_dir / name) in text
    assert "time per state" in text and "DISENGAGED" in text
    # The daemon engaged after the scripted pilot switch to GUIDED at 10 s.
    from companion.app.scorecard import read_columns

    states = set(read_columns(out_dir / "steps.csv")["state"].tolist())
    assert {"DISENGAGED", "TRACKING"} <= states
    assert "TRIPPED" not in states  # issue 13: the demo raises no envelope false alarm
    # The tlog holds the daemon's own packets (component 191) and the autopilot's.
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(out_dir / "companion.tlog"))
    sources = set()
    while (m := log.recv_match(type=["HEARTBEAT", "STATUSTEXT"])) is not None:
        sources.add((m.get_type(), m.get_srcSystem(), m.get_srcComponent()))
    log.close()
    assert ("HEARTBEAT", 1, 191) in sources and ("HEARTBEAT", 1, 1) in sources
    assert ("STATUSTEXT", 1, 191) in sources
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        assert "plot            skipped" in text
    else:
        assert (out_dir / "plot.png").stat().st_size > 0
    assert _processes_mentioning(str(out_dir)) == []


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def test_ctrl_c_stops_both_children(tmp_path: Path) -> None:
    """Also when started as a job-less shell starts a background job: with SIGINT ignored."""
    out_dir = tmp_path / "run"
    code = "import sys; from companion.app.demo import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            code,
            "--duration",
            "600",
            "--speed",
            "2",
            "--out-dir",
            str(out_dir),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_ignore_sigint,
    )
    try:
        deadline = time.monotonic() + 60.0
        while not (out_dir / "truth.csv").exists():  # both children are running
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the simulator never started"
            time.sleep(0.1)
        assert len(_processes_mentioning(str(out_dir))) >= 2
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130
        assert "interrupted" in err
        assert _processes_mentioning(str(out_dir)) == []
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        for pid in _processes_mentioning(str(out_dir)):
            os.kill(pid, signal.SIGKILL)
