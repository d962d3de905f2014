"""A stream recorded from real PX4 v1.16 SITL (SIH airplane, release/1.16 b67c65bfe6),
replayed through the decoder: the state messages, HEARTBEAT and the setpoint echoes PX4 sends
to an onboard link (data/px4_v1_16_sih_restart.tlog.gz, recorded by tests/real_sitl's restart
case: 40 s of one PX4 process, then a new one).

Its ATTITUDE_TARGET and POSITION_TARGET_LOCAL_NED carry the last setpoint's stamp: up to
41.8 s behind ATTITUDE here. Fed to the clock they were taken for reboots (659 in 150 s).
"""

from __future__ import annotations

import gzip
import itertools
import struct
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.core_types import VehicleSample
from companion.geometry.geodesy import LocalFrame
from companion.link.decode import LinkDecoder, LinkEvent
from companion.link.identity import AutopilotPin, TargetFilter

DATA = Path(__file__).parent / "data" / "px4_v1_16_sih_restart.tlog.gz"


def _replay() -> list[tuple[float, Any]]:
    raw = gzip.decompress(DATA.read_bytes())
    parser = mav2.MAVLink(None)
    parser.robust_parsing = True
    out: list[tuple[float, Any]] = []
    i = 0
    while i + 8 <= len(raw):
        (t_us,) = struct.unpack(">Q", raw[i : i + 8])
        i += 8
        # one MAVLink 2 frame: 10-byte header + payload + 2 CRC (+ 13 signature if flagged)
        length = raw[i + 1]
        n = 12 + length + (13 if raw[i + 2] & 0x01 else 0)
        msgs = parser.parse_buffer(raw[i : i + n]) or []
        out.extend((t_us * 1e-6, m) for m in msgs)
        i += n
    return out


def test_the_recording_has_stale_setpoint_stamps_and_one_restart() -> None:
    msgs = _replay()
    kinds = {m.get_type() for _, m in msgs}
    assert {"ATTITUDE", "GLOBAL_POSITION_INT", "ATTITUDE_TARGET", "HEARTBEAT"} <= kinds
    last_att, worst_lag, back_steps = None, 0, 0
    for _, m in msgs:
        if m.get_type() == "ATTITUDE":
            if last_att is not None and m.time_boot_ms < last_att - 10_000:
                back_steps += 1  # the second PX4 process starts its clock again
            last_att = m.time_boot_ms
        elif m.get_type() == "ATTITUDE_TARGET" and last_att is not None:
            worst_lag = max(worst_lag, last_att - m.time_boot_ms)
    assert worst_lag > 10_000 and back_steps == 1


def test_decoding_real_px4_sees_the_one_restart_and_keeps_time_with_its_stamps() -> None:
    msgs = _replay()
    home = next(m for _, m in msgs if m.get_type() == "HOME_POSITION")
    d = LinkDecoder(
        profile="px4",
        style="path",
        pin=AutopilotPin(1, 1),
        target=TargetFilter(2, None),
        target_source="global_position_int",
        frame=LocalFrame(home.latitude * 1e-7, home.longitude * 1e-7, home.altitude * 1e-3),
        default_airspeed_m_s=14.0,
    )
    reboots = 0
    samples: list[tuple[float, float, int]] = []  # (arrival, t_s, the message's own stamp)
    for mono, m in msgs:
        for ev in d.handle(m, mono):
            if isinstance(ev, LinkEvent) and ev.kind == "reboot":
                reboots += 1
            elif isinstance(ev, VehicleSample):
                samples.append((mono, ev.t_s, m.time_boot_ms))
    assert reboots == 1
    t = [s[1] for s in samples]
    assert all(b >= a for a, b in itertools.pairwise(t))  # never backwards
    # Within each boot, vehicle time moves with PX4's own stamps (one offset per boot).
    offsets = sorted({round(s[1] - s[2] / 1000.0, 3) for s in samples})
    assert len(offsets) == 2 and offsets[0] == 0.0
    # and its now() tracks them to 0.1 s between messages
    assert abs(d.clock.now(msgs[-1][0]) - (samples[-1][2] / 1000.0 + offsets[1])) < 0.1
