"""Issue 12 §3: lyapunov3d's height overshoot and capture, the paper's law against the damped.

The shipped MALE config (configs/px4_male_lyapunov3d.yaml: V 20 m/s, r_min 80 m, sigma 4,
eps 10 m, circle 100 m above a still target) with its body rates flown as commanded at 20 Hz
through the daemon's core (the tests' closed loop, eq. 2.5 integrated exactly), from the e2e
MALE start and others. Prints, per start: the overshoot past the circle's height, the
excursion the wrong way, the time into the 3D band (eps horizontally and vertically, kept to
the end) over the planar minimum time, the largest roll, the largest step up of eq. 2.8's V.

    .venv/bin/python bench/bench_lyapunov3d.py
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

from companion.config import load_config
from companion.guidance.lyapunov3d import lyapunov_3d
from companion.guidance.time_optimal import plan_to_circle

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

# (x, y, heading) from the target, and the start height; the circle is at 100 m
STARTS = (
    ("e2e MALE start (px4_male.yaml)", (-300.0, -251.0, math.pi / 2), 60.0),
    ("core closed-loop start", (400.0, 200.0, 0.0), 50.0),
    ("above, near", (-300.0, 100.0, 1.0), 140.0),
    ("far, behind", (100.0, 900.0, 3.0), 50.0),
    ("level with the circle", (400.0, 200.0, 2.0), 100.0),
)


def main() -> None:
    from tests.core.closed_loop import fly

    base = load_config(ROOT / "configs" / "px4_male_lyapunov3d.yaml")
    height = base.guidance.height_above_target_m
    for vertical in ("paper", "damped"):
        g = dataclasses.replace(base.guidance, vertical=vertical)
        out = dataclasses.replace(base.output, rate_hz=20.0, style="rates")
        env = dataclasses.replace(base.envelope, enabled=False)  # it would stop the paper's
        cfg = dataclasses.replace(base, guidance=g, output=out, envelope=env)
        print(f"vertical: {vertical}")
        for name, start, alt in STARTS:
            log = fly(cfg, duration_s=200.0, start=start, start_alt_m=alt)
            t = np.array(log.t_s)
            p = np.array(log.pos)
            radius = float(log.outputs[-1].log_row["circle_radius_m"])
            err = log.radial_error_m(radius)
            dz = p[:, 2] - height
            side = -1.0 if alt < height else 1.0  # the side it starts on
            # past the circle's height (from level: the largest height error)
            over = max(0.0, float(np.max(-side * dz))) if alt != height else float(np.abs(dz).max())
            wrong = max(0.0, float(np.max(side * dz)) - abs(alt - height))
            band = (err < cfg.guidance.eps_m) & (np.abs(dz) < cfg.guidance.eps_m)
            kept = band[::-1].cumprod()[::-1].astype(bool)
            t_in = float(t[np.argmax(kept)]) if kept.any() else math.inf
            t_min = plan_to_circle(*start, base.vehicle.r_min_m, 20.0, "ccw", radius).time_s
            rel = p - np.array([0.0, 0.0, height])  # the still target is at the origin
            vals = [
                lyapunov_3d(x, r, radius_m=base.vehicle.r_min_m, sigma=cfg.guidance.sigma,
                            circle_radius_m=radius)
                for x, r in zip(rel, log.attitude, strict=True)
            ]  # fmt: skip
            v_up = float(np.max(np.diff(vals)))
            roll = max(abs(math.degrees(math.atan2(r[2, 1], r[2, 2]))) for r in log.attitude)
            print(
                f"  {name:32s}: overshoot {over:6.1f} m, wrong way {wrong:5.1f} m, in the band "
                f"at {t_in:6.1f} s = {t_in / t_min:.2f} x T ({t_min:.1f} s), max roll "
                f"{roll:.0f} deg, largest step up of V {v_up:.1e}",
                flush=True,
            )


if __name__ == "__main__":
    main()
