"""Benchmark of the §3 time-optimal planner: speed, oracle agreement, closed-loop capture.

Run from the repository root:  .venv/bin/python bench/bench_time_optimal.py [--quick]
Prints figures; asserts nothing (the tests do).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.guidance.time_optimal import (
    feedback_turn_rate,
    plan_times,
    plan_to_circle,
)
from tests.guidance import dubins_oracle
from tests.guidance.test_time_optimal import _arrival_phi, _special_curve_states, _states
from tests.guidance.test_time_optimal_closed_loop import DT, RADIUS, _closed_loop


def _per_call_us(fn, args, repeat: int) -> float:
    t = time.perf_counter()
    for a in args[:repeat]:
        fn(*a)
    return (time.perf_counter() - t) / min(repeat, len(args)) * 1e6


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer states (smoke run)")
    quick = ap.parse_args().quick
    rng = np.random.default_rng(2026)

    print("== speed ==")
    for rho in (1.0, 2.5):
        x, y, th = _states(rng, 20000, rho)
        args = [(a, b, c, 1.0, 1.0, "ccw", rho) for a, b, c in zip(x, y, th, strict=True)]
        us = _per_call_us(plan_to_circle, args, 20000)
        print(f"plan_to_circle (R/r={rho}): {us:.1f} us per call")
        t = time.perf_counter()
        plan_times(x, y, th, 1.0, 1.0, "ccw", rho)
        rate = x.shape[0] / (time.perf_counter() - t)
        print(f"plan_times batch (R/r={rho}): {rate:,.0f} states/s")
        fb = _per_call_us(feedback_turn_rate, args, 2000)
        print(f"feedback_turn_rate (R/r={rho}): {fb:.1f} us per call")
        om = dubins_oracle.OmplDubins()
        goals = [(rho * math.sin(p), -rho * math.cos(p), p) for p in rng.uniform(0, 6.28, 20000)]
        pairs = [(a[0], a[1], a[2], *g) for a, g in zip(args, goals, strict=True)]
        space, s1, s2 = om.space, om._a, om._b
        t = time.perf_counter()
        for p in pairs:
            s1.setX(p[0])
            s1.setY(p[1])
            s1.setYaw(p[2])
            s2.setX(p[3])
            s2.setY(p[4])
            s2.setYaw(p[5])
            space.distance(s1, s2)
        ompl_us = (time.perf_counter() - t) / len(pairs) * 1e6
        n_or = 500
        t = time.perf_counter()
        dubins_oracle.min_time(x[:n_or], y[:n_or], th[:n_or], rho)
        oracle_us = (time.perf_counter() - t) / n_or * 1e6
        print(
            f"OMPL DubinsStateSpace.distance: {ompl_us:.2f} us per call; an OMPL min over 720 "
            f"arrival points would be {720 * ompl_us:.0f} us per state"
        )
        print(
            f"oracle (vectorised sampling + zoom, 1e-12 rad): {oracle_us:.0f} us per state; "
            f"ratio oracle / plan_to_circle = {oracle_us / us:.0f}x, "
            f"(720 OMPL calls) / plan_to_circle = {720 * ompl_us / us:.0f}x"
        )

    print("== oracle agreement ==")
    total, worst = 0, 0.0
    per = 400 if quick else 2000
    for rho in (1.0, 1.5, 2.0, 3.0, 4.0):
        sets = [_states(rng, per, rho)]
        if rho == 1.0:
            sets.append(_special_curve_states(rng, per))
        for x, y, th in sets:
            mine = plan_times(x, y, th, 1.0, 1.0, "ccw", rho)
            ref, _ = dubins_oracle.min_time(x, y, th, rho, seeds=_arrival_phi(x, y, th, rho))
            rel = np.abs(mine - ref) / np.maximum(ref, 1.0)
            worst = max(worst, float(rel.max()))
            total += x.shape[0]
    print(
        f"max relative error {worst:.2e} over {total} states (R/r in [1, 4]; relative to "
        "max(T, r / V); oracle seeded with the planner's arrival point as in the tests)"
    )

    print("== closed loop (50 Hz, exact integration between commands) ==")
    n = 100 if quick else 500
    for big, direction in ((1.0, "ccw"), (2.5, "cw")):
        dist = rng.uniform(0.0, 6.0 * RADIUS, n)
        ang = rng.uniform(-np.pi, np.pi, n)
        big_r = big * RADIUS
        x = (big_r + dist) * np.cos(ang)
        y = (big_r + dist) * np.sin(ang)
        th = rng.uniform(-np.pi, np.pi, n)
        t0, cap, sw, psw, ch = _closed_loop(x, y, th, big_r, direction)
        excess = (cap - t0) / DT
        print(
            f"R/r={big} {direction}: {n} starts, capture/min-time max {np.max(cap / t0):.4f} "
            f"median {np.median(cap / t0):.4f}; capture - min-time max {excess.max():.2f} "
            f"control periods; (capture - 2 dt) / min-time max "
            f"{np.max((cap - 2 * DT) / t0):.4f}; max capture / (1.01 T + 2 dt) "
            f"{np.max(cap / (1.01 * t0 + 2 * DT)):.4f}; direction changes beyond the plan's "
            f"switches max {np.max(sw - psw)}; command value changes beyond the plan's switches "
            f"max {np.max(ch - psw)} median {np.median(ch - psw):.0f}"
        )


if __name__ == "__main__":
    main()
