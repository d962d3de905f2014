"""The envelope monitor on real firmware (issue 13): a deliberately wrong encoding is caught.

The daemon runs through ``tests/real_sitl/wrong_encoding.py`` (a test-only wrapper that patches
the encoder, then runs the normal CLI): on ArduPlane the old SET_ATTITUDE_TARGET 0x47 with the
heading as the yaw (the plane banks and flies straight away), on PX4 body rates with a fixed
thrust (it slows and sinks). The monitor must trip before the aircraft leaves the height band,
and no setpoint may leave after the trip. Figures go to ``REAL_SITL_REPORT`` (docs/real_sitl.md).
"""

from __future__ import annotations

import contextlib
import csv
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from tests.e2e.harness import REPO, free_udp_port, read_tlog
from tests.real_sitl import flight
from tests.real_sitl.firmware import (
    ARDUPLANE_MODES,
    PX4_MAIN_OFFBOARD,
    arduplane,
    arduplane_binary,
    process,
    px4,
    px4_dir,
    takeoff_arduplane,
    takeoff_px4,
)

pytestmark = [pytest.mark.real_sitl, pytest.mark.timeout(1800)]
SPEEDUP = float(os.environ.get("REAL_SITL_SPEEDUP", "3"))
BAND_M = 30.0  # envelope.height_band_m (default)
FLY_S = 60.0
SETPOINTS = ("SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_GLOBAL_INT", "COMMAND_INT")


def _skip_unless(ok: bool, why: str) -> Any:
    return pytest.mark.skipif(not ok, reason=why)


@contextlib.contextmanager
def wrong_daemon(workdir: Path, cfg: dict[str, Any], kind: str) -> Iterator[Any]:
    path = workdir / "companion.yaml"
    path.write_text(yaml.safe_dump(cfg))
    cmd = [sys.executable, "-m", "tests.real_sitl.wrong_encoding", kind, "run",
           "--config", str(path), "--log-dir", str(workdir / "log")]  # fmt: skip
    with process(cmd, REPO, workdir / "daemon.log") as proc:
        yield proc


def _check(name: str, rec: flight.Record, log: Path) -> str:
    with (log / "steps.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    trips = [(float(r["t_s"]), r["envelope"]) for r in rows if r.get("envelope")]
    assert len(trips) == 1, f"{name}: trips {trips}"
    t_trip, text = trips[0]
    assert rec.engaged_t_s is not None
    t, pos, _ = rec.arrays()
    h0 = float(pos[0, 2])
    before = t <= t_trip
    h_trip = float(np.interp(t_trip, t, pos[:, 2]))
    a_t, a = np.array(rec.airspeed_t_s), np.array(rec.airspeed_m_s)
    v_trip = float(np.interp(t_trip, a_t, a)) if len(a) else float("nan")
    line = (
        f"{name}: '{text}' {t_trip - rec.engaged_t_s:.1f} s after the engagement, height "
        f"{h_trip:.1f} m (engaged {h0:.1f} m), airspeed {v_trip:.1f} m/s; lowest before it "
        f"{pos[before, 2].min():.1f} m"
    )
    flight.report(name, line)
    # caught before the aircraft left the band around its engaged height
    assert np.all(np.abs(pos[before, 2] - h0) <= BAND_M), line
    # not one setpoint after the trip (the tlog in the daemon's processing order)
    tripped, after = False, 0
    for _, sent, m in read_tlog(log / "companion.tlog"):
        if sent and m.get_type() == "STATUSTEXT" and m.text.startswith("envelope:"):
            assert m.severity == 2
            tripped = True
        elif sent and tripped and m.get_type() in SETPOINTS:
            after += 1
    assert tripped and after == 0, f"{name}: {after} setpoints after the trip"
    return text


@_skip_unless(arduplane_binary() is not None, "ARDUPLANE_SITL is not set")
def test_arduplane_old_0x47_encoding_is_caught(tmp_path: Path) -> None:
    port, tport = free_udp_port(), free_udp_port()
    vehicle = {"airspeed_m_s": 23.5, "turn_efficiency": 0.70, "r_min_m": 85.0}
    cfg = flight.daemon_config("ardupilot_hale_time_optimal_rates.yaml",
                               f"udpin:127.0.0.1:{port}", tport, vehicle=vehicle,
                               guidance={"radius": 200.0})  # fmt: skip
    with arduplane(tmp_path / "sitl", port, SPEEDUP) as (_proc, pilot):
        takeoff_arduplane(pilot)
        with wrong_daemon(tmp_path, cfg, "arduplane-0x47") as d:
            rec = flight.fly(pilot, flight.still(), tport,
                             engage=lambda: pilot.set_mode_arduplane("GUIDED"),
                             engage_mode=ARDUPLANE_MODES["GUIDED"], duration_s=FLY_S,
                             daemon_proc=d)  # fmt: skip
    text = _check("envelope arduplane 0x47", rec, tmp_path / "log")
    assert text.startswith(("envelope: turn", "envelope: no progress")), text


@_skip_unless(px4_dir() is not None, "PX4_SITL_DIR is not set")
def test_px4_body_rates_with_fixed_thrust_are_caught(tmp_path: Path) -> None:
    tport = free_udp_port()
    vehicle = {"airspeed_m_s": 14.0, "r_min_m": 30.0, "roll_limit_deg": 45.0}
    cfg = flight.daemon_config("px4_hale_path.yaml", "udpin:127.0.0.1:14540", tport,
                               vehicle=vehicle, guidance={"radius": 60.0})  # fmt: skip
    with px4(tmp_path / "sitl") as (_proc, pilot):
        takeoff_px4(pilot)
        with wrong_daemon(tmp_path, cfg, "px4-rates") as d:
            rec = flight.fly(pilot, flight.still(north_m=300.0), tport,
                             engage=lambda: pilot.set_mode_px4(PX4_MAIN_OFFBOARD),
                             engage_mode=PX4_MAIN_OFFBOARD << 16, duration_s=FLY_S,
                             daemon_proc=d)  # fmt: skip
    text = _check("envelope px4 rates", rec, tmp_path / "log")
    assert text.startswith(("envelope: airspeed", "envelope: height", "envelope: turn")), text
