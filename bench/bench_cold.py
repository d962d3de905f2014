"""What the core's step costs after a wake, and what each part of it adds (prints figures).

bench_daemon.py's scenario in-process (``_config``, ``_Flight``: its airframe, target and
config; bench_step_kinds.py flies them too), the core's ``on_autopilot_status + on_vehicle +
step`` timed with ``time.thread_time_ns``:

- by sleep: the step's p50 with a sleep of S before each step (the daemon sleeps ~18 ms
  between steps at 50 Hz). What the step costs grows with the sleep: after one, the caches
  hold other processes' code and data, and the step pays for every piece of its own it touches.
- by part: two cores are stepped alternately, each after the sleep; in the second, one part
  (``estimator.predict``, ``tracker.step``, ...) returns what the first core's part returned
  for the same call, so both fly the same steps. The difference of their p50s is what the part
  adds to a step after a wake, its first touches included: more than its cost in a hot loop.

    .venv/bin/python bench/bench_cold.py [--sleeps-s 0,0.0005,0.002,0.005,0.018,0.05]
                                         [--sleep-s 0.018] [--repo PATH] [--variants]

``--variants``: the step after ``--sleep-s`` spent spinning (is it the idle vCPU's halt?),
after five numpy operations done untimed between the sleep and the step (what numpy's own
first touches add: a step that used no numpy would not pay them), and with no sleep but 64 MiB
written first (our own hand evicting every data cache level: what that alone costs; numpy
puts the buffer on transparent huge pages, so the TLB is barely touched, and a write loop
leaves the branch predictors alone).

The track's first ~10.8 s (no forecast record: ``imm_forecast``'s mixture) are reported apart
from the rest of bench_daemon's 5-25 s window.
"""

from __future__ import annotations

import argparse
import collections
import importlib
import math
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

WINDOW_S = (5.0, 25.0)
RECORD_AGE_S = 10.8
RATE_HZ, SPEED_M_S, TURN_MAX_RAD_S = 50.0, 20.0, 0.25
EVICT_BYTES = 64 * 2**20  # several times any last-level cache here
PARTS = (
    ("estimator", "predict"),
    ("tracker", "step"),
    ("radius_policy", "update"),
    ("envelope", "check"),
    ("supervisor", "step"),
)


def _config(config: Any) -> Any:
    return config.parse_config(
        {
            "vehicle": {
                "profile": "ardupilot",
                "airspeed_m_s": SPEED_M_S,
                "r_min_m": 80.0,
                "roll_limit_deg": 45.0,
                "turn_lag_s": 0.0,  # bench_daemon's airframe, which banks at once
            },
            "target": {"sysid": 2},
            "guidance": {"law": "time-optimal", "radius": "min"},
            "output": {"style": "rates", "rate_hz": RATE_HZ},
        }
    )


class _Flight:
    """One core flying bench_daemon's scenario, a step at a time."""

    def __init__(self, core: Any, types: Any) -> None:
        self.core, self.types = core, types
        self.pos, self.heading = np.array([0.0, 0.0, 100.0]), 0.0
        self.costs_us: dict[str, list[float]] = collections.defaultdict(list)
        self._evict: np.ndarray | None = None

    def step(
        self,
        k: int,
        sleep_s: float,
        *,
        spin: bool = False,
        warm: bool = False,
        evict: bool = False,
        log_row: bool = False,
    ) -> tuple[float, Any]:
        """Step ``k`` after ``sleep_s``: (its cost in us, the core's output)."""
        t = k / RATE_HZ
        types, core = self.types, self.core
        if k % round(RATE_HZ / 5.0) == 0:
            core.on_target(types.TargetSample(t, np.array([300.0, 250.0, 0.0]), np.zeros(3)))
        if sleep_s > 0.0 and spin:  # the CPU kept busy meanwhile (no idle, no vCPU halt)
            end = time.perf_counter() + sleep_s
            while time.perf_counter() < end:
                pass
        elif sleep_s > 0.0:
            time.sleep(sleep_s)
        if evict:  # every data cache level refilled with other data, in a C loop
            if self._evict is None:
                self._evict = np.zeros(EVICT_BYTES, dtype=np.uint8)
            self._evict += 1
        if warm:  # numpy's common paths touched first (array, arithmetic, indexing, matmul)
            a = self.pos + np.array([1.0, 2.0, 3.0])
            float((a[:2] * 2.0) @ a[:2])
        c0 = time.thread_time_ns()
        core.on_autopilot_status(types.AutopilotStatus(t, True, "GUIDED", True))
        vel = SPEED_M_S * np.array([math.cos(self.heading), math.sin(self.heading), 0.0])
        core.on_vehicle(types.VehicleSample(t, self.pos.copy(), vel, self.heading, SPEED_M_S))
        out = core.step(t, log_row=log_row)
        cost_us = (time.thread_time_ns() - c0) / 1e3
        if WINDOW_S[0] <= t < WINDOW_S[1]:
            self.costs_us["first 10.8 s" if t < RECORD_AGE_S else "after"].append(cost_us)
        sp = out.setpoint
        w = sp.turn_rate_rad_s if isinstance(sp, types.RateSetpoint) else 0.0
        self.heading += max(-TURN_MAX_RAD_S, min(TURN_MAX_RAD_S, w)) / RATE_HZ
        step = SPEED_M_S / RATE_HZ
        self.pos = self.pos + step * np.array([math.cos(self.heading), math.sin(self.heading), 0])
        return cost_us, out


def _replay(part: tuple[str, str], a: Any, b: Any) -> None:
    """``b``'s part returns ``a``'s part's results, call for call."""
    owner_a, owner_b = getattr(a, part[0]), getattr(b, part[0])
    made: collections.deque[Any] = collections.deque()
    real: Callable[..., Any] = getattr(owner_a, part[1])

    def recording(*args: Any, **kw: Any) -> Any:
        made.append(real(*args, **kw))
        return made[-1]

    setattr(owner_a, part[1], recording)
    setattr(owner_b, part[1], lambda *args, **kw: made.popleft())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sleeps-s", default="0,0.0005,0.002,0.005,0.018,0.05")
    ap.add_argument("--sleep-s", type=float, default=0.018, help="sleep for the parts (s)")
    ap.add_argument("--repo", default=str(Path(__file__).resolve().parents[1]))
    ap.add_argument(
        "--variants",
        action="store_true",
        help="also the step after the sleep-s spent spinning, after touching numpy first, and "
        "after 64 MiB written instead of the sleep",
    )
    args = ap.parse_args(argv)
    sys.path.insert(0, args.repo)
    config = importlib.import_module("companion.config")
    core_mod = importlib.import_module("companion.core")
    types = importlib.import_module("companion.core_types")
    cfg = _config(config)
    n = round(WINDOW_S[1] * RATE_HZ)
    print(f"bench_cold: companion from {Path(str(core_mod.__file__)).parents[1]}")
    print("  the core's step, p50 by sleep before it (us): first 10.8 s of the track / after")
    for sleep_s in (float(s) for s in args.sleeps_s.split(",")):
        flight = _Flight(core_mod.CompanionCore(cfg), types)
        for k in range(n):
            flight.step(k, sleep_s)
        early, late = (statistics.median(flight.costs_us[p]) for p in ("first 10.8 s", "after"))
        print(f"    sleep {sleep_s * 1e3:5.1f} ms: {early:6.0f} / {late:6.0f}")
    if args.variants:
        ms = f"{args.sleep_s * 1e3:g} ms"
        for label, sleep_s, spin, warm, evict in (
            (f"{ms} spinning instead of sleeping", args.sleep_s, True, False, False),
            (f"{ms} after 5 numpy operations (untimed)", args.sleep_s, False, True, False),
            ("no sleep, 64 MiB written first (untimed)", 0.0, False, False, True),
        ):
            flight = _Flight(core_mod.CompanionCore(cfg), types)
            for k in range(n):
                flight.step(k, sleep_s, spin=spin, warm=warm, evict=evict)
            early, late = (statistics.median(flight.costs_us[p]) for p in ("first 10.8 s", "after"))
            print(f"    {label}: {early:6.0f} / {late:6.0f}")
    print(f"  what each part adds to a step after a {args.sleep_s * 1e3:g} ms sleep, p50 (us):")
    for part in PARTS:
        whole = _Flight(core_mod.CompanionCore(cfg), types)
        without = _Flight(core_mod.CompanionCore(cfg), types)
        _replay(part, whole.core, without.core)
        for k in range(n):
            whole.step(k, args.sleep_s)
            without.step(k, args.sleep_s)
        cells = []
        for phase in ("first 10.8 s", "after"):
            full = statistics.median(whole.costs_us[phase])
            rest = statistics.median(without.costs_us[phase])
            cells.append(f"{full - rest:5.0f} of {full:5.0f}")
        print(f"    {'.'.join(part):22s} first 10.8 s {cells[0]}, after {cells[1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
