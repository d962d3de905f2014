"""MAVLink 2 signing on real ArduPlane SITL (issue 11; docs/operations.md "MAVLink 2 signing").

The pilot installs a key with SETUP_SIGNING on SERIAL0 (channel 0, which ArduPilot's
accept_unsigned_callback always lets in: GCS_Signing.cpp) before arming; from then on ArduPlane
signs everything and its other ports, SERIAL1 to the daemon included, take only signed frames
(RADIO_STATUS / RADIO excepted). Then, on one flight:

1. the daemon with the same key flies a rates engagement in GUIDED: every frame it sent and
   every frame it read from ArduPlane is signed with the key, it counted no unsigned or badly
   signed frame, and ArduPlane's roll followed the commanded roll;
2. the daemon with another key: everything from ArduPlane is refused (counted), it never
   engages or sends a setpoint; and a setpoint stream signed with the wrong key is ignored by
   ArduPlane (it keeps its own GUIDED loiter bank) where the same stream signed with the right
   key rolls it the other way.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import signal
import struct
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil

from companion.link.decode import READ_TYPES
from tests.e2e.harness import free_udp_port, read_tlog
from tests.real_sitl import flight
from tests.real_sitl.firmware import (
    ARDUPLANE_MODES,
    Pilot,
    arduplane,
    arduplane_binary,
    takeoff_arduplane,
)
from tests.real_sitl.test_arduplane import VEHICLE

_binary = arduplane_binary()
pytestmark = [
    pytest.mark.real_sitl,
    pytest.mark.timeout(1800),
    pytest.mark.skipif(_binary is None, reason="ARDUPLANE_SITL is not set"),
    pytest.mark.skipif(
        _binary is not None and not _binary.is_file(), reason=f"ARDUPLANE_SITL={_binary}: no file"
    ),
]
SPEEDUP = float(os.environ.get("REAL_SITL_SPEEDUP", "3"))
GUIDED, LOITER = ARDUPLANE_MODES["GUIDED"], ARDUPLANE_MODES["LOITER"]
KEY = hashlib.sha256(b"companion real_sitl signing test").digest()  # MAVProxy's passphrase rule
WRONG_KEY = hashlib.sha256(b"not the aircraft's key").digest()
EPOCH_2015_S = 1_420_070_400
FLY_S = 90.0  # vehicle seconds of the signed engagement
INJECT_ROLL_DEG = -35.0  # left bank: ArduPlane's own GUIDED loiter banks right (clockwise)


def _stamp_now() -> int:
    return int((time.time() - EPOCH_2015_S) * 1e5)


def _signed_with(raw: bytes, key: bytes) -> bool:
    return (
        len(raw) > 13
        and raw[0] == 0xFD
        and bool(raw[2] & 0x01)
        and hashlib.sha256(key + raw[:-6]).digest()[:6] == raw[-6:]
    )


def _frame_stamp(raw: bytes) -> int:
    lo, hi = struct.unpack("<IH", raw[-12:-6])
    return int(lo + (hi << 32))


def install_key(pilot: Pilot, key: bytes, timeout_s: float = 30.0) -> None:
    """SETUP_SIGNING on the pilot's channel 0 until ArduPlane's frames carry signatures."""
    seen: list[bytes] = []
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        pilot.conn.mav.setup_signing_send(pilot.sysid, 1, key, _stamp_now())
        pilot.pump(2.0, on_msg=lambda m: seen.append(bytes(m.get_msgbuf())))
        if any(_signed_with(raw, key) for raw in seen):
            return
    raise AssertionError("ArduPlane never signed its frames after SETUP_SIGNING")


@pytest.fixture(scope="module")
def flying(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Pilot, int, Path]]:
    """ArduPlane with the key installed, in TAKEOFF's loiter at 100 m; SERIAL1 -> ``port``."""
    base = tmp_path_factory.mktemp("signing")
    port = free_udp_port()
    with arduplane(base / "sitl", port, SPEEDUP) as (_proc, pilot):
        pilot.request_streams()
        pilot.wait("leave INITIALISING", lambda: pilot.mode() not in (None, 16), 120.0,
                   every=pilot.request_streams, every_s=5.0)  # fmt: skip
        install_key(pilot, KEY)  # refused while armed (handle_setup_signing): before take-off
        takeoff_arduplane(pilot)
        yield pilot, port, base


def _config(work: Path, port: int, tport: int, key: bytes) -> dict[str, Any]:
    key_file = work / "mavlink-signing.key"
    key_file.write_text(key.hex() + "\n")
    key_file.chmod(0o400)
    return flight.daemon_config(
        "ardupilot_hale_time_optimal_rates.yaml",
        f"udpin:127.0.0.1:{port}",
        tport,
        vehicle=VEHICLE,
        guidance={"radius": 150.0},
        link={
            "autopilot_sysid": 1,
            "signing_key_file": str(key_file),
            "signing_state_file": str(work / "state" / "mavlink-signing-timestamp"),
            # flight.fly's scripted target cannot sign; the autopilot link is what is tested
            "signing_unsigned_target_link": True,
        },
    )


def _stop(proc: Any) -> None:
    """SIGTERM, so that the daemon logs its counters and saves its timestamp."""
    proc.send_signal(signal.SIGTERM)
    proc.wait(20)


def _counts(log_text: str) -> dict[str, int]:
    """The daemon's last ``signing: accepted N, ...`` line."""
    lines = re.findall(r"signing: ((?:[a-z_]+ \d+(?:, )?)+)$", log_text, flags=re.M)
    assert lines, "no signing counters in the daemon's log"
    return {k: int(v) for k, v in re.findall(r"([a-z_]+) (\d+)", lines[-1])}


def _roll_of(q: Any) -> float:
    w, x, y, z = (float(c) for c in q)
    return math.degrees(math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)))


def test_signed_daemon_flies_and_every_frame_is_signed(
    flying: tuple[Pilot, int, Path],
) -> None:
    pilot, port, base = flying
    work = base / "signed"
    work.mkdir()
    tport = free_udp_port()
    cfg = _config(work, port, tport, KEY)
    with flight.daemon(work, cfg) as d:
        flight.fly(pilot, flight.still(), tport, engage=lambda: pilot.set_mode_arduplane("GUIDED"),
                   engage_mode=GUIDED, duration_s=FLY_S, daemon_proc=d)  # fmt: skip
        pilot.set_mode_arduplane("LOITER")
        pilot.wait("LOITER", lambda: pilot.mode() == LOITER, 30.0,
                   every=lambda: pilot.set_mode_arduplane("LOITER"))  # fmt: skip
        _stop(d)
    counts = _counts((work / "daemon.log").read_text())
    records = read_tlog(work / "log" / "companion.tlog")
    sent = [m for _, s, m in records if s]
    from_ap = [(t, m) for t, s, m in records if not s and m.get_srcSystem() == 1]
    sent_ok = sum(_signed_with(bytes(m.get_msgbuf()), KEY) for m in sent)
    ap_ok = sum(_signed_with(bytes(m.get_msgbuf()), KEY) for _, m in from_ap)
    # the frames of the types the daemon reads were each verified; the others were dropped
    # before decoding (link/prefilter.py), and are in the tlog only
    read = [m for _, m in from_ap if m.get_type() in READ_TYPES]
    # ArduPlane's roll against the commanded one a roll-loop delay later (the tlog's wall time);
    # the delay is fitted over 0..1 s of vehicle time (run 1: 0.4 s, median 2.8 deg off)
    cmd = [(t, _roll_of(m.q)) for t, s, m in records if s and m.get_type() == "SET_ATTITUDE_TARGET"]
    att = [(t, math.degrees(m.roll)) for t, m in from_ap if m.get_type() == "ATTITUDE"]
    assert cmd, "the signed daemon never sent a setpoint"
    ct = np.array([c[0] for c in cmd])
    fits = []
    for lag_sim_s in np.arange(0.0, 1.001, 0.05):
        pairs = []
        for t, roll in att:
            k = int(np.searchsorted(ct, t - lag_sim_s / SPEEDUP)) - 1
            if k >= 0 and t > ct[0] + 5.0 / SPEEDUP and t - ct[k] < 0.5:
                pairs.append((cmd[k][1], roll))
        c, m = np.array(pairs).T
        fits.append((float(np.median(np.abs(m - c))), float(lag_sim_s), c, m))
    med_err, lag_s, c_deg, m_deg = min(fits, key=lambda f: f[0])
    err = np.abs(m_deg - c_deg)
    corr = float(np.corrcoef(c_deg, m_deg)[0, 1])
    u_max = VEHICLE["airspeed_m_s"] / VEHICLE["r_min_m"]
    reversals, approach_s = flight.approach_reversals(work / "log", u_max)
    flight.report(
        "arduplane signing, right key",
        f"sent {len(sent)} frames ({sent_ok} signed with the key), {len(cmd)} setpoints; read "
        f"{len(from_ap)} from ArduPlane ({ap_ok} signed with the key, {len(read)} of types read); "
        f"counters {counts}; roll "
        f"commanded {c_deg.min():.1f}..{c_deg.max():.1f} deg (std {c_deg.std():.1f}), "
        f"ArduPlane's roll {lag_s:.2f} s later off by median {med_err:.1f} deg "
        f"(p90 {np.percentile(err, 90):.1f}), correlation {corr:.2f}, {reversals} bank "
        f"reversals in the {approach_s:.1f} s approach",
    )
    assert sent and sent_ok == len(sent)
    assert from_ap and ap_ok == len(from_ap)
    assert counts.get("accepted", 0) >= len(read) > 100
    assert counts.get("unsigned", 0) == 0 and counts.get("bad_signature", 0) == 0
    assert c_deg.max() - c_deg.min() > 10.0  # the commands varied: the comparison means something
    assert med_err < 5.0 and lag_s <= 0.8
    assert (work / "state" / "mavlink-signing-timestamp").read_text().strip().isdigit()
    # 0.78-0.79 while the capture's straight leg was flown as alternating full bank, which the
    # roll loop cannot follow (23 reversals in 20 s); the correction horizon ended it
    # (docs/design.md, docs/real_sitl.md)
    assert corr > 0.8


def _inject(pilot: Pilot, inj: Any, key: bytes, stamp: int, duration_s: float) -> list[float]:
    """Stream SET_ATTITUDE_TARGET (roll INJECT_ROLL_DEG, 0xC6) signed with ``key`` from the
    daemon's port for ``duration_s`` of vehicle time; ArduPlane's roll over its second half."""
    inj.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda *_: True,
                      initial_timestamp=stamp, link_id=9)  # fmt: skip
    q = [float(c) for c in mav2_quat(math.radians(INJECT_ROLL_DEG))]
    t0 = pilot.time_boot_s() or 0.0
    rolls: list[float] = []
    while (pilot.time_boot_s() or 0.0) < t0 + duration_s:
        inj.recv_match(blocking=False)
        inj.mav.set_attitude_target_send(0, 1, 1, 0xC6, q, 0.0, 0.0, 0.0, 0.0)
        pilot.pump(0.1 / SPEEDUP)
        assert pilot.last is not None
        a = pilot.last.get("ATTITUDE")
        if a is not None and (pilot.time_boot_s() or 0.0) > t0 + duration_s / 2:
            rolls.append(math.degrees(a.roll))
    return rolls


def mav2_quat(roll_rad: float) -> tuple[float, float, float, float]:
    return (math.cos(roll_rad / 2), math.sin(roll_rad / 2), 0.0, 0.0)


def test_wrong_key_gets_nothing_and_arduplane_ignores_its_setpoints(
    flying: tuple[Pilot, int, Path],
) -> None:
    pilot, port, base = flying
    work = base / "wrong"
    work.mkdir()
    tport = free_udp_port()
    cfg = _config(work, port, tport, WRONG_KEY)
    with flight.daemon(work, cfg) as d:
        pilot.set_mode_arduplane("GUIDED")
        pilot.wait("GUIDED", lambda: pilot.mode() == GUIDED, 30.0,
                   every=lambda: pilot.set_mode_arduplane("GUIDED"))  # fmt: skip
        t0 = pilot.time_boot_s() or 0.0
        pilot.wait("30 s in GUIDED", lambda: (pilot.time_boot_s() or 0.0) > t0 + 30.0, 120.0)
        assert d.poll() is None, "the daemon died"
        _stop(d)
    text = (work / "daemon.log").read_text()
    counts = _counts(text)
    records = read_tlog(work / "log" / "companion.tlog")
    sent_types = {m.get_type() for _, s, m in records if s}
    steps = work / "log" / "steps.csv"
    step_rows = max(0, len(steps.read_text().splitlines()) - 1) if steps.exists() else 0
    # The same port, as the daemon would send: setpoints signed with the wrong key, then right.
    inj = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1,
                                     source_component=191, dialect="ardupilotmega")  # fmt: skip
    try:
        first = inj.recv_match(blocking=True, timeout=10.0)
        assert first is not None, "ArduPlane's SERIAL1 sent nothing to the daemon's port"
        stamp = _frame_stamp(bytes(first.get_msgbuf())) + 1000  # ArduPlane's clock runs ahead
        wrong = _inject(pilot, inj, WRONG_KEY, stamp, 12.0)
        right = _inject(pilot, inj, KEY, stamp + 10_000, 12.0)
    finally:
        inj.close()
    flight.report(
        "arduplane signing, wrong key",
        f"daemon counters {counts}, sent types {sorted(sent_types)}, steps {step_rows}; "
        f"ArduPlane's roll under roll {INJECT_ROLL_DEG:.0f} deg setpoints: wrong key "
        f"{np.mean(wrong):.1f} deg (its own loiter), right key {np.mean(right):.1f} deg",
    )
    assert counts.get("accepted", 0) == 0 and counts.get("bad_signature", 0) > 10
    assert "first heartbeat" not in text and "supervision" not in text
    assert sent_types <= {"HEARTBEAT"} and step_rows == 0
    assert wrong and right
    # its own GUIDED loiter (clockwise: a right bank), far from the commanded left bank
    assert np.mean(wrong) > INJECT_ROLL_DEG + 20.0
    assert abs(np.mean(right) - INJECT_ROLL_DEG) < 8.0
