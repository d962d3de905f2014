"""``companion plot LOGDIR [--out PNG]``: ground track with the circle, radial error with states.

Reads ``LOGDIR/steps.csv`` (the daemon's view, docs/architecture.md) and, when present,
``LOGDIR/truth.csv`` (the simulator's ground truth). Left: the ground track of vehicle and target
(truth when there is one, else the daemon's estimate) with the circle C_{t+t*} the daemon was
flying toward at a few times and at the end. Right: signed radial error |p - c| - R against
time, linear inside the capture band and logarithmic beyond it (the daemon's view against its
target estimate and, with truth, against the true target), over bands coloured by supervision
state. matplotlib is an optional extra (``pip install 'companion[plot]'``), Agg backend only.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion.app.scorecard import Columns, evaluate, read_columns, step_lookup

INSTALL_HINT = (
    "matplotlib is needed for plots: pip install 'companion[plot]'  (or pip install matplotlib)"
)

STATE_COLOURS = {
    "DISENGAGED": "#d9d9d9",
    "TRACKING": "#c7e9c0",
    "PREDICTING": "#fdd0a2",
    "HOLDING": "#fcbba1",
    "LINK_LOST": "#bcbddc",
    "TRIPPED": "#fb6a4a",  # the envelope monitor stopped the setpoints (issue 13)
}
N_CIRCLES = 5  # circles drawn along the way, besides the final one
CAPTURE_FRACTION = 0.1  # the scorecard's default band


class PlotUnavailable(RuntimeError):
    """matplotlib is not installed."""


def _segments(t_s: np.ndarray, states: Sequence[str]) -> list[tuple[str, float, float]]:
    """Runs of equal state as (state, t_start_s, t_end_s); a run lasts until the next one starts."""
    out: list[tuple[str, float, float]] = []
    for i, s in enumerate(states):
        t = float(t_s[i])
        if out and out[-1][0] == s:
            out[-1] = (s, out[-1][1], t)
        else:
            if out:
                out[-1] = (out[-1][0], out[-1][1], t)
            out.append((s, t, t))
    return out


def _float_col(cols: Columns, name: str, n: int) -> np.ndarray:
    a = cols.get(name)
    if a is None or np.asarray(a).dtype.kind not in "fiu":
        return np.full(n, math.nan)
    return np.asarray(a, dtype=np.float64)


@dataclass(frozen=True)
class _Run:
    """What a log directory holds, as float arrays (NaN where a value is missing)."""

    t_s: np.ndarray  # steps
    states: list[str]
    col: dict[str, np.ndarray]  # steps columns
    truth_t_s: np.ndarray | None = None
    truth_veh_en_m: np.ndarray | None = None  # (N, 2)
    truth_tgt_en_m: np.ndarray | None = None  # (N, 2)


def _load(log_dir: Path) -> tuple[_Run, Columns, Columns | None]:
    steps_path = log_dir / "steps.csv"
    if not log_dir.is_dir():
        raise ValueError(f"LOGDIR {str(log_dir)!r} does not exist or is not a directory")
    if not steps_path.exists():
        raise ValueError(f"LOGDIR {str(log_dir)!r} has no steps.csv")
    steps = read_columns(steps_path)
    if "t_s" not in steps or len(steps["t_s"]) == 0:
        raise ValueError(f"{str(steps_path)!r} has no rows")
    st = _float_col(steps, "t_s", 0)
    n = len(st)
    states = [str(s) for s in steps.get("state", np.array(["?"] * n))]
    col = {k: _float_col(steps, k, n) for k in steps}
    truth_path = log_dir / "truth.csv"
    truth = read_columns(truth_path) if truth_path.exists() else None
    if truth is None or "e_m" not in truth or len(truth["e_m"]) == 0:
        return _Run(st, states, col), steps, truth
    tt = _float_col(truth, "t_s", 0)
    sysids = _float_col(truth, "sysid", len(tt))
    keep = np.ones(len(tt), dtype=bool)
    if np.isfinite(sysids).any():
        keep = sysids == np.nanmin(sysids)  # one vehicle: the lowest sysid if there are several

    def xy(e: str, n_: str) -> np.ndarray:
        return np.column_stack(
            [_float_col(truth, e, len(tt))[keep], _float_col(truth, n_, len(tt))[keep]]
        )

    run = _Run(st, states, col, tt[keep], xy("e_m", "n_m"), xy("tgt_e_m", "tgt_n_m"))
    return run, steps, truth


def _draw_map(ax: Any, run: _Run) -> None:
    col = run.col
    nan = np.full(len(run.t_s), math.nan)
    if run.truth_veh_en_m is not None and run.truth_tgt_en_m is not None:
        veh, tgt = run.truth_veh_en_m, run.truth_tgt_en_m
        ax.plot(veh[:, 0], veh[:, 1], color="#1f77b4", lw=1.0, label="vehicle (truth)")
        ax.plot(tgt[:, 0], tgt[:, 1], color="#d62728", lw=2.0, label="target (truth)")
        est_e, est_n = col.get("tgt_e_m", nan), col.get("tgt_n_m", nan)
        if np.isfinite(est_e).any():
            ax.plot(est_e, est_n, color="#ff9896", lw=0.8, ls="--", label="target estimate")
    else:
        veh = np.column_stack([col.get("veh_e_m", nan), col.get("veh_n_m", nan)])
        tgt = np.column_stack([col.get("tgt_e_m", nan), col.get("tgt_n_m", nan)])
        ax.plot(veh[:, 0], veh[:, 1], color="#1f77b4", lw=1.0, label="vehicle")
        ax.plot(tgt[:, 0], tgt[:, 1], color="#d62728", lw=1.5, label="target estimate")
    ce, cn, cr = (
        col.get("centre_e_m", nan),
        col.get("centre_n_m", nan),
        col.get("circle_radius_m", nan),
    )
    ok = np.flatnonzero(np.isfinite(ce) & np.isfinite(cn) & np.isfinite(cr) & (cr > 0))
    phi = np.linspace(0.0, 2.0 * math.pi, 181)
    if len(ok):
        picks = ok[np.linspace(0, len(ok) - 1, N_CIRCLES + 1).round().astype(int)]
        for j, i in enumerate(picks):
            last = j == len(picks) - 1
            ax.plot(
                ce[i] + cr[i] * np.cos(phi),
                cn[i] + cr[i] * np.sin(phi),
                color="#2ca02c",
                lw=1.6 if last else 0.7,
                alpha=1.0 if last else 0.45,
                label=f"circle C(t+t*) at a few t, R = {cr[i]:.0f} m" if last else None,
            )
            ax.plot(ce[i], cn[i], "+", color="#2ca02c", ms=6 if last else 4)
            ax.annotate(
                f"{run.t_s[i]:.0f} s",
                (ce[i], cn[i] + cr[i]),
                fontsize=7,
                color="#2ca02c",
                ha="center",
            )
    finite = np.flatnonzero(np.isfinite(veh).all(axis=1))
    if len(finite):
        ax.plot(*veh[finite[0]], "o", color="#1f77b4", ms=5)
        ax.plot(*veh[finite[-1]], ">", color="#1f77b4", ms=6)
    tgt_ok = np.flatnonzero(np.isfinite(tgt).all(axis=1))
    if len(tgt_ok):
        ax.plot(*tgt[tgt_ok[-1]], "s", color="#d62728", ms=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("East (m)")
    ax.set_ylabel("North (m)")
    ax.set_title("ground track (o start, > / square: end)")
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize=8)


def _signed(veh_en_m: np.ndarray, tgt_en_m: np.ndarray, radius_m: np.ndarray) -> np.ndarray:
    """|vehicle - target| - R: negative inside the circle, positive outside."""
    d = np.hypot(veh_en_m[:, 0] - tgt_en_m[:, 0], veh_en_m[:, 1] - tgt_en_m[:, 1])
    return np.asarray(d - radius_m, dtype=np.float64)


def _draw_error(ax: Any, run: _Run, capture_time_s: float | None, patch: Any) -> None:
    st, col = run.t_s, run.col
    nan = np.full(len(st), math.nan)
    legend: dict[str, Any] = {}
    for s, t0, t1 in _segments(st, run.states):
        colour = STATE_COLOURS.get(s, "#ffffff")
        ax.axvspan(t0, t1, color=colour, lw=0)
        legend.setdefault(s, patch(color=colour, label=s))
    handles = []
    cr = col.get("circle_radius_m", nan)
    ok_r = np.isfinite(cr) & (cr > 0)
    band = CAPTURE_FRACTION * float(np.median(cr[ok_r])) if ok_r.any() else 10.0
    # The daemon's view: vehicle against its own target estimate z(t) (steps.csv).
    veh = np.column_stack([col.get("veh_e_m", nan), col.get("veh_n_m", nan)])
    est = np.column_stack([col.get("tgt_e_m", nan), col.get("tgt_n_m", nan)])
    daemon_err = _signed(veh, est, cr)
    if not np.isfinite(daemon_err).any():
        daemon_err = col.get("radial_error_m", nan)  # unsigned, as the core logs it
    if np.isfinite(daemon_err).any():
        (h,) = ax.plot(st, daemon_err, color="#555555", lw=0.8, label="daemon's view (estimate)")
        handles.append(h)
    if (
        run.truth_t_s is not None
        and run.truth_veh_en_m is not None
        and run.truth_tgt_en_m is not None
        and ok_r.any()
    ):
        tt = run.truth_t_s
        inside = tt >= st[ok_r][0]  # no circle before the first one the daemon chose
        r_t = step_lookup(tt[inside], st[ok_r], cr[ok_r])
        true_err = _signed(run.truth_veh_en_m[inside], run.truth_tgt_en_m[inside], r_t)
        (h,) = ax.plot(tt[inside], true_err, color="#1f77b4", lw=1.1, label="against true target")
        handles.append(h)
    ax.axhspan(-band, band, color="#ffffff", alpha=0.55, lw=0)  # a lighter strip over any state
    for y in (-band, band):
        ax.axhline(y, color="#006d2c", lw=0.8, ls="--")
    ax.annotate(
        f" capture band ±{100 * CAPTURE_FRACTION:.0f} % of R",
        (float(st[0]), band),
        fontsize=7,
        color="#006d2c",
        va="bottom",
    )
    ax.axhline(0.0, color="#006d2c", lw=0.8)
    if capture_time_s is not None:
        ax.axvline(capture_time_s, color="#2ca02c", lw=1.0)
        ax.annotate(
            f" captured {capture_time_s:.0f} s",
            (capture_time_s, 0.02),
            xycoords=("data", "axes fraction"),
            fontsize=8,
            color="#2ca02c",
        )
    # Linear inside the band (the steady error), logarithmic beyond it (the approach).
    ax.set_yscale("symlog", linthresh=band)
    ax.set_xlim(float(st[0]), float(st[-1]))
    ax.set_xlabel("t (s, vehicle time)")
    ax.set_ylabel("radial error |p - c| - R (m; < 0 inside the circle)")
    ax.set_title("radial error and supervision state")
    ax.grid(True, which="major", lw=0.3)
    ax.legend(handles=handles + list(legend.values()), loc="upper right", fontsize=8)


def render(
    log_dir: str | Path,
    out: str | Path | None = None,
    title: str | None = None,
    capture_time_s: float | None = None,
) -> Path:
    """Draw LOGDIR's plot to ``out`` (default LOGDIR/plot.png); raises PlotUnavailable, ValueError.

    ``capture_time_s`` (from the scorecard) draws a vertical line; it is computed here from
    truth.csv when not given.
    """
    try:
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.figure import Figure
        from matplotlib.patches import Patch
    except ImportError as exc:
        raise PlotUnavailable(INSTALL_HINT) from exc

    log_dir = Path(log_dir)
    run, steps, truth = _load(log_dir)
    if capture_time_s is None and truth is not None:
        try:
            capture_time_s = evaluate(
                truth, steps, capture_fraction=CAPTURE_FRACTION
            ).capture_time_s
        except ValueError:
            capture_time_s = None  # e.g. several vehicles in truth.csv: just no capture line
    fig = Figure(figsize=(13.0, 6.0), dpi=110, layout="constrained")
    ax_map, ax_err = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.0, 1.25]})
    _draw_map(ax_map, run)
    _draw_error(ax_err, run, capture_time_s, Patch)
    if title:
        fig.suptitle(title)
    out_path = Path(out) if out is not None else log_dir / "plot.png"
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path)
    return out_path


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``companion plot``; 0 on success, 1 on a bad log dir, 2 without matplotlib."""
    parser = argparse.ArgumentParser(
        prog="companion plot",
        description="Ground track with the circle, and radial error with the supervision states.",
    )
    parser.add_argument("logdir", help="directory with steps.csv (and truth.csv)")
    parser.add_argument("--out", help="PNG to write (default LOGDIR/plot.png)")
    parser.add_argument("--title", help="figure title")
    args = parser.parse_args(argv)
    try:
        path = render(args.logdir, args.out, args.title)
    except PlotUnavailable as exc:
        print(exc, file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:
        print(f"companion plot: {exc}", file=sys.stderr)
        return 1
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
