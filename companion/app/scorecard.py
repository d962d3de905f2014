"""How well a run did, from the simulator's ground truth (truth.csv) and the daemon's steps.csv.

Definitions (all horizontal, ENU metres, against the TRUE target position from truth.csv):

- radial error e(t) = | |p_vehicle(t) - p_target(t)| - R(t) |, with R(t) the circle radius the
  daemon was flying at t (steps.csv ``circle_radius_m``, last step at or before t) or a given R.
- captured at t_c: the first truth sample after which e(t) <= ``capture_fraction`` * R(t) holds
  for every later sample up to the end of the run, provided the run lasts at least
  ``min_dwell_s`` beyond t_c (otherwise "not captured": one sample in the band proves nothing).
- steady-state error: RMS and maximum of e(t) over t >= t_c; also over the last ``min_dwell_s``
  of the engaged run (a figure even when the vehicle was never captured).
- mission passed: captured, and steady RMS <= ``capture_fraction / sqrt(2)`` * R by default.
- time in each supervision state: from steps.csv, each row's state held until the next row.

The functions are pure (arrays in, numbers out); :func:`read_columns` is the only file reader.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

Columns = dict[str, NDArray[np.float64] | NDArray[np.str_]]
FloatArray = NDArray[np.float64]


def read_columns(path: str | Path) -> Columns:
    """A CSV with a header as one array per column: float64 where every value parses, else str."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise ValueError(f"{str(path)!r} is empty: expected a CSV header line") from None
        rows = [r for r in reader if r]
    header = [h.strip() for h in header]
    for i, r in enumerate(rows):
        if len(r) != len(header):
            raise ValueError(
                f"{str(path)!r} line {i + 2}: {len(r)} fields, header has {len(header)}"
            )
    out: Columns = {}
    for j, name in enumerate(header):
        values = [r[j] for r in rows]
        try:
            out[name] = np.array([float(v) if v != "" else math.nan for v in values])
        except ValueError:
            out[name] = np.array(values, dtype=np.str_)
    return out


def _floats(cols: Mapping[str, np.ndarray], name: str, source: str) -> FloatArray:
    if name not in cols:
        raise ValueError(f"{source} has no column {name!r} (columns: {', '.join(cols)})")
    a = np.asarray(cols[name])
    if a.dtype.kind not in "fiu":
        raise ValueError(f"{source} column {name!r} must be numeric, got e.g. {a[:1]!r}")
    return a.astype(np.float64)


def radial_error_m(
    veh_en_m: FloatArray, tgt_en_m: FloatArray, radius_m: FloatArray | float
) -> FloatArray:
    """| |vehicle - target| - R | per sample; arrays of shape (N, 2) (East, North)."""
    d = np.hypot(veh_en_m[:, 0] - tgt_en_m[:, 0], veh_en_m[:, 1] - tgt_en_m[:, 1])
    return np.asarray(np.abs(d - radius_m), dtype=np.float64)


def capture_time_s(
    t_s: FloatArray,
    error_m: FloatArray,
    band_m: FloatArray | float,
    min_dwell_s: float,
) -> float | None:
    """First t after which ``error_m <= band_m`` holds to the end, if that lasts ``min_dwell_s``."""
    if len(t_s) == 0:
        return None
    inside = np.asarray(error_m <= band_m)
    if not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    k = int(outside[-1]) + 1 if len(outside) else 0
    t_c = float(t_s[k])
    if float(t_s[-1]) - t_c < min_dwell_s:
        return None
    return t_c


def state_durations_s(t_s: FloatArray, states: Sequence[str]) -> dict[str, float]:
    """Seconds spent in each state; a row's state lasts until the next row (the last row: 0 s)."""
    out: dict[str, float] = {}
    if len(t_s) == 0:
        return out
    dt = np.diff(np.asarray(t_s, dtype=np.float64), append=float(t_s[-1]))
    for state, d in zip(states, dt, strict=True):
        out[str(state)] = out.get(str(state), 0.0) + float(d)
    return out


def step_lookup(t_query_s: FloatArray, t_s: FloatArray, values: FloatArray) -> FloatArray:
    """values at the last step time <= each query time (the first value before the first step)."""
    idx = np.searchsorted(t_s, t_query_s, side="right") - 1
    return np.asarray(values[np.clip(idx, 0, len(values) - 1)], dtype=np.float64)


@dataclass(frozen=True)
class Scorecard:
    """The figures a run is judged by (module docstring has the definitions)."""

    duration_s: float
    radius_m: float  # median R flown while captured (or over the run)
    capture_fraction: float
    capture_time_s: float | None  # truth time of capture, None if never captured
    engage_time_s: float | None  # first TRACKING row in steps.csv
    steady_rms_m: float | None
    steady_max_m: float | None
    last_window_rms_m: float | None = None  # over the last min_dwell_s, captured or not
    last_window_max_m: float | None = None
    window_s: float = 0.0
    state_durations_s: dict[str, float] = field(default_factory=dict)
    failures: tuple[str, ...] = ()

    @property
    def passed(self) -> bool:
        return not self.failures

    def lines(self) -> list[str]:
        """A short human-readable summary."""
        r = self.radius_m
        out = [f"circle radius R        {r:.1f} m (band {100 * self.capture_fraction:.0f} % of R)"]
        if self.capture_time_s is None:
            out.append("capture                NOT captured")
        else:
            after = ""
            if self.engage_time_s is not None:
                after = f", {self.capture_time_s - self.engage_time_s:.1f} s after engaging"
            out.append(f"capture                at t = {self.capture_time_s:.1f} s{after}")
        if self.steady_rms_m is not None and self.steady_max_m is not None:
            rms, mx = self.steady_rms_m, self.steady_max_m
            out.append(
                f"steady radial error    RMS {rms:.2f} m, max {mx:.2f} m"
                f" ({100 * rms / r:.1f} % / {100 * mx / r:.1f} % of R)"
            )
        if self.last_window_rms_m is not None and self.last_window_max_m is not None:
            rms, mx = self.last_window_rms_m, self.last_window_max_m
            out.append(
                f"{f'last {self.window_s:.0f} s error':<23}RMS {rms:.2f} m, max {mx:.2f} m"
                f" ({100 * rms / r:.1f} % / {100 * mx / r:.1f} % of R)"
            )
        if self.state_durations_s:
            parts = ", ".join(f"{k} {v:.1f} s" for k, v in self.state_durations_s.items())
            out.append(f"time per state         {parts}")
        out.append(
            f"{'result':<23}" + ("PASS" if self.passed else "FAIL: " + "; ".join(self.failures))
        )
        return out


def evaluate(
    truth: Mapping[str, np.ndarray],
    steps: Mapping[str, np.ndarray] | None = None,
    *,
    radius_m: float | None = None,
    sysid: int | None = None,
    capture_fraction: float = 0.1,
    min_dwell_s: float = 60.0,
    max_steady_rms_fraction: float | None = None,
) -> Scorecard:
    """Score a run; ``radius_m`` overrides steps.csv's radius (needed when there is no steps.csv).

    It fails when the vehicle is never captured or the steady RMS error exceeds
    ``max_steady_rms_fraction`` * R. The default, ``capture_fraction / sqrt(2)``, is the RMS of
    a sinusoid whose peaks just touch the band's edges: a captured run above it spends most of
    its time near the edge of the band rather than on the circle.
    """
    if max_steady_rms_fraction is None:
        max_steady_rms_fraction = capture_fraction / math.sqrt(2.0)
    if not 0.0 < capture_fraction < 1.0:
        raise ValueError(f"capture_fraction must be in (0, 1), got {capture_fraction!r}")
    if not max_steady_rms_fraction > 0.0:
        raise ValueError(f"max_steady_rms_fraction must be > 0, got {max_steady_rms_fraction!r}")
    if not min_dwell_s >= 0.0:
        raise ValueError(f"min_dwell_s must be >= 0, got {min_dwell_s!r}")
    t_all = _floats(truth, "t_s", "truth.csv")
    keep = np.ones(len(t_all), dtype=bool)
    if "sysid" in truth:
        ids = _floats(truth, "sysid", "truth.csv").astype(int)
        present = sorted(set(ids.tolist()))
        if sysid is None and len(present) > 1:
            raise ValueError(f"truth.csv holds several vehicles {present}: pass sysid")
        if sysid is not None:
            if sysid not in present:
                raise ValueError(f"sysid {sysid!r} is not in truth.csv (present: {present})")
            keep = ids == sysid
    t = t_all[keep]
    if len(t) < 2:
        raise ValueError(f"truth.csv must hold at least 2 rows for the vehicle, got {len(t)}")
    veh = np.column_stack([_floats(truth, c, "truth.csv")[keep] for c in ("e_m", "n_m")])
    tgt = np.column_stack([_floats(truth, c, "truth.csv")[keep] for c in ("tgt_e_m", "tgt_n_m")])

    durations: dict[str, float] = {}
    engage: float | None = None
    if steps is not None and len(steps.get("t_s", ())) > 0:
        st = _floats(steps, "t_s", "steps.csv")
        states = [str(s) for s in steps["state"]] if "state" in steps else []
        if states:
            durations = state_durations_s(st, states)
            tracking = [i for i, s in enumerate(states) if s == "TRACKING"]
            engage = float(st[tracking[0]]) if tracking else None
    if radius_m is not None:
        if not (math.isfinite(radius_m) and radius_m > 0):
            raise ValueError(f"radius_m must be a finite number > 0, got {radius_m!r}")
        r_t: FloatArray = np.full(len(t), float(radius_m))
    else:
        if steps is None or "circle_radius_m" not in steps or len(steps["circle_radius_m"]) == 0:
            raise ValueError("no radius: pass radius_m or a steps.csv with circle_radius_m")
        st = _floats(steps, "t_s", "steps.csv")
        sr = _floats(steps, "circle_radius_m", "steps.csv")
        ok = np.isfinite(sr) & (sr > 0)
        if not ok.any():
            raise ValueError("steps.csv circle_radius_m has no finite value > 0")
        r_t = step_lookup(t, st[ok], sr[ok])

    err = radial_error_m(veh, tgt, r_t)
    t_c = capture_time_s(t, err, capture_fraction * r_t, min_dwell_s)
    last = t >= t[-1] - min_dwell_s
    if engage is not None:
        last &= t >= engage
    win_rms = float(np.sqrt(np.mean(err[last] ** 2))) if last.any() else None
    win_max = float(np.max(err[last])) if last.any() else None
    failures: list[str] = []
    rms = mx = None
    if t_c is None:
        failures.append(
            f"not captured (within {100 * capture_fraction:.0f} % of R for the last "
            f"{min_dwell_s:.0f} s or more)"
        )
        r_report = float(np.median(r_t))
    else:
        after = t >= t_c
        rms = float(np.sqrt(np.mean(err[after] ** 2)))
        mx = float(np.max(err[after]))
        r_report = float(np.median(r_t[after]))
        if rms > max_steady_rms_fraction * r_report:
            failures.append(
                f"steady RMS error {rms:.2f} m above {100 * max_steady_rms_fraction:.1f} % of R"
            )
    return Scorecard(
        duration_s=float(t[-1] - t[0]),
        radius_m=r_report,
        capture_fraction=capture_fraction,
        capture_time_s=t_c,
        engage_time_s=engage,
        steady_rms_m=rms,
        steady_max_m=mx,
        last_window_rms_m=win_rms,
        last_window_max_m=win_max,
        window_s=min_dwell_s,
        state_durations_s=durations,
        failures=tuple(failures),
    )
