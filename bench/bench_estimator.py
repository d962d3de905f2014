"""Benchmark of ``TargetEstimator``'s target models (paper §4.2 eq. 4.1's EKF, the IMM, CV).

Seeded simulated targets (straight road, constant turn, S-curve, stop-and-go, corners), 5 Hz
positions with 3 m noise per axis. For each, the RMS 3D error of ``predict(t + h)`` against the
truth for h = 5, 10, 20, 60 s, from every sample after a 10 s warm-up, for ``target.model``
ekf, imm and cv, beside the bench's own constant-velocity (CV) Kalman filter on the same
samples (its acceleration PSD tuned once for all targets, from a grid, to minimise its summed
RMS at h = 10 s, as the estimators' defaults were). Issue 12 §1's bar: the IMM within 0.9 x
the better of that CV and the EKF on every family at 5, 10 and 20 s. The IMM was tuned on
seeds 0-7; ``--seed-base 100`` runs seeds it was not tuned on. Then the consistency: NEES over
100 runs of a target that moves exactly as the EKF's noise model says, and the cost per
``update`` / ``predict`` call.

    .venv/bin/python bench/bench_estimator.py [--seeds 20] [--seed-base 0] [--nees-runs 100]
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.stats  # type: ignore[import-untyped]
from numpy.typing import NDArray

from companion.estimation import TargetEstimator

Array = NDArray[np.float64]

RATE_HZ = 5.0
NOISE_M = 3.0
HORIZONS_S = (5.0, 10.0, 20.0, 60.0)  # the issue asks 5, 10, 20; t* reaches 60
WARMUP_S = 10.0
CV_Q_GRID = (0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0)


# -- truth ----------------------------------------------------------------------------------


def integrate(
    duration_s: float,
    speed: Callable[[float], float],
    turn_rate: Callable[[float], float],
    climb: Callable[[float], float],
    heading0_rad: float,
    sub: int = 20,
) -> Array:
    """Truth positions (n, 3) at RATE_HZ from speed / turn-rate / climb profiles (midpoint rule)."""
    dt = 1.0 / RATE_HZ / sub
    n = round(duration_s * RATE_HZ) + 1
    out = np.zeros((n, 3))
    p = np.zeros(3)
    th = heading0_rad
    for k in range(1, n):
        for j in range(sub):
            t = (k - 1) / RATE_HZ + j * dt
            tm = t + 0.5 * dt
            thm = th + 0.5 * dt * turn_rate(t)
            v = speed(tm)
            p = p + dt * np.array([v * math.cos(thm), v * math.sin(thm), climb(tm)])
            th += dt * turn_rate(tm)
        out[k] = p
    return out


def straight(rng: np.random.Generator, duration_s: float) -> Array:
    v = rng.uniform(10.0, 20.0)
    return integrate(duration_s, lambda t: v, lambda t: 0.0, lambda t: 0.0, rng.uniform(-3, 3))


def constant_turn(rng: np.random.Generator, duration_s: float) -> Array:
    v = rng.uniform(8.0, 12.0)
    w = rng.choice([-1.0, 1.0]) * rng.uniform(0.06, 0.12)
    return integrate(duration_s, lambda t: v, lambda t: w, lambda t: 0.0, rng.uniform(-3, 3))


def s_curve(rng: np.random.Generator, duration_s: float) -> Array:
    v = rng.uniform(10.0, 14.0)
    amp, period = rng.uniform(0.5, 0.9), rng.uniform(30.0, 50.0)
    phase = rng.uniform(0, 2 * math.pi)
    om = 2 * math.pi / period

    def w(t: float) -> float:  # theta = theta0 + amp sin(om t + phase)
        return amp * om * math.cos(om * t + phase)

    return integrate(duration_s, lambda t: v, w, lambda t: 0.0, rng.uniform(-3, 3))


def stop_and_go(rng: np.random.Generator, duration_s: float) -> Array:
    """Drive 15 s at ~12 m/s, brake at 2 m/s^2, wait 8 s, pull away turning a 90 deg corner."""
    v_top = rng.uniform(10.0, 14.0)
    t_brake = v_top / 2.0
    cycle = 15.0 + t_brake + 8.0 + t_brake
    side = rng.choice([-1.0, 1.0])

    def speed(t: float) -> float:
        c = t % cycle
        if c < 15.0:
            return v_top
        if c < 15.0 + t_brake:
            return v_top - 2.0 * (c - 15.0)
        if c < 23.0 + t_brake:
            return 0.0
        return 2.0 * (c - 23.0 - t_brake)

    def w(t: float) -> float:  # the corner: 90 deg over the first 4 s of pulling away
        c = t % cycle - 23.0 - t_brake
        return side * (math.pi / 2) / 4.0 if 0.0 <= c < 4.0 else 0.0

    return integrate(duration_s, speed, w, lambda t: 0.0, rng.uniform(-3, 3))


def corners(rng: np.random.Generator, duration_s: float) -> Array:
    """A street grid: blocks of 15-40 s at ~12 m/s, 90 deg corners either way, each taken at
    6 m/s over 4 s after braking for 3 s, then 3 s back up to speed."""
    v_top = rng.uniform(10.0, 14.0)
    events: list[tuple[float, float]] = []  # (corner start, side)
    t = rng.uniform(5.0, 20.0)
    while t < duration_s + 10.0:
        events.append((t, float(rng.choice([-1.0, 1.0]))))
        t += 4.0 + rng.uniform(15.0, 40.0)

    def speed(tt: float) -> float:
        for tc, _ in events:
            if tc - 3.0 <= tt < tc:
                return v_top + (6.0 - v_top) * (tt - (tc - 3.0)) / 3.0
            if tc <= tt < tc + 4.0:
                return 6.0
            if tc + 4.0 <= tt < tc + 7.0:
                return 6.0 + (v_top - 6.0) * (tt - tc - 4.0) / 3.0
        return v_top

    def w(tt: float) -> float:
        for tc, side in events:
            if tc <= tt < tc + 4.0:
                return side * (math.pi / 2) / 4.0
        return 0.0

    return integrate(duration_s, speed, w, lambda t: 0.0, rng.uniform(-3, 3))


SCENARIOS: dict[str, Callable[[np.random.Generator, float], Array]] = {
    "straight road": straight,
    "constant turn": constant_turn,
    "S-curve": s_curve,
    "stop-and-go": stop_and_go,
    "corners": corners,
}
MODELS = ("ekf", "imm", "cv")  # TargetEstimator's target.model choices


# -- the constant-velocity baseline ---------------------------------------------------------


class ConstantVelocityKf:
    """3D constant-velocity Kalman filter, white acceleration of PSD ``q`` (m^2/s^3) per axis."""

    def __init__(self, q: float, pos_std_m: float) -> None:
        self.q, self.r = q, pos_std_m**2
        self.x: Array | None = None
        self.p = np.zeros((6, 6))
        self.t = 0.0

    def _fq(self, dt: float) -> tuple[Array, Array]:
        f = np.eye(6)
        f[:3, 3:] = dt * np.eye(3)
        q = np.zeros((6, 6))
        q[:3, :3] = dt**3 / 3 * np.eye(3)
        q[:3, 3:] = q[3:, :3] = dt**2 / 2 * np.eye(3)
        q[3:, 3:] = dt * np.eye(3)
        return f, self.q * q

    def update(self, t: float, z: Array) -> None:
        if self.x is None:
            self.x = np.concatenate([z, np.zeros(3)])
            self.p = np.diag([self.r] * 3 + [30.0**2] * 3)
            self.t = t
            return
        f, q = self._fq(t - self.t)
        x = f @ self.x
        p = f @ self.p @ f.T + q
        s = p[:3, :3] + self.r * np.eye(3)
        k = p[:, :3] @ np.linalg.inv(s)
        self.x = x + k @ (z - x[:3])
        i_kh = np.eye(6)
        i_kh[:, :3] -= k
        self.p = i_kh @ p @ i_kh.T + self.r * k @ k.T
        self.t = t

    def predict(self, t: float) -> Array:
        assert self.x is not None
        return self.x[:3] + (t - self.t) * self.x[3:]


# -- the runs -------------------------------------------------------------------------------


@dataclass
class Errors:
    sq: dict[float, list[float]]
    nees: dict[float, list[float]]  # e^T P^-1 e of the forecast (3 dof), where P is given

    @classmethod
    def empty(cls) -> Errors:
        return cls({h: [] for h in HORIZONS_S}, {h: [] for h in HORIZONS_S})

    def rms(self, h: float) -> float:
        return math.sqrt(float(np.mean(self.sq[h])))

    def mean_nees(self, h: float) -> float:
        return float(np.mean(self.nees[h]))


def run_scenario(
    make: Callable[[np.random.Generator, float], Array],
    seeds: range,
    duration_s: float,
    estimator_kwargs: dict[str, float | None],
) -> tuple[dict[str, Errors], dict[float, Errors]]:
    """RMS errors of each ``MODELS`` estimator and of the CV baseline over the q grid."""
    ours = {m: Errors.empty() for m in MODELS}
    cvs = {q: Errors.empty() for q in CV_Q_GRID}
    lag = {h: round(h * RATE_HZ) for h in HORIZONS_S}
    for seed in seeds:
        rng = np.random.default_rng(seed)
        truth = make(rng, duration_s + max(HORIZONS_S))
        n_meas = round(duration_s * RATE_HZ) + 1
        z = truth[:n_meas] + rng.normal(0.0, NOISE_M, (n_meas, 3))
        ests = {
            m: TargetEstimator(pos_std_m=NOISE_M, model=m, **estimator_kwargs)  # type: ignore[arg-type]
            for m in MODELS
        }
        cv = {q: ConstantVelocityKf(q, NOISE_M) for q in CV_Q_GRID}
        for k in range(n_meas):
            t = k / RATE_HZ
            for est in ests.values():
                est.update(t, z[k])
            for f in cv.values():
                f.update(t, z[k])
            if t < WARMUP_S:
                continue
            for h in HORIZONS_S:
                truth_h = truth[k + lag[h]]
                for m, est in ests.items():
                    pred = est.predict(t + h)
                    err = pred.pos_enu_m - truth_h
                    ours[m].sq[h].append(float(err @ err))
                    ours[m].nees[h].append(float(err @ np.linalg.solve(pred.pos_cov_m2, err)))
                for q, f in cv.items():
                    cvs[q].sq[h].append(float(np.sum((f.predict(t + h) - truth_h) ** 2)))
    return ours, cvs


def model_truth(
    rng: np.random.Generator, n: int, sub: int, dt: float, q: tuple[float, float, float]
) -> Array:
    """(n, 7) states of eq. 4.1 under white-noise controls (Euler-Maruyama, ``sub`` per sample)."""
    m = (n - 1) * sub
    u = np.zeros((m + 1, 3))
    u[0] = (12.0, 0.0, 0.0)
    u[1:] = u[0] + np.cumsum(rng.normal(0.0, 1.0, (m, 3)) * np.sqrt(np.asarray(q) * dt), axis=0)
    th = rng.uniform(-math.pi, math.pi) + np.concatenate([[0.0], np.cumsum(u[:-1, 2] * dt)])
    pos = np.zeros((m + 1, 3))
    step = np.stack([u[:-1, 0] * np.cos(th[:-1]), u[:-1, 0] * np.sin(th[:-1]), u[:-1, 1]], axis=1)
    pos[1:] = np.cumsum(step * dt, axis=0)
    full = np.column_stack([pos, th, u])
    return full[::sub]


FORECAST_NEES_S = (10.0, 60.0)


def nees(
    runs: int, duration_s: float, model: str = "ekf"
) -> dict[str, tuple[float, float, float, float]]:
    """Average NEES over ``runs`` model-consistent targets, per quantity.

    The truth follows the EKF's own continuous model (eq. 4.1 with white-noise u1, u2, u3 of
    the default PSDs), integrated with 50 substeps per sample. Quantities: the 7-state (the
    EKF's only), the 3D position, and the 3D position forecast h s ahead (``FORECAST_NEES_S``).
    For each: the time-mean of the run-averaged NEES, the 95 % chi-square interval of one
    run-average, and the fraction of sample times whose run-average lies inside it.
    """
    q1, q2, q3 = TargetEstimator(pos_std_m=NOISE_M).process_noise_psd
    n = round(duration_s * RATE_HZ) + 1
    start = round(20.0 * RATE_HZ)
    lags = {h: round(h * RATE_HZ) for h in FORECAST_NEES_S}
    dofs = ({"state": 7} if model == "ekf" else {}) | {"position": 3}
    dofs |= {f"forecast {h:.0f} s": 3 for h in FORECAST_NEES_S}
    sums = {name: np.zeros(n - start) for name in dofs}
    sub = 50
    dt = 1.0 / RATE_HZ / sub
    for run in range(runs):
        rng = np.random.default_rng(10_000 + run)
        truth = model_truth(rng, n + max(lags.values()), sub, dt, (q1, q2, q3))
        est = TargetEstimator(pos_std_m=NOISE_M, model=model)
        for k in range(n):
            x = truth[k]
            t = k / RATE_HZ
            est.update(t, x[:3] + rng.normal(0.0, NOISE_M, 3))
            if k < start:
                continue
            if model == "ekf":
                e = est.state - x
                e[3] = math.remainder(e[3], 2 * math.pi)
                sums["state"][k - start] += float(e @ np.linalg.solve(est.covariance, e))
            now = est.predict(t)
            ep = now.pos_enu_m - x[:3]
            sums["position"][k - start] += float(ep @ np.linalg.solve(now.pos_cov_m2, ep))
            for h, lag in lags.items():
                f = est.predict(t + h)
                ef = f.pos_enu_m - truth[k + lag, :3]
                sums[f"forecast {h:.0f} s"][k - start] += float(
                    ef @ np.linalg.solve(f.pos_cov_m2, ef)
                )
    out = {}
    for name, dof in dofs.items():
        avg = sums[name] / runs
        lo, hi = (scipy.stats.chi2.ppf(pr, dof * runs) / runs for pr in (0.025, 0.975))
        out[name] = (float(avg.mean()), lo, hi, float(np.mean((avg >= lo) & (avg <= hi))))
    return out


def timing(model: str, n: int = 2000, repeats: int = 7) -> tuple[list[float], list[float]]:
    """Microseconds per ``update`` and per ``predict`` (20 s ahead) on a turning target.

    Thread CPU time (``time.thread_time``), so a shared machine's descheduling is not counted;
    one figure per repeat (a fresh estimator on the same samples), best and median reported.
    """
    rng = np.random.default_rng(1)
    truth = constant_turn(rng, n / RATE_HZ)
    z = truth + rng.normal(0.0, NOISE_M, truth.shape)
    t_last = (truth.shape[0] - 1) / RATE_HZ
    per_update, per_predict = [], []
    for _ in range(repeats):
        est = TargetEstimator(pos_std_m=NOISE_M, model=model)
        t0 = time.thread_time()
        for k in range(truth.shape[0]):
            est.update(k / RATE_HZ, z[k])
        t1 = time.thread_time()
        for k in range(n):
            est.predict(t_last + 20.0 + 1e-3 * k)
        t2 = time.thread_time()
        per_update.append((t1 - t0) / truth.shape[0] * 1e6)
        per_predict.append((t2 - t1) / n * 1e6)
    return per_update, per_predict


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--seed-base", type=int, default=0, help="first seed (held-out: 100)")
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--nees-runs", type=int, default=100, help="0 skips the NEES runs")
    ap.add_argument("--turn-hold", type=float, default=None, help="override turn_hold_s")
    args = ap.parse_args()
    kwargs: dict[str, float | None] = {}
    if args.turn_hold is not None:
        kwargs["turn_hold_s"] = args.turn_hold if args.turn_hold > 0 else None
    seeds = range(args.seed_base, args.seed_base + args.seeds)
    print(
        f"targets: seeds {seeds.start}-{seeds.stop - 1} x {args.duration:.0f} s, "
        f"{RATE_HZ:.0f} Hz, {NOISE_M} m noise; predictions from every sample after "
        f"{WARMUP_S:.0f} s"
    )
    results = {
        name: run_scenario(make, seeds, args.duration, kwargs) for name, make in SCENARIOS.items()
    }
    # The CV filter tuned once for all targets, as the EKF and the IMM are: its q with the
    # lowest summed RMS at h = 10 s over the scenarios.
    q_once = min(CV_Q_GRID, key=lambda q: sum(r[1][q].rms(10.0) for r in results.values()))
    print(
        f"RMS 3D error of predict(t + h), m, at h = {' / '.join(f'{h:.0f}' for h in HORIZONS_S)}"
        f" s. CV = the bench's constant-velocity KF, q = {q_once} m^2/s^3 (its best single q);"
    )
    print("bar = 0.9 x the better of CV and the EKF, at 5, 10 and 20 s (issue 12 §1)")
    met_all = True
    for name, (ours, cvs) in results.items():
        cv = cvs[q_once]
        cells = [f"{name:14s}"]
        for label, err in (("EKF", ours["ekf"]), ("CV", cv), ("IMM", ours["imm"])):
            cells.append(f"{label} " + "/".join(f"{err.rms(h):5.1f}" for h in HORIZONS_S))
        bar = [0.9 * min(ours["ekf"].rms(h), cv.rms(h)) for h in HORIZONS_S[:3]]
        met = all(ours["imm"].rms(h) <= b for h, b in zip(HORIZONS_S[:3], bar, strict=True))
        met_all &= met
        cells.append("bar " + "/".join(f"{b:5.1f}" for b in bar) + (" met" if met else " MISSED"))
        cells.append("cv option " + "/".join(f"{ours['cv'].rms(h):5.1f}" for h in HORIZONS_S))
        print(" | ".join(cells))
    print(f"IMM bar met on every family: {'yes' if met_all else 'NO'}")
    print("mean forecast NEES (3 dof: 3 is consistent, above overconfident) at h = 5/10/20/60 s:")
    for name, (ours, _) in results.items():
        cells = [
            f"{m} " + "/".join(f"{ours[m].mean_nees(h):5.2f}" for h in HORIZONS_S)
            for m in ("ekf", "imm")
        ]
        print(f"  {name:14s} " + " | ".join(cells))
    print("CV tuned per scenario (its most favourable q at h = 10 s), for reference:")
    for name, (ours, cvs) in results.items():
        q_best = min(CV_Q_GRID, key=lambda q: cvs[q].rms(10.0))
        print(
            f"  {name:14s} q = {q_best:<4}: h=10 s CV {cvs[q_best].rms(10.0):5.1f}  "
            f"EKF {ours['ekf'].rms(10.0):5.1f}  IMM {ours['imm'].rms(10.0):5.1f}"
        )
    if args.nees_runs > 0:
        for model in ("ekf", "imm"):
            print(
                f"NEES, {model}, over {args.nees_runs} runs of 60 s of eq. 4.1's model "
                "(from t = 20 s):"
            )
            for name, (avg, lo, hi, inside) in nees(args.nees_runs, 60.0, model).items():
                print(
                    f"  {name:12s} {avg:5.2f}  95 % interval of a run-average "
                    f"[{lo:.2f}, {hi:.2f}]  ({100 * inside:.0f} % of sample times inside)"
                )
    for model in MODELS:
        us_u, us_p = timing(model)
        print(
            f"CPU cost, {model} (best / median of {len(us_u)}): {min(us_u):.0f} / "
            f"{np.median(us_u):.0f} us per update, {min(us_p):.0f} / {np.median(us_p):.0f} us "
            f"per predict (20 s ahead); load average {os.getloadavg()[0]:.1f} on "
            f"{os.cpu_count()} CPUs"
        )


if __name__ == "__main__":
    main()
