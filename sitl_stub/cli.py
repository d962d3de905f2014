"""``sitl-stub`` console script (and ``python -m sitl_stub``): run one scenario on loopback.

    sitl-stub --scenario FILE [--speed N|max] [--master SPEC ...] [--out udp:HOST:PORT ...]
              [--truth PATH] [--truth-rate-hz HZ] [--duration S] [--quiet]

Exits 0 after the scenario's duration, or on SIGINT/SIGTERM (truth CSV flushed and closed);
exit status 2 on a bad argument or scenario (the message names it).
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
from collections.abc import Sequence
from types import FrameType

from sitl_stub.runner import Runner
from sitl_stub.scenario import ScenarioError, load_scenario


def _speed(text: str) -> float | None:
    if text == "max":
        return None
    try:
        value = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--speed {text!r}: a number > 0 or 'max'") from exc
    if not value > 0.0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"--speed {text!r}: a number > 0 or 'max'")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sitl-stub",
        description="Kinematic MAVLink 2 simulator behaving like ArduPlane / PX4 (sitl_stub).",
    )
    p.add_argument("--scenario", required=True, help="scenario YAML (sitl_stub/SCENARIOS.md)")
    p.add_argument(
        "--speed",
        type=_speed,
        default=1.0,
        help="simulated seconds per wall second, or 'max' (benchmarks; default 1)",
    )
    p.add_argument(
        "--master",
        action="append",
        default=[],
        metavar="SPEC",
        help="vehicle endpoint, overrides the scenario's (udpin:HOST:PORT, tcpin:HOST:PORT); "
        "repeat once per vehicle, in scenario order",
    )
    p.add_argument(
        "--out",
        action="append",
        default=[],
        metavar="SPEC",
        help="also push every vehicle's stream to udp:HOST:PORT and take commands back "
        "(repeatable)",
    )
    p.add_argument("--truth", default=None, metavar="PATH", help="ground-truth CSV to write")
    p.add_argument("--truth-rate-hz", type=float, default=10.0, help="truth rows per second")
    p.add_argument("--duration", type=float, default=None, help="override duration_s (s)")
    p.add_argument("--quiet", action="store_true", help="no start/end lines on stdout")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0.0):
        print(f"sitl-stub: --duration {args.duration!r} must be finite and > 0", file=sys.stderr)
        return 2
    try:
        scenario = load_scenario(args.scenario)
        runner = Runner(
            scenario,
            speed=args.speed,
            masters=args.master,
            outs=args.out,
            truth_path=args.truth,
            truth_rate_hz=args.truth_rate_hz,
        )
    except (ScenarioError, ValueError, OSError) as exc:
        print(f"sitl-stub: {exc}", file=sys.stderr)
        return 2

    def on_signal(signum: int, frame: FrameType | None) -> None:
        runner.stop()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        if not args.quiet:
            speed = "max" if args.speed is None else f"{args.speed:g}x"
            print(f"sitl-stub: scenario {scenario.name} speed {speed}", flush=True)
            for line in runner.describe():
                print(f"sitl-stub: {line}", flush=True)
        wall_s = runner.run(args.duration)
        if not args.quiet:
            sim = runner.sim
            print(f"sitl-stub: done t={sim.t_s:.2f} s wall={wall_s:.2f} s", flush=True)
            for sysid, counters in sim.counters().items():
                text = " ".join(f"{k}={v}" for k, v in counters.items())
                print(f"sitl-stub: vehicle {sysid} {text}", flush=True)
    finally:
        runner.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
