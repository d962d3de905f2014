"""TlogWriter writes what pymavlink (and mavlogdump.py) read back as a .tlog."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from companion.app.tlog import TlogWriter

T0_US = 1_765_500_000_000_000  # a date in Dec 2025, in microseconds


def _packets() -> list[bytes]:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=191)
    out = [
        mav.heartbeat_encode(
            mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0
        ).pack(mav),
        mav.named_value_float_encode(1234, b"radial_err", 3.25).pack(mav),
        mav.statustext_encode(mavlink2.MAV_SEVERITY_NOTICE, b"companion: engaged").pack(mav),
        mav.global_position_int_encode(
            5000, 473977420, 85455940, 600000, 100000, 0, 0, 0, 9000
        ).pack(mav),
    ]
    return out


def _write(path: Path) -> list[bytes]:
    packets = _packets()
    with TlogWriter(path) as w:
        for i, p in enumerate(packets):
            w.write(p, T0_US + 250_000 * i)
        assert w.records == len(packets)
    return packets


def test_layout_is_big_endian_usec_then_raw_packet(tmp_path: Path) -> None:
    path = tmp_path / "a.tlog"
    packets = _write(path)
    data = path.read_bytes()
    offset = 0
    for i, p in enumerate(packets):
        (stamp,) = struct.unpack(">Q", data[offset : offset + 8])
        assert stamp == T0_US + 250_000 * i
        assert data[offset + 8 : offset + 8 + len(p)] == p
        offset += 8 + len(p)
    assert offset == len(data)


def test_pymavlink_reads_it_back(tmp_path: Path) -> None:
    path = tmp_path / "b.tlog"
    _write(path)
    log = mavutil.mavlink_connection(str(path))
    got = []
    while (m := log.recv_match()) is not None:
        got.append(m)
    log.close()
    assert [m.get_type() for m in got] == [
        "HEARTBEAT",
        "NAMED_VALUE_FLOAT",
        "STATUSTEXT",
        "GLOBAL_POSITION_INT",
    ]
    assert [m._timestamp for m in got] == pytest.approx(
        [(T0_US + 250_000 * i) * 1e-6 for i in range(4)]
    )
    assert got[1].name == "radial_err" and got[1].value == pytest.approx(3.25)
    assert got[2].text == "companion: engaged"
    assert got[3].lat == 473977420 and got[0].get_srcComponent() == 191


def test_reopening_appends(tmp_path: Path) -> None:
    path = tmp_path / "c.tlog"
    first = _write(path)
    second = _write(path)
    assert path.stat().st_size == sum(8 + len(p) for p in first + second)


def test_bad_input_is_refused(tmp_path: Path) -> None:
    w = TlogWriter(tmp_path / "d.tlog")
    with pytest.raises(ValueError, match="t_unix_us"):
        w.write(_packets()[0], -1)
    with pytest.raises(ValueError, match="raw_packet"):
        w.write(b"", T0_US)
    w.close()
    w.close()
    with pytest.raises(ValueError, match="closed"):
        w.write(_packets()[0], T0_US)


def test_mavlogdump_reads_it(tmp_path: Path) -> None:
    script = Path(sys.executable).with_name("mavlogdump.py")
    if not script.exists():
        pytest.skip(f"mavlogdump.py is not installed next to {sys.executable}")
    path = tmp_path / "e.tlog"
    _write(path)
    out = subprocess.run(
        [sys.executable, str(script), "--types", "NAMED_VALUE_FLOAT,STATUSTEXT", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    assert "radial_err" in out and "companion: engaged" in out
    assert "HEARTBEAT" not in out


def test_flush_policy_bounds_what_a_crash_loses(tmp_path: Path) -> None:
    pkt = _packets()[0]
    eager = TlogWriter(tmp_path / "eager.tlog", flush_interval_s=0.0)
    eager.write(pkt, T0_US)
    # Flushed at once: another reader (or a post-crash inspection) sees the record.
    assert (tmp_path / "eager.tlog").stat().st_size == 8 + len(pkt)
    lazy = TlogWriter(tmp_path / "lazy.tlog", flush_interval_s=3600.0)
    lazy.write(pkt, T0_US)
    assert (tmp_path / "lazy.tlog").stat().st_size == 0  # still in the buffer
    lazy.flush()
    assert (tmp_path / "lazy.tlog").stat().st_size == 8 + len(pkt)
    eager.close()
    lazy.close()
    with pytest.raises(ValueError, match="flush_interval_s"):
        TlogWriter(tmp_path / "x.tlog", flush_interval_s=-1.0)
