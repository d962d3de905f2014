"""Closed loop: the §3 synthesis as a 50 Hz feedback, exact integration between commands."""

from __future__ import annotations

import numpy as np
import pytest

from companion.guidance.time_optimal import (
    CAPTURE_TOL,
    feedback_turn_rates,
    plan_times,
    plan_to_circle,
)

SPEED = 15.0
RADIUS = 15.0
DT = 0.02


def _flow(x, y, th, w, t):
    th1 = th + w * t
    with np.errstate(invalid="ignore", divide="ignore"):
        dx = np.where(w != 0.0, SPEED / w * (np.sin(th1) - np.sin(th)), SPEED * t * np.cos(th))
        dy = np.where(w != 0.0, -SPEED / w * (np.cos(th1) - np.cos(th)), SPEED * t * np.sin(th))
    return x + dx, y + dy, th1


def _near_circle(x, y, th, big_r, direction):
    if direction == "cw":
        y, th = -y, -th
    pos = np.abs(np.hypot(x, y) - big_r) <= CAPTURE_TOL * RADIUS
    head = np.abs(np.angle(np.exp(1j * (th - np.arctan2(x, -y))))) <= CAPTURE_TOL
    return pos & head


def _closed_loop(x, y, th, big_r, direction):
    """Replan every DT.  Capture: at the first tick with T(x_k) <= DT, at t_k + T(x_k) (the rest
    of the plan is shorter than a period), or at t_k if x_k is within CAPTURE_TOL of C (a
    sampled controller cannot hit C exactly, and just off C the exact T jumps to about a lap).
    A switch is a change of turn direction (left / straight / right): at a switch of the plan
    the feedback flies one period at the plan's mean rate, and small look-ahead trims change the
    magnitude of a command without turning the other way; chattering flips the direction."""
    n = x.shape[0]
    t0 = plan_times(x, y, th, RADIUS, SPEED, direction, big_r)
    plan_switches = np.array(
        [
            len(plan_to_circle(a, b, c, RADIUS, SPEED, direction, big_r).segments) - 1
            for a, b, c in zip(x, y, th, strict=True)
        ]
    )
    capture = np.full(n, np.nan)
    switches = np.zeros(n, dtype=int)
    changes = np.zeros(n, dtype=int)
    prev = np.full(n, np.nan)
    active = np.ones(n, dtype=bool)
    t = 0.0
    for _ in range(int(2.0 * t0.max() / DT) + 50):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        remaining = plan_times(x[idx], y[idx], th[idx], RADIUS, SPEED, direction, big_r)
        near = _near_circle(x[idx], y[idx], th[idx], big_r, direction)
        done = (remaining <= DT) | near
        capture[idx[done]] = t + np.where(near[done], 0.0, remaining[done])
        active[idx[done]] = False
        idx = idx[~done]
        if idx.size == 0:
            break
        p = prev[idx]
        u = (
            feedback_turn_rates(
                x[idx],
                y[idx],
                th[idx],
                RADIUS,
                SPEED,
                direction,
                big_r,
                previous_turn_rate_rad_s=np.where(np.isnan(p), 0.0, p),
                control_period_s=DT,
            )
            if not np.isnan(p).any()
            else feedback_turn_rates(
                x[idx], y[idx], th[idx], RADIUS, SPEED, direction, big_r, control_period_s=DT
            )
        )
        switches[idx] += (~np.isnan(p)) & (np.sign(u) != np.sign(p))
        changes[idx] += (~np.isnan(p)) & (u != p)
        prev[idx] = u
        x[idx], y[idx], th[idx] = _flow(x[idx], y[idx], th[idx], u, DT)
        t += DT
    return t0, capture, switches, plan_switches, changes


@pytest.mark.parametrize(("big_r_over_r", "direction", "seed"), [(1.0, "ccw", 1), (2.5, "cw", 2)])
def test_closed_loop_capture_time_and_no_chattering(big_r_over_r, direction, seed):
    rng = np.random.default_rng(seed)
    n = 500
    big_r = big_r_over_r * RADIUS
    dist = rng.uniform(0.0, 6.0 * RADIUS, n)
    ang = rng.uniform(-np.pi, np.pi, n)
    x = (big_r + dist) * np.cos(ang)
    y = (big_r + dist) * np.sin(ang)
    th = rng.uniform(-np.pi, np.pi, n)
    t0, capture, switches, plan_switches, _ = _closed_loop(x, y, th, big_r, direction)
    assert not np.isnan(capture).any()
    ratio = (capture - 2 * DT) / t0
    print(
        f"R/r={big_r_over_r}: capture/min max {np.max(capture / t0):.5f}, "
        f"max (capture - 2 dt)/min {ratio.max():.5f}, extra switches max "
        f"{np.max(switches - plan_switches)}"
    )
    assert np.all(capture <= (1.0 + 1e-2) * t0 + 2 * DT)
    assert np.all(switches <= plan_switches + 2)
