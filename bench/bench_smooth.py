"""Issue 12 §2: the smooth law (``guidance.law: smooth``) against the exact minimum time.

Prints, for seeded starts at 1 to 20 r_min from C's centre (uniform distance, bearing and
heading), the capture time (first entry into C's 5 % band, the law flown with exact arcs at a
fixed step) over the exact minimum time T of §3, the command's total variation per minute, and
the same for the time-optimal feedback; then the steady radial error around a target moving at
20 % of V through the daemon's core (the tests' closed loop), smooth against time-optimal.

    .venv/bin/python bench/bench_smooth.py [--starts 1000] [--seed 1]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from companion.guidance import smoothed_synthesis, time_optimal

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.core.closed_loop import arc_step, fly

R_MIN_M = 80.0
V_M_S = 20.0
DT_S = 0.05  # 20 Hz
BAND = 0.05
SLEW_S = 1.0  # guidance.turn_slew_s (its default)


def _approach(
    law: Callable[[float, float, float, float, float | None], float],
    x: float,
    y: float,
    th: float,
    rho: float,
) -> tuple[float, float, float]:
    """(time to C's 5 % band, total variation of the command, its largest step; rad/s)."""
    big_r = rho * R_MIN_M
    t, tv, step, prev = 0.0, 0.0, 0.0, None
    limit = 3.0 * time_optimal.plan_to_circle(x, y, th, R_MIN_M, V_M_S, "ccw", big_r).time_s + 60
    while abs(math.hypot(x, y) - big_r) > BAND * big_r:
        if t > limit:
            return math.inf, tv, step
        u = law(x, y, th, big_r, prev)
        if prev is not None:
            tv += abs(u - prev)
            step = max(step, abs(u - prev))
        prev = u
        x, y, th = arc_step(x, y, th, u, V_M_S, DT_S)
        t += DT_S
    return t, tv, step


def _smooth(x: float, y: float, th: float, big_r: float, prev: float | None) -> float:
    return smoothed_synthesis.turn_rate(
        x, y, th, R_MIN_M, V_M_S, "ccw", big_r, previous_turn_rate_rad_s=prev,
        control_period_s=DT_S, slew_s=SLEW_S,
    )  # fmt: skip


def _time_optimal(x: float, y: float, th: float, big_r: float, prev: float | None) -> float:
    return time_optimal.feedback_turn_rate(
        x, y, th, R_MIN_M, V_M_S, "ccw", big_r, previous_turn_rate_rad_s=prev,
        control_period_s=DT_S,
    )  # fmt: skip


def starts(n: int, seed: int) -> list[tuple[float, float, float]]:
    rng = np.random.default_rng(seed)
    d = rng.uniform(1.0, 20.0, n) * R_MIN_M
    b = rng.uniform(-math.pi, math.pi, n)
    th = rng.uniform(-math.pi, math.pi, n)
    return [
        (float(r * math.cos(a)), float(r * math.sin(a)), float(h))
        for r, a, h in zip(d, b, th, strict=True)
    ]


def capture_table(n: int, seed: int, rhos: tuple[float, ...]) -> None:
    u_max = V_M_S / R_MIN_M
    print(f"{n} starts (seed {seed}), 1-20 r_min, r_min {R_MIN_M} m, V {V_M_S} m/s, {DT_S} s")
    for rho in rhos:
        for name, law in (("smooth", _smooth), ("time-optimal", _time_optimal)):
            ratios, tvs, steps = [], [], []
            t0 = time.process_time()
            for x, y, th in starts(n, seed):
                t_min = time_optimal.plan_to_circle(
                    x, y, th, R_MIN_M, V_M_S, "ccw", rho * R_MIN_M
                ).time_s
                t_cap, tv, step = _approach(law, x, y, th, rho)
                ratios.append(t_cap / t_min if t_min > 0 else 1.0)
                tvs.append(tv / max(t_cap, DT_S) * 60.0)
                steps.append(step)
            r = np.array(ratios)
            print(
                f"  R/r {rho}: {name:12s} capture / T: median {np.median(r):.3f}, p99 "
                f"{np.quantile(r, 0.99):.3f}, max {r.max():.3f}; total variation per minute "
                f"median {np.median(tvs):.2f}, p95 {np.quantile(tvs, 0.95):.2f} rad/s; largest "
                f"step per "
                f"period median {np.median(steps) / u_max:.2f}, max {max(steps) / u_max:.2f} "
                f"u_max ({time.process_time() - t0:.0f} s CPU)",
                flush=True,
            )


def convoy_table() -> None:
    from companion.config import parse_config

    def convoy(t: float) -> tuple[np.ndarray, np.ndarray]:
        v = np.array([0.2 * V_M_S * math.cos(0.5), 0.2 * V_M_S * math.sin(0.5), 0.0])
        return v * t, v

    print("target at 20 % of V (4 m/s), R auto, start (600, 300) m, 20 Hz, steady after 160 s")
    for law in ("time-optimal", "smooth"):
        cfg = parse_config(
            {
                # the in-process vehicle turns at once
                "vehicle": {"airspeed_m_s": V_M_S, "r_min_m": R_MIN_M, "turn_lag_s": 0.0},
                "guidance": {"law": law, "radius": "auto"},
                "output": {"rate_hz": 20},
            }
        )
        log = fly(cfg, duration_s=260.0, start=(600.0, 300.0, 0.0), target=convoy)
        t = np.array(log.t_s)
        radius = float(log.outputs[-1].log_row["circle_radius_m"])
        err = log.radial_error_m(radius)
        cap = t[np.argmax(err < BAND * radius)]
        s = t > 160.0
        u = np.array([o.setpoint.turn_rate_rad_s for o in log.outputs])
        tv = np.abs(np.diff(u[t < cap])).sum() / cap * 60.0
        print(
            f"  {law:12s}: R {radius:.1f} m, in the 5 % band at {cap:.1f} s, steady RMS "
            f"{np.sqrt(np.mean(err[s] ** 2)):.2f} m, max {err[s].max():.2f} m; approach total "
            f"variation {tv:.2f} rad/s per minute"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--starts", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--rho", type=float, nargs="+", default=[1.0, 1.5, 2.5])
    args = ap.parse_args()
    capture_table(args.starts, args.seed, tuple(args.rho))
    convoy_table()


if __name__ == "__main__":
    main()
