"""Benchmark sitl_stub: one HALE vehicle, 50 Hz physics + 50 Hz telemetry, ``--speed max``.

Prints the speed-up over real time (issue 5 target: >= 200x) and CPU seconds per simulated hour.
The vehicle streams GLOBAL_POSITION_INT and ATTITUDE at 50 Hz (set by SET_MESSAGE_INTERVAL, as a
companion would), the other streams at their defaults, to a UDP client on 127.0.0.1.

    .venv/bin/python bench/bench_sitl.py [--sim-s 900] [--truth] [--profile ardupilot|px4]
                                         [--model hale|male]
"""

from __future__ import annotations

import argparse
import socket
import tempfile
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_stub.runner import Runner
from sitl_stub.scenario import parse_scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-s", type=float, default=900.0, help="simulated seconds to run")
    ap.add_argument("--truth", action="store_true", help="also write the truth CSV (10 Hz)")
    ap.add_argument("--profile", default="ardupilot", choices=("ardupilot", "px4"))
    ap.add_argument("--model", default="hale", choices=("hale", "male"))
    args = ap.parse_args()
    airframe: dict[str, object] = (
        {"turn_efficiency": 0.75, "bank_lag_s": 0.3}
        if args.model == "hale"
        else {"body_rate_limits_rad_s": [0.5, 0.2, 0.3]}
    )

    scenario = parse_scenario(
        {
            "name": "bench",
            "duration_s": args.sim_s,
            "seed": 1,
            "physics_rate_hz": 50,
            "vehicles": [
                {
                    "profile": args.profile,
                    "model": args.model,
                    "airspeed_m_s": 22,
                    "roll_limit_deg": 45,
                    **airframe,
                }
            ],
        }
    )
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.bind(("127.0.0.1", 0))
    client.setblocking(False)
    with tempfile.TemporaryDirectory() as tmp:
        truth = Path(tmp) / "truth.csv" if args.truth else None
        runner = Runner(scenario, speed=None, masters=["udpin:127.0.0.1:0"], truth_path=truth)
        port = int(runner.describe()[0].rsplit(":", 1)[1])
        enc = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        for msg_id in (33, 30):  # GLOBAL_POSITION_INT, ATTITUDE at 50 Hz
            cmd = mavlink2.MAVLink_command_long_message(1, 1, 511, 0, msg_id, 20000, 0, 0, 0, 0, 0)
            client.sendto(cmd.pack(enc), ("127.0.0.1", port))
        time.sleep(0.05)
        received = 0

        def drain() -> None:
            nonlocal received
            while True:
                try:
                    client.recv(65535)
                except BlockingIOError:
                    return
                received += 1

        wall0, cpu0 = time.perf_counter(), time.process_time()
        runner.run()
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        drain()
        counters = runner.sim.counters()[1]
        runner.close()
    client.close()
    sim_s = runner.sim.t_s
    print(
        f"profile {args.profile}, {args.model}, 50 Hz physics,"
        " GLOBAL_POSITION_INT + ATTITUDE at 50 Hz"
        f"{', truth CSV 10 Hz' if args.truth else ''}"
    )
    print(f"simulated {sim_s:.0f} s in {wall:.2f} s wall, {cpu:.2f} s CPU")
    print(f"speed-up over real time: {sim_s / wall:.0f}x (wall clock; a loaded machine lowers it)")
    print(f"speed-up per CPU second (one idle core): {sim_s / cpu:.0f}x")
    print(f"CPU seconds per simulated hour: {cpu * 3600.0 / sim_s:.1f}")
    print(f"packets sent: {counters['packets_out']} ({counters['packets_out'] / sim_s:.0f}/s sim)")


if __name__ == "__main__":
    main()
