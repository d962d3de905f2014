"""Per-step CPU of the core by kind of step, on bench_daemon.py's scenario (prints figures).

In-process, hot caches: a HALE airframe flying the core's turn rate (clamped to V / r_min)
from (0, 0) towards a still target at (300, 250) m reported at 5 Hz, time-optimal rates,
R min, 50 Hz, as bench_daemon.py flies it (bench_cold.py's ``_config`` and ``_Flight``). Each
step's ``on_autopilot_status + on_vehicle + step`` is timed with ``time.thread_time_ns`` and
filed by: the track's age (here the IMM has no forecast record in the first ~10.8 s), whether a
target sample came just before, whether t* was re-solved (``Tracker._solve_t_star`` counted by a
wrapper), and the command's kind. Where a p99 comes from, which bench_daemon.py cannot say.

    .venv/bin/python bench/bench_step_kinds.py [--sleep-s 0.018] [--repo PATH]

``--sleep-s``: sleep between steps (the daemon's cold caches); ``--repo``: another checkout's
``companion`` (imported from there).
"""

from __future__ import annotations

import argparse
import collections
import importlib
import sys
from pathlib import Path

import bench_cold
import numpy as np

WINDOW_S = bench_cold.WINDOW_S  # bench_daemon's default warm-up and measured window
RECORD_AGE_S = 11.0  # the IMM's forecast record exists from ~10.8 s of this track on


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sleep-s", type=float, default=0.0, help="sleep between steps (s)")
    ap.add_argument("--repo", default=str(Path(__file__).resolve().parents[1]))
    args = ap.parse_args(argv)
    sys.path.insert(0, args.repo)
    config = importlib.import_module("companion.config")
    core_mod = importlib.import_module("companion.core")
    types = importlib.import_module("companion.core_types")
    tracking = importlib.import_module("companion.tracking")
    print(f"bench_step_kinds: companion from {Path(str(core_mod.__file__)).parents[1]}")

    solves = [0]
    solve = tracking.Tracker._solve_t_star

    def counted(self: object, *a: object, **k: object) -> object:
        solves[0] += 1
        return solve(self, *a, **k)

    tracking.Tracker._solve_t_star = counted
    flight = bench_cold._Flight(core_mod.CompanionCore(bench_cold._config(config)), types)
    steps: list[tuple[float, float, str]] = []
    for k in range(round(WINDOW_S[1] * bench_cold.RATE_HZ)):
        t = k / bench_cold.RATE_HZ
        fresh = k % round(bench_cold.RATE_HZ / 5.0) == 0
        before = solves[0]
        cost_us, out = flight.step(k, args.sleep_s, log_row=True)
        kind = str(out.log_row.get("cmd_kind", "")).split(":")[-1]
        label = (
            f"{'first 11 s' if t < RECORD_AGE_S else 'after':10s} "
            f"{'after a sample' if fresh else '-':14s} "
            f"{'re-solve' if solves[0] > before else '-':8s} {kind}"
        )
        steps.append((t, cost_us / 1e3, label))
    sel = [(c, lab) for t, c, lab in steps if WINDOW_S[0] <= t < WINDOW_S[1]]
    costs = np.array([c for c, _ in sel])
    print(
        f"  window {WINDOW_S[0]:g}-{WINDOW_S[1]:g} s, {len(sel)} steps, sleep {args.sleep_s} s: "
        f"p50 {np.median(costs):.3f} ms, p99 {np.percentile(costs, 99):.3f} ms"
    )
    by = collections.defaultdict(list)
    for c, lab in sel:
        by[lab].append(c)
    for lab, xs in sorted(by.items(), key=lambda kv: -float(np.median(kv[1]))):
        print(f"  {lab:50s} n {len(xs):4d}  p50 {np.median(xs):.3f}  max {max(xs):.3f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
