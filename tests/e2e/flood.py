"""A MAVLink flood from another system on 127.0.0.1 (issue 11: 10,000 irrelevant messages/s).

``python -m tests.e2e.flood --port P --rate-hz 10000 --seconds 10 --report FILE``: sends, paced in
5 ms bursts, a rotation of frames of system 42 (HEARTBEAT of a GCS, GLOBAL_POSITION_INT,
ATTITUDE, SYS_STATUS, PARAM_VALUE, RADIO_STATUS, STATUSTEXT, a 255-byte-payload TUNNEL) to
udp 127.0.0.1:P, then writes "sent N errors E seconds S" to FILE. Bounded by ``--seconds``.
"""

from __future__ import annotations

import argparse
import os
import socket
import time
from pathlib import Path

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import ardupilotmega as mav

FLOOD_SYSID = 42


def frames(n: int = 256) -> list[bytes]:
    """``n`` packed frames of ``FLOOD_SYSID``, none of them addressed to or about the vehicle."""
    enc = mav.MAVLink(None, srcSystem=FLOOD_SYSID, srcComponent=1)
    out: list[bytes] = []
    for i in range(n):
        kind = i % 8
        if kind == 0:
            m = mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
        elif kind == 1:
            m = mav.MAVLink_global_position_int_message(
                i, -353600000, 1491600000, 50000, 0, 0, 0, 0, 0
            )
        elif kind == 2:
            m = mav.MAVLink_attitude_message(i, 0.1, 0.0, 1.0, 0.0, 0.0, 0.0)
        elif kind == 3:
            m = mav.MAVLink_sys_status_message(0, 0, 0, 500, 12000, -1, 90, 0, 0, 0, 0, 0, 0)
        elif kind == 4:
            m = mav.MAVLink_param_value_message(b"FLOOD_%d" % i, float(i), 9, 1000, i)
        elif kind == 5:
            m = mav.MAVLink_radio_status_message(200, 190, 90, 50, 40, 0, 0)
        elif kind == 6:
            m = mav.MAVLink_statustext_message(6, b"flood %d" % i)
        else:
            m = mav.MAVLink_tunnel_message(0, 0, 0, 128, bytes(128))
        out.append(bytes(m.pack(enc)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--rate-hz", type=float, default=10000.0)
    ap.add_argument("--seconds", type=float, required=True)
    ap.add_argument("--report", type=Path, required=True)
    args = ap.parse_args()
    pool = frames()
    burst_s = 0.005
    per_burst = max(1, round(args.rate_hz * burst_s))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    dest = ("127.0.0.1", args.port)
    sent = errors = 0
    t0 = time.monotonic()
    end = t0 + args.seconds
    next_t = t0
    while True:
        now = time.monotonic()
        if now >= end:
            break
        if now < next_t:
            time.sleep(next_t - now)
            continue
        for _ in range(per_burst):
            try:
                sock.sendto(pool[sent % len(pool)], dest)
            except OSError:  # nobody listening yet, or the buffer is full: a flood drops
                errors += 1
            sent += 1
        next_t += burst_s
    args.report.write_text(f"sent {sent} errors {errors} seconds {time.monotonic() - t0:.3f}\n")


if __name__ == "__main__":
    main()
