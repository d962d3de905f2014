"""Convoy end to end with each target model (issue 12 §1): the daemon against sitl_stub.

Flies the e2e harness's cases (``companion run`` with the shipped ArduPlane rates config,
``guidance.radius: auto``, against ``python -m sitl_stub`` on loopback at 8x) for the target
models ekf, imm and cv on three convoys: a straight road at 4 m/s, a road with three rounded
corners at 4 m/s, and a stop-and-go road with corners (6 m/s, 25 s go, 8 s stop). Prints the
steady radial error (mean, RMS, max) from the simulator's truth, and the sensitivity to target
manoeuvres: each manoeuvring road's RMS minus the straight road's.

    .venv/bin/python bench/bench_convoy_models.py [--models ekf,imm,cv] [--repeats 1]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.e2e.test_daemon_e2e import _moving_figures, fly

CONFIG = "ardupilot_hale_time_optimal_rates.yaml"
# (label, scenario, simulated seconds, settle seconds after engaging)
CASES = (
    ("straight 4 m/s", "ap_convoy.yaml", 105.0, 45.0),
    ("corners 4 m/s", "ap_turning_road.yaml", 115.0, 50.0),
    ("stop-and-go 6 m/s", "ap_stop_and_go.yaml", 170.0, 50.0),
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="ekf,imm,cv")
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    models = args.models.split(",")
    rms: dict[tuple[str, str], list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label, scenario, duration_s, settle_s in CASES:
            for model in models:
                for rep in range(args.repeats):
                    res = fly(
                        Path(tmp) / f"{scenario}-{model}-{rep}",
                        scenario,
                        CONFIG,
                        duration_s,
                        latch=True,
                        guidance={"radius": "auto"},
                        target={"model": model},
                    )
                    radius, mean, r, worst = _moving_figures(res, settle_s=settle_s)
                    rms.setdefault((label, model), []).append(r)
                    print(
                        f"{label:18s} {model:4s}: radius {radius:6.1f} m, steady radial error "
                        f"mean {mean:+6.2f} m, RMS {r:5.2f} m, max {worst:6.2f} m",
                        flush=True,
                    )
    print("sensitivity to target manoeuvres (RMS - the straight road's RMS, m):")
    for model in models:
        base = min(rms[(CASES[0][0], model)])
        cells = [f"{label} {min(rms[(label, model)]) - base:+5.2f}" for label, *_ in CASES[1:]]
        print(f"  {model:4s}: " + ", ".join(cells))


if __name__ == "__main__":
    main()
