"""Instructions per simulated 50 Hz step, counted by valgrind (prints figures, asserts nothing).

bench_daemon.py's CPU figure moves 2-3x with the hour on a shared host: the daemon sleeps
~18 ms between steps, and what a step costs after that depends on what other tenants did to
the caches meanwhile (bench_cold.py). An instruction count does not: callgrind counts the same
instructions for the same code, inputs and interpreter whatever the machine is doing. So this
compares trees in the code's own terms, a step's work, where bench_daemon cannot.

For each ``--repo`` the core flies bench_cold.py's scenario (bench_daemon's airframe, target
and config) in-process under ``valgrind --tool=callgrind``, twice, for N1 and N2 steps; the
difference of the two totals over N2 - N1 is the instructions of one step in that window (the
start-up, identical in both, cancels). A step is ``_Flight.step``: the harness's inputs,
``on_autopilot_status``, ``on_vehicle``, every 10th step ``on_target`` (the estimator's update)
and the core's step; not the link layer. Windows: the track's young part (5-10.8 s: no forecast
record yet) and the steady part (15-25 s). The step is called as each tree's daemon calls it
without a log directory (``log_row=False`` where the tree has it). ``PYTHONHASHSEED=0``, and
``setarch -R`` (no address randomisation) where it exists; each tree is run once first,
unmeasured, so that no counted run compiles bytecode. Counts still vary a little: one step code
measured in different runs and from different checkout paths gave a 5 % spread here.

    .venv/bin/python bench/bench_instructions.py [--repo PATH ...] [--valgrind valgrind]

Counts are of this interpreter and these packages (numpy, pymavlink): compare trees in one run.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
RATE_HZ = 50
WINDOWS_S = (("young track (5-10.8 s)", 5.0, 10.8), ("steady (15-25 s)", 15.0, 25.0))

# Runs in the child: flies ``n`` steps of bench_cold's scenario with the tree's core.
_CHILD = """
import inspect, sys
sys.path.insert(0, sys.argv[1])
sys.path.insert(0, sys.argv[2])
import bench_cold
from companion import config, core, core_types
c = core.CompanionCore(bench_cold._config(config))
flight = bench_cold._Flight(c, core_types)
if "log_row" not in inspect.signature(c.step).parameters:
    step = c.step
    c.step = lambda t, log_row=False: step(t)
for k in range(int(sys.argv[3])):
    flight.step(k, 0.0)
"""


def _child(repo: Path, steps: int) -> list[str]:
    return [sys.executable, "-c", _CHILD, str(repo), str(REPO / "bench"), str(steps)]


def _instructions(valgrind: str, repo: Path, steps: int, workdir: Path) -> int:
    out = workdir / f"callgrind.{steps}"
    setarch = shutil.which("setarch")
    cmd = [
        *([setarch, platform.machine(), "-R"] if setarch else []),
        valgrind,
        "--tool=callgrind",
        f"--callgrind-out-file={out}",
        *_child(repo, steps),
    ]
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    run = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=1800)
    m = re.search(r"Collected : (\d+)", run.stderr)
    if run.returncode != 0 or m is None:
        raise RuntimeError(f"valgrind on {repo} failed (exit {run.returncode}):\n{run.stderr}")
    return int(m.group(1))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repo", action="append", type=Path, help="tree(s) to count (default: this)")
    ap.add_argument("--valgrind", default="valgrind", help="the valgrind executable")
    args = ap.parse_args(argv)
    valgrind = shutil.which(args.valgrind)
    if valgrind is None:
        print(f"bench_instructions: --valgrind {args.valgrind!r} is not on PATH", file=sys.stderr)
        return 2
    repos = [r.resolve() for r in (args.repo or [REPO])]
    print(f"bench_instructions: {sys.executable}, {RATE_HZ} Hz steps, instructions per step")
    with tempfile.TemporaryDirectory(prefix="bench_instructions_") as tmp:
        for repo in repos:
            subprocess.run(_child(repo, 1), check=True, capture_output=True, timeout=600)
            cells = []
            for name, t0, t1 in WINDOWS_S:
                n0, n1 = round(t0 * RATE_HZ), round(t1 * RATE_HZ)
                a = _instructions(valgrind, repo, n0, Path(tmp))
                b = _instructions(valgrind, repo, n1, Path(tmp))
                cells.append(f"{name} {(b - a) / (n1 - n0):,.0f}")
            print(f"  {repo}: " + "; ".join(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
