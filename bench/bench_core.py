"""Per-step CPU time of CompanionCore.step for each law and output style (prints figures).

Flies the core in-process against an ideal Dubins / SO(3) vehicle (as tests/core/closed_loop.py,
written again here so the bench has no test imports), target reports at 5 Hz, and times only
``on_autopilot_status + on_vehicle + step`` (and, apart, ``on_target``: the estimator's
update at 5 Hz) with ``time.thread_time_ns`` (CPU time of this thread, so a loaded
machine's descheduling does not count); CPU share from ``time.process_time`` over the run.
Phases: approach (before the circle is reached) and on-circle.
Usage: ``.venv/bin/python bench/bench_core.py [--duration 200]``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from companion.config import parse_config
from companion.core import CompanionCore
from companion.core_types import AutopilotStatus, RateSetpoint, TargetSample, VehicleSample
from companion.geometry.so3 import exp_so3

CASES = [
    ("time-optimal", "rates", "min", 0.0),
    ("time-optimal", "rates", "auto", 4.0),
    ("time-optimal", "waypoints", "auto", 4.0),
    ("time-optimal", "autopilot-loiter", "auto", 4.0),
    ("lyapunov2d", "rates", "min", 0.0),
    ("lyapunov2d", "rates", "auto", 4.0),
    ("lyapunov3d", "rates", "min", 0.0),
    ("lyapunov3d", "rates", "auto", 4.0),
]


def run(
    law: str, style: str, radius: str, target_speed: float, duration_s: float, rate_hz: float
) -> None:
    male = law == "lyapunov3d"
    cfg = parse_config(
        {
            "vehicle": {
                "model": "male" if male else "hale",
                "airspeed_m_s": 20.0,
                "r_min_m": 80.0,
                "turn_lag_s": 0.0,  # the in-process vehicle turns at once
                "roll_rate_max_rad_s": 0.3,
                "pitch_rate_max_rad_s": 0.3,
            },
            "guidance": {
                "law": law,
                "radius": radius,
                "a_rad_s": 0.15 if male else 0.1,
                "sigma": 4.0,
            },
            "output": {"style": style, "rate_hz": rate_hz},
        }
    )
    core = CompanionCore(cfg)
    rng = np.random.default_rng(1)
    v, u_max, dt = 20.0, 0.25, 1.0 / rate_hz
    lim = np.array(cfg.vehicle.rate_limits_rad_s)
    pos = np.array([600.0, 300.0, 50.0 if male else 100.0])
    rot = np.eye(3)
    vt = np.array([target_speed, 0.0, 0.0])
    cpu0 = time.process_time()
    approach: list[int] = []
    updates: list[int] = []
    circle: list[int] = []
    for k in range(round(duration_s * rate_hz)):
        t = k * dt
        th = math.atan2(rot[1, 0], rot[0, 0])
        if k % round(rate_hz / 5.0) == 0:
            sample = TargetSample(t, vt * t + rng.normal(0.0, 0.3, 3), vt.copy())
            c1 = time.thread_time_ns()
            core.on_target(sample)  # the estimator's update, timed on its own
            updates.append(time.thread_time_ns() - c1)
        c0 = time.thread_time_ns()
        core.on_autopilot_status(AutopilotStatus(t, True, "GUIDED", True))
        core.on_vehicle(
            VehicleSample(t, pos.copy(), v * rot[:, 0], th, v, rot.copy() if male else None)
        )
        out = core.step(t)
        cost = time.thread_time_ns() - c0
        err = out.log_row["radial_error_m"]
        (circle if isinstance(err, float) and err < 10.0 else approach).append(cost)
        sp = out.setpoint
        if male and isinstance(sp, RateSetpoint) and sp.body_rates_flu_rad_s is not None:
            u = np.clip(sp.body_rates_flu_rad_s, -lim, lim)
            pos = pos + v * dt * (rot @ exp_so3(u * dt / 2.0))[:, 0]
            rot = rot @ exp_so3(u * dt)
            continue
        if isinstance(sp, RateSetpoint):
            w = min(max(sp.turn_rate_rad_s, -u_max), u_max)
        else:  # waypoints / loiter: the vehicle flies the law's turn rate from the log
            w = min(max(float(out.log_row["cmd_turn_rate_rad_s"] or 0.0), -u_max), u_max)
        th1 = th + w * dt
        if abs(w) < 1e-12:
            pos = pos + v * dt * np.array([math.cos(th), math.sin(th), 0.0])
        else:
            pos = pos + np.array(
                [
                    v / w * (math.sin(th1) - math.sin(th)),
                    -v / w * (math.cos(th1) - math.cos(th)),
                    0.0,
                ]
            )
        rot = np.array(
            [
                [math.cos(th1), -math.sin(th1), 0.0],
                [math.sin(th1), math.cos(th1), 0.0],
                [0.0, 0.0, 1.0],
            ]
        )
    cpu_per_step_s = (time.process_time() - cpu0) / max(len(approach) + len(circle), 1)

    def fmt(xs: list[int]) -> str:
        if not xs:
            return "      -"
        a = np.array(xs) / 1e6
        return f"{np.median(a):6.3f} / {np.percentile(a, 99):6.3f}"

    print(
        f"{law:12s} {style:16s} {radius:4s} v_t={target_speed:3.1f}"
        f"  all p50/p99 {fmt(approach + circle)} ms"
        f"  approach {fmt(approach)}  on-circle {fmt(circle)}"
        f"  on_target {fmt(updates)}"
        f"  CPU at {rate_hz:.0f} Hz: {100.0 * cpu_per_step_s * rate_hz:5.2f} % of a core"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--duration", type=float, default=200.0, help="simulated seconds per case")
    ap.add_argument("--rate", type=float, default=20.0, help="control rate, Hz")
    args = ap.parse_args()
    print(
        f"CompanionCore step (+ on_vehicle/on_status), CPU time per step (thread_time), "
        f"{args.duration:.0f} s per case at {args.rate:.0f} Hz; CPU share incl. the toy vehicle"
    )
    for case in CASES:
        run(*case, duration_s=args.duration, rate_hz=args.rate)


if __name__ == "__main__":
    main()
