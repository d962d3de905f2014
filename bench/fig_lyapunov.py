"""Paper §2.1.3, §2.2.3: Figures 1-3 of the Lyapunov-LaSalle laws as numbers and PNGs; t* cost.

Run: .venv/bin/python bench/fig_lyapunov.py   (writes docs/figures/lyapunov_*.png, prints figures)
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from pathlib import Path

import matplotlib
import numpy as np
from scipy.integrate import solve_ivp

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from companion.geometry.so3 import exp_so3, left_jacobian_so3
from companion.guidance.lyapunov2d import lyapunov_2d, turn_rate
from companion.guidance.lyapunov3d import body_rates, lyapunov_3d
from companion.guidance.lyapunov_tstar import time_to_band_2d, time_to_band_3d

OUT = Path(__file__).resolve().parent.parent / "docs" / "figures"


def _paper_literal_turn_rate(x: float, y: float, th: float, eps: float) -> float:
    """Eq. 2.4's example k-bar with x_bar in the paper's own length unit (speed 1, r = 2)."""
    u_max, a = 0.5, 0.1
    xb = math.cos(th) * x + math.sin(th) * y
    if xb >= 0:
        return u_max
    if xb <= -eps:
        return a
    z = 1 / (xb + eps) + 1 / xb
    return a + (u_max - a) * (math.exp(-z) / (1 + math.exp(-z)) if z > 0 else 1 / (1 + math.exp(z)))


def _run_2d(law_fn, t_end: float = 200.0) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[no-untyped-def]
    def rhs(_t: float, s: np.ndarray) -> list[float]:
        return [math.cos(s[2]), math.sin(s[2]), law_fn(s[0], s[1], s[2])]

    ts = np.linspace(0.0, t_end, 20001)
    sol = solve_ivp(
        rhs, (0, t_end), [20.0, 0.0, 0.0], method="DOP853", t_eval=ts, rtol=1e-11, atol=1e-11
    )
    return sol.t, sol.y.T


def _last_exit(ts: np.ndarray, d: np.ndarray, level: float) -> float:
    """The time after which d stays below level for good."""
    above = np.nonzero(d >= level)[0]
    return float(ts[above[-1] + 1]) if above.size else 0.0


def figure_1() -> None:
    print(
        "== Figure 1 (paper §2.1.3): start (20, 0, 0), speed 1, r = 2 (u_max = 0.5), a = 0.1, 200 s"
    )
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.2))
    for ax, eps in zip(axes, (2.0, 0.5), strict=True):
        law = dict(radius_m=2.0, speed_m_s=1.0, a_rad_s=0.1, eps_m=eps)
        for label, fn in [
            (
                "ours (nondimensional, lengths / r)",
                lambda x, y, th, law=law: turn_rate(x, y, th, **law),
            ),
            (
                "paper-literal exponent units",
                lambda x, y, th, eps=eps: _paper_literal_turn_rate(x, y, th, eps),
            ),
        ]:
            ts, traj = _run_2d(fn)
            radial = np.abs(np.hypot(traj[:, 0], traj[:, 1]) - 2.0)
            red = np.sqrt([lyapunov_2d(*s, circle_radius_m=2.0) for s in traj])
            print(
                f"  eps = {eps:3}  {label:36s}: radial |d - r| after 200 s = {radial[-1]:.4f} m, "
                f"sqrt(V) = {red[-1]:.4f} m; stays within 50 % of r from t = "
                f"{_last_exit(ts, radial, 1.0):.1f} s (radial) / "
                f"{_last_exit(ts, red, 1.0):.1f} s (sqrt V)"
            )
            if label.startswith("ours"):
                ax.plot(traj[:, 0], traj[:, 1], lw=0.8, label="closed loop, eq. 2.4")
                t_star = time_to_band_2d(20.0, 0.0, 0.0, **law)
                print(f"             t* (time_to_band_2d, dt 0.1 s): {t_star:.2f} s")
        phi = np.linspace(0, 2 * math.pi, 200)
        ax.plot(2 * np.cos(phi), 2 * np.sin(phi), "k--", lw=1, label="C (r = 2)")
        ax.plot([20], [0], "ro", label="start (20, 0, 0)")
        ax.set_aspect("equal")
        ax.set_title(f"({'a' if eps == 2.0 else 'b'}) eps = {eps}")
        ax.set_xlabel("x (East)")
        ax.set_ylabel("y (North)")
        ax.legend(loc="upper left", fontsize=8)
    fig.suptitle("Figure 1: Lyapunov-LaSalle 2D law, u_max = 0.5, a = 0.1, 200 time units")
    fig.tight_layout()
    fig.savefig(OUT / "lyapunov_fig1_2d.png", dpi=110)
    plt.close(fig)


PAPER_3D = dict(
    radius_m=2.0, speed_m_s=1.0, rate_limits_rad_s=(0.1, 0.1, 0.5), sigma=1.0, a_rad_s=0.1
)


def _run_3d(law: dict, x0: np.ndarray, r0: np.ndarray, t_end: float, h: float = 0.01) -> tuple:
    """Exact-step closed loop on SO(3): rates held over h, exponential map and left Jacobian."""
    n = round(t_end / h)
    xs = np.empty((n + 1, 3))
    rs = np.empty((n + 1, 3, 3))
    xs[0], rs[0] = x0, r0
    x, rot = x0, r0
    e1 = np.array([1.0, 0.0, 0.0])
    for i in range(n):
        w = body_rates(x, rot, **law) * h
        x, rot = x + rot @ left_jacobian_so3(w) @ e1 * h, rot @ exp_so3(w)
        xs[i + 1], rs[i + 1] = x, rot
    return np.arange(n + 1) * h, xs, rs


def figures_2_3() -> None:
    print(
        "== Figures 2, 3 (paper §2.2.3): start (50, 20, 20) level, "
        "u1 = u2 = 0.1, u3 = 0.5, a3 = 0.1"
    )
    for num, eps in ((2, 3.0), (3, 1.0)):
        for sigma in (1.0, 4.0):
            law = dict(PAPER_3D, eps_m=eps, sigma=sigma)
            ts, xs, rs = _run_3d(law, np.array([50.0, 20.0, 20.0]), np.eye(3), 200.0)
            radial = np.abs(np.hypot(xs[:, 0], xs[:, 1]) - 2.0)
            vs = np.array(
                [
                    lyapunov_3d(x, r, radius_m=2.0, sigma=sigma)
                    for x, r in zip(xs[::100], rs[::100], strict=True)
                ]
            )
            t_star = time_to_band_3d(xs[0], rs[0], **law)
            note = " (the paper's sigma = 1 in its own length unit)" if sigma == 4.0 else ""
            print(
                f"  Figure {num}: eps = {eps}, sigma = {sigma}{note}: after 200 s radial |d - r| = "
                f"{radial[-1]:.4f}, altitude = {xs[-1, 2]:.2e}, R33 = {rs[-1, 2, 2]:.12f}, "
                f"V/V0 = {vs[-1] / vs[0]:.2e}, max step increase of V = {np.max(np.diff(vs)):.1e}, "
                f"t* = {t_star:.1f} s"
            )
            if sigma != 1.0:
                continue
            fig = plt.figure(figsize=(13, 4.6))
            ax = fig.add_subplot(1, 3, 1, projection="3d")
            ax.plot(xs[:, 0], xs[:, 1], xs[:, 2], lw=0.8)
            phi = np.linspace(0, 2 * math.pi, 200)
            ax.plot(2 * np.cos(phi), 2 * np.sin(phi), 0 * phi, "k--", lw=1)
            ax.set_title("(a) trajectory")
            ax2 = fig.add_subplot(1, 3, 2)
            ax2.plot(xs[:, 0], xs[:, 1], lw=0.8)
            ax2.plot(2 * np.cos(phi), 2 * np.sin(phi), "k--", lw=1)
            ax2.set_aspect("equal")
            ax2.set_title("(b) horizontal projection")
            ax3 = fig.add_subplot(1, 3, 3)
            ax3.plot(ts, xs[:, 2])
            ax3.set_xlabel("t")
            ax3.set_ylabel("x3")
            ax3.set_title("(b) altitude x3(t)")
            fig.suptitle(f"Figure {num}: 3D Lyapunov-LaSalle law, sigma = 1, eps = {eps}")
            fig.tight_layout()
            fig.savefig(OUT / f"lyapunov_fig{num}_3d.png", dpi=110)
            plt.close(fig)

    law = dict(PAPER_3D, eps_m=1.0)
    th = 0.4
    x0 = 2.0 * np.array([math.sin(th), math.cos(th), 0.0])
    r0 = np.diag([1.0, -1.0, -1.0]) @ exp_so3([0, 0, th])
    _, xs, rs = _run_3d(law, x0, r0 @ exp_so3([1e-3, 0, 0]), 300.0, h=0.05)
    v2 = 2 * (1 - rs[:, 2, 2])
    t_leave = 0.05 * int(np.argmax(v2 < 3.9))
    print(
        f"  C2 + 1e-3 rad roll: V2 = 2(1 - R33) from {v2[0]:.7f} drops below 3.9 at "
        f"t = {t_leave:.1f} s; "
        f"after 300 s R33 = {rs[-1, 2, 2]:.6f}, altitude {xs[-1, 2]:.2e}"
    )


def _us_per_call(fn, calls: list) -> list[float]:  # type: ignore[no-untyped-def]
    """Best of 3 per call: the machine is shared, the minimum is the cost without interference."""
    out = []
    for args in calls:
        best = math.inf
        for _ in range(3):
            t0 = time.perf_counter()
            fn(*args)
            best = min(best, time.perf_counter() - t0)
        out.append(best * 1e6)
    return out


def _summary(us: list[float]) -> str:
    return (
        f"median {statistics.median(us):.0f} us, p95 {np.percentile(us, 95):.0f} us, "
        f"max {max(us):.0f} us"
    )


def timing() -> None:
    print("== cost per call (CPython, best of 3 per call)")
    rng = np.random.default_rng(1)
    v, r = 20.0, 100.0
    law2 = dict(radius_m=r, speed_m_s=v, a_rad_s=0.2 * v / r, eps_m=0.5 * r)
    starts = []
    for _ in range(300):
        rho, ang = r * rng.uniform(0, 10), rng.uniform(-math.pi, math.pi)
        starts.append((rho * math.cos(ang), rho * math.sin(ang), rng.uniform(-math.pi, math.pi)))
    law_calls = _us_per_call(lambda *s: turn_rate(*s, **law2), starts)
    tb = _us_per_call(lambda *s: time_to_band_2d(*s, **law2), starts)
    results = [time_to_band_2d(*s, **law2) for s in starts]
    finite = [t for t in results if math.isfinite(t)]
    print(f"  turn_rate: median {statistics.median(law_calls):.1f} us")
    print(
        "  time_to_band_2d (V 20 m/s, r 100 m, a 0.04 rad/s, eps 50 m, 300 starts 0-10 r, "
        f"dt 0.1 s, horizon 600 s): {_summary(tb)}; t* median {statistics.median(finite):.1f} s, "
        f"max {max(finite):.1f} s, {len(results) - len(finite)} of {len(results)} inf"
    )
    law3 = dict(
        radius_m=r,
        speed_m_s=v,
        rate_limits_rad_s=(0.5, 0.5, v / r),
        sigma=1.0,
        eps_m=0.5 * r,
        a_rad_s=0.2 * v / r,
    )
    calls3 = []
    for _ in range(100):
        p = rng.normal(scale=3 * r, size=3)
        p[2] = rng.uniform(-0.5 * r, 0.5 * r)
        att = [rng.normal(scale=0.2), rng.normal(scale=0.2), rng.uniform(-3, 3)]
        calls3.append((p, exp_so3(att)))
    br = _us_per_call(lambda p, rot: body_rates(p, rot, **law3), calls3)
    tb3 = _us_per_call(lambda p, rot: time_to_band_3d(p, rot, **law3), calls3)
    print(f"  body_rates: median {statistics.median(br):.1f} us")
    print(
        "  time_to_band_3d (same vehicle, u1 = u2 = 0.5 rad/s, 100 starts ~N(0, 3 r), "
        f"|alt| < r/2, tilted up to ~0.2 rad): {_summary(tb3)}"
    )


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    figure_1()
    figures_2_3()
    timing()
    print(f"PNGs in {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
