"""Time-optimal synthesis to the circle C (paper §3), exact, with a batch form and a feedback.

The vehicle is the Dubins car of eq. 2.1 with speed V and minimum turning radius r (u_max = V/r);
the state (x, y, theta) is relative to the circle centre, ENU, heading from East CCW.  C is the
counter-clockwise circle of radius R = ``circle_radius_m`` (default r, the paper's case); reaching
C means being on it with its tangent heading.  The minimum time is the minimum over the finite
set of extremal shapes of :mod:`companion.guidance.dubins` (PMP with transversality, Lemma 3.13),
each in closed form; it depends on the reduced coordinates (x~, y~) = R(theta)(x, y) only.
``direction="cw"`` is the mirror image (y -> -y, theta -> -theta, u -> -u).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion import validation
from companion.guidance import dubins, time_optimal_scalar

Segment = tuple[float, float]  # (turn_rate_rad_s, duration_s)

# Pieces shorter than this (in units of r) are dropped from a plan: rounding, not manoeuvres.
_MIN_PIECE = 1e-12
# On C to this (units of r, rad) counts as on C: the plan is empty, the command is V/R.
ON_CIRCLE_TOL = 1e-9
# The feedback holds C (V/R) within this of C (units of r, rad): a sampled controller arrives
# with O(dt^2) errors, and just off C the exact minimum time jumps to about a lap (the
# minimum-time function is discontinuous at C, Remark 3.12).
CAPTURE_TOL = 1e-3
# Look-ahead costs within this many control periods of the best are ties (prefer the previous
# command, then the plan's mean rate): smaller than any real loss, larger than rounding.
LOOKAHEAD_TIE = 1e-4
# Look-ahead trial offsets from the nominal command, in units of u_max.
_OFFSETS = (0.0, -0.02, 0.02)


@dataclass(frozen=True)
class Plan:
    """A minimum-time plan: ``time_s``, the ``segments`` (turn rate, duration), their ``kind``."""

    time_s: float
    segments: tuple[Segment, ...]
    kind: str


def _normalised(
    x_m: ArrayLike,
    y_m: ArrayLike,
    theta_rad: ArrayLike,
    radius_m: float,
    speed_m_s: float,
    direction: str,
    circle_radius_m: float | None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], float, float, float]:
    r = validation.positive("radius_m", radius_m)
    v = validation.positive("speed_m_s", speed_m_s)
    big_r = validation.circle_radius(r, circle_radius_m)
    sign = validation.direction_sign(direction)
    x = validation.finite_array("x_m", x_m)
    y = validation.finite_array("y_m", y_m)
    th = validation.finite_array("theta_rad", theta_rad)
    x, y, th = np.broadcast_arrays(x, y, th)
    return (
        np.ravel(x) / r,
        sign * np.ravel(y) / r,
        sign * np.ravel(th),
        big_r / r,
        r / v,
        sign,
    )


def _on_circle(
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    th: NDArray[np.float64],
    rho: float,
    tol: float = ON_CIRCLE_TOL,
) -> NDArray[np.bool_]:
    pos_err = np.abs(np.hypot(x, y) - rho)
    head_err = np.abs(np.angle(np.exp(1j * (th - np.arctan2(x, -y)))))
    return (pos_err <= tol) & (head_err <= tol)


def plan_times(
    x_m: ArrayLike,
    y_m: ArrayLike,
    theta_rad: ArrayLike,
    radius_m: float,
    speed_m_s: float = 1.0,
    direction: str = "ccw",
    circle_radius_m: float | None = None,
) -> NDArray[np.float64]:
    """Minimum times (s) to reach C from each state (batch form of :func:`plan_to_circle`)."""
    x, y, th, rho, t_unit, _ = _normalised(
        x_m, y_m, theta_rad, radius_m, speed_m_s, direction, circle_radius_m
    )
    t = dubins.shortest_lengths(x, y, th, rho)
    t = np.where(_on_circle(x, y, th, rho), 0.0, t)
    return np.reshape(t * t_unit, np.shape(np.broadcast(x_m, y_m, theta_rad)))


def plan_first_turn_rates(
    x_m: ArrayLike,
    y_m: ArrayLike,
    theta_rad: ArrayLike,
    radius_m: float,
    speed_m_s: float = 1.0,
    direction: str = "ccw",
    circle_radius_m: float | None = None,
) -> NDArray[np.float64]:
    """First segment's turn rate (rad/s) of the minimum-time plan from each state; V/R on C."""
    x, y, th, rho, t_unit, sign = _normalised(
        x_m, y_m, theta_rad, radius_m, speed_m_s, direction, circle_radius_m
    )
    c = dubins.candidates(x, y, th, rho)
    best = np.argmin(c.length, axis=0)
    idx = np.arange(x.shape[0])
    pieces = c.piece[best, :, idx]
    signs = c.sign[best, :, idx]
    first = np.argmax(pieces > _MIN_PIECE, axis=1)
    u = signs[idx, first]
    u = np.where(_on_circle(x, y, th, rho), 1.0 / rho, u)
    return np.reshape(sign * u / t_unit, np.shape(np.broadcast(x_m, y_m, theta_rad)))


def _kind(segments: Sequence[Segment]) -> str:
    if not segments:
        return "on-circle"
    return "-".join("singular" if u == 0.0 else "bang" for u, _ in segments)


def candidate_plans(
    x_m: float,
    y_m: float,
    theta_rad: float,
    radius_m: float,
    speed_m_s: float = 1.0,
    direction: str = "ccw",
    circle_radius_m: float | None = None,
) -> list[Plan]:
    """Every extremal candidate plan, shortest first (families without a solution left out):
    ties show the cut loci (K1, K2) where two optimal paths have equal time."""
    x, y, th, rho, t_unit, sign = _normalised(
        x_m, y_m, theta_rad, radius_m, speed_m_s, direction, circle_radius_m
    )
    if x.shape != (1,):
        raise ValueError(f"x_m, y_m, theta_rad must be scalars, got shape {x.shape}")
    if bool(_on_circle(x, y, th, rho)[0]):
        return [Plan(0.0, (), "on-circle")]
    c = dubins.candidates(x, y, th, rho)
    u_max = 1.0 / t_unit
    plans = []
    for f in np.argsort(c.length[:, 0]):
        if not math.isfinite(c.length[f, 0]):
            break
        segs: list[Segment] = []
        for k in range(3):
            piece = float(c.piece[f, k, 0])
            if piece <= _MIN_PIECE:
                continue
            u = sign * float(c.sign[f, k, 0]) * u_max
            if segs and segs[-1][0] == u:
                segs[-1] = (u, segs[-1][1] + piece * t_unit)
            else:
                segs.append((u, piece * t_unit))
        plans.append(Plan(float(c.length[f, 0]) * t_unit, tuple(segs), _kind(segs)))
    return plans


def plan_to_circle(
    x_m: float,
    y_m: float,
    theta_rad: float,
    radius_m: float,
    speed_m_s: float = 1.0,
    direction: str = "ccw",
    circle_radius_m: float | None = None,
) -> Plan:
    """Minimum-time plan from (x, y, theta) to C (paper §3; R > r per the issue's §4).

    ``time_s`` is the exact minimum time, ``segments`` the (turn rate in {-V/r, 0, +V/r},
    duration) pieces that fly it, ``kind`` e.g. "bang-singular-bang" or "on-circle"."""
    x = validation.finite("x_m", x_m)
    y = validation.finite("y_m", y_m)
    th = validation.finite("theta_rad", theta_rad)
    r = validation.positive("radius_m", radius_m)
    v = validation.positive("speed_m_s", speed_m_s)
    rho = validation.circle_radius(r, circle_radius_m) / r
    sign = validation.direction_sign(direction)
    x, y, th = x / r, sign * y / r, sign * th
    pos_err = abs(math.hypot(x, y) - rho)
    head_err = abs(math.remainder(th - math.atan2(x, -y), 2.0 * math.pi))
    if pos_err <= ON_CIRCLE_TOL and head_err <= ON_CIRCLE_TOL:
        return Plan(0.0, (), "on-circle")
    length, pieces = time_optimal_scalar.shortest(x, y, th, rho)
    t_unit = r / v
    segs: list[Segment] = []
    for s_k, piece in pieces:
        if piece <= _MIN_PIECE:
            continue
        u = sign * s_k / t_unit
        if segs and segs[-1][0] == u:
            segs[-1] = (u, segs[-1][1] + piece * t_unit)
        else:
            segs.append((u, piece * t_unit))
    return Plan(length * t_unit, tuple(segs), _kind(segs))


def fly_segments(
    x_m: float,
    y_m: float,
    theta_rad: float,
    segments: Sequence[Segment],
    speed_m_s: float,
    t_s: float | None = None,
) -> tuple[float, float, float]:
    """Exact integration of eq. 2.1 along ``segments`` (arcs and straight pieces), to their end
    or to time ``t_s`` along them; returns (x_m, y_m, theta_rad)."""
    x = validation.finite("x_m", x_m)
    y = validation.finite("y_m", y_m)
    th = validation.finite("theta_rad", theta_rad)
    v = validation.positive("speed_m_s", speed_m_s)
    left = math.inf if t_s is None else validation.finite("t_s", t_s)
    if left < 0.0:
        raise ValueError(f"t_s must be >= 0, got {t_s!r}")
    for i, seg in enumerate(segments):
        w = validation.finite(f"segments[{i}] turn rate", seg[0])
        d = validation.finite(f"segments[{i}] duration", seg[1])
        if d < 0.0:
            raise ValueError(f"segments[{i}] duration must be >= 0, got {d!r}")
        d = min(d, left)
        left -= d
        if w == 0.0:
            x += v * d * math.cos(th)
            y += v * d * math.sin(th)
        else:
            th1 = th + w * d
            x += v / w * (math.sin(th1) - math.sin(th))
            y -= v / w * (math.cos(th1) - math.cos(th))
            th = th1
        if left <= 0.0:
            break
    return x, y, math.atan2(math.sin(th), math.cos(th))


def _fly_batch(
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    th: NDArray[np.float64],
    u: NDArray[np.float64],
    t: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Exact eq. 2.1 flow for time t at constant normalised turn rate u (speed 1)."""
    th1 = th + u * t
    with np.errstate(invalid="ignore", divide="ignore"):
        arc_x = np.where(u != 0.0, (np.sin(th1) - np.sin(th)) / u, t * np.cos(th))
        arc_y = np.where(u != 0.0, -(np.cos(th1) - np.cos(th)) / u, t * np.sin(th))
    return x + arc_x, y + arc_y, th1


def feedback_turn_rates(
    x_m: ArrayLike,
    y_m: ArrayLike,
    theta_rad: ArrayLike,
    radius_m: float,
    speed_m_s: float = 1.0,
    direction: str = "ccw",
    circle_radius_m: float | None = None,
    previous_turn_rate_rad_s: ArrayLike | None = None,
    control_period_s: float = 0.02,
    correction_horizon_s: float = 0.0,
) -> NDArray[np.float64]:
    """Batch closed-loop feedback (§3 synthesis used as a feedback, robust per Remark 3.12).

    The command is held for one control period dt.  Its nominal value is the plan's mean turn
    rate over the next dt: the first segment's turn rate while that segment lasts a full period,
    and at a switch the rate whose arc ends the period with the plan's heading, so a switch is
    flown to O(dt^2) instead of being rounded to a tick (rounding leaves heading errors of up to
    u_max dt / 2 that drift the vehicle off the singular arc and off gamma^-, where the minimum
    time jumps, Remark 3.12).  A leading correction shorter than dt / 100 is not flown.  The
    nominal value is then checked by one-step look-ahead: the cost dt + T(flow_u(dt)) of u in
    {nominal, nominal +- 0.02 u_max, -u_max, 0, +u_max}; the cheapest is flown, ties
    within ``LOOKAHEAD_TIE`` dt going to the previous command (hysteresis: on the cut locus K1
    and other ties the nominal value can flip with rounding from one period to the next), then
    to the nominal value.  This keeps the vehicle on the good side of the jumps of T.  After
    arrival within the period the rate is C's, V/R; within ``CAPTURE_TOL`` of C: V/R.

    ``correction_horizon_s`` H > dt (beyond the paper; the daemon's rates style: 2 x
    ``vehicle.turn_lag_s``): a plan whose first piece is a turn shorter than H, with C farther
    than V H, is flown as the plan's mean rate over H, without the look-ahead. A real roll loop
    cannot fly a bang shorter than its own response: on ArduPlane SITL the capture's straight
    leg was flown as full left and right bank alternating every 0.5-0.9 s (docs/design.md,
    "Corrections shorter than the roll's response")."""
    x, y, th, rho, t_unit, sign = _normalised(
        x_m, y_m, theta_rad, radius_m, speed_m_s, direction, circle_radius_m
    )
    dt = validation.positive("control_period_s", control_period_s) / t_unit
    horizon = _horizon(correction_horizon_s, t_unit)
    n = x.shape[0]
    shape = np.shape(np.broadcast(x_m, y_m, theta_rad))
    if previous_turn_rate_rad_s is None:
        prev = np.full(n, np.nan)
    else:
        prev = np.ravel(
            np.broadcast_to(
                validation.finite_array("previous_turn_rate_rad_s", previous_turn_rate_rad_s), shape
            )
        ) * (sign * t_unit)
    c = dubins.candidates(x, y, th, rho)
    best = np.argmin(c.length, axis=0)
    idx = np.arange(n)
    pieces = c.piece[best, :, idx]
    signs = c.sign[best, :, idx].copy()
    tiny = pieces[:, 0] < 0.01 * dt
    signs[:, 0] = np.where(tiny, signs[:, 1], signs[:, 0])
    starts = np.concatenate([np.zeros((n, 1)), np.cumsum(pieces, axis=1)], axis=1)
    overlap = _overlaps(starts, dt)
    after = np.maximum(dt - starts[:, 3], 0.0)
    mean = (np.sum(signs * overlap, axis=1) + after / rho) / dt
    # look-ahead set: the mean rate, small offsets of it, the three bangs
    offsets = np.array(_OFFSETS)
    trial = np.column_stack(
        [np.clip(mean[:, None] + offsets[None, :], -1.0, 1.0), np.tile([1.0, 0.0, -1.0], (n, 1))]
    )
    m = trial.shape[1]
    xs, ys, ts = (np.repeat(v, m) for v in (x, y, th))
    x1, y1, t1 = _fly_batch(xs, ys, ts, trial.ravel(), dt)
    cost = dubins.shortest_lengths(x1, y1, t1, rho).reshape(n, m) + dt
    cost = np.where(_on_circle(x1, y1, t1, rho, CAPTURE_TOL).reshape(n, m), dt, cost)
    best_cost = np.min(cost, axis=1)
    near = cost <= best_cost[:, None] + LOOKAHEAD_TIE * dt
    is_prev = np.isclose(trial, prev[:, None], rtol=0.0, atol=1e-12)
    is_mean = np.arange(m)[None, :] == 0
    pick = np.argmin(
        np.where(near, 0.0, 4.0) + np.where(is_prev, 0.0, 2.0) + np.where(is_mean, 0.0, 1.0), axis=1
    )
    u = trial[idx, pick]
    if horizon > dt:
        spread = np.clip(np.sum(signs * _overlaps(starts, horizon), axis=1) / horizon, -1.0, 1.0)
        far = np.abs(np.hypot(x, y) - rho) > horizon + 2.0 * CAPTURE_TOL
        # a sliver flown as the next piece: the turn is the two together
        first = np.where(tiny, pieces[:, 0] + pieces[:, 1], pieces[:, 0])
        short_turn = (signs[:, 0] != 0.0) & (first < horizon)
        u = np.where(far & short_turn, spread, u)
    u = np.where(_on_circle(x, y, th, rho, CAPTURE_TOL), 1.0 / rho, u)
    return np.reshape(sign * u / t_unit, shape)


def _overlaps(starts: NDArray[np.float64], window: float) -> NDArray[np.float64]:
    """How long each piece (its start and end in ``starts``, per row) lies in [0, window]."""
    return np.clip(
        np.minimum(starts[:, 1:], window) - np.minimum(starts[:, :-1], window), 0.0, None
    )


def _horizon(correction_horizon_s: float, t_unit: float) -> float:
    """``correction_horizon_s`` checked (>= 0, finite), in units of r / V."""
    h = validation.finite("correction_horizon_s", correction_horizon_s)
    if h < 0.0:
        raise ValueError(f"correction_horizon_s must be >= 0, got {correction_horizon_s!r}")
    return h / t_unit


def feedback_turn_rate(
    x_m: float,
    y_m: float,
    theta_rad: float,
    radius_m: float,
    speed_m_s: float = 1.0,
    direction: str = "ccw",
    circle_radius_m: float | None = None,
    previous_turn_rate_rad_s: float | None = None,
    control_period_s: float = 0.02,
    correction_horizon_s: float = 0.0,
) -> float:
    """Turn rate (rad/s) to hold for the next control period; see :func:`feedback_turn_rates`.
    Pure: its only memory is ``previous_turn_rate_rad_s``, the last command."""
    x = validation.finite("x_m", x_m)
    y = validation.finite("y_m", y_m)
    th = validation.finite("theta_rad", theta_rad)
    r = validation.positive("radius_m", radius_m)
    v = validation.positive("speed_m_s", speed_m_s)
    rho = validation.circle_radius(r, circle_radius_m) / r
    sign = validation.direction_sign(direction)
    t_unit = r / v
    dt = validation.positive("control_period_s", control_period_s) / t_unit
    horizon = _horizon(correction_horizon_s, t_unit)
    prev = (
        math.nan
        if previous_turn_rate_rad_s is None
        else validation.finite("previous_turn_rate_rad_s", previous_turn_rate_rad_s) * sign * t_unit
    )
    u = _feedback_scalar(x / r, sign * y / r, sign * th, rho, dt, prev, horizon)
    return sign * u / t_unit


def _flow(x: float, y: float, th: float, u: float, t: float) -> tuple[float, float, float]:
    if u == 0.0:
        return x + t * math.cos(th), y + t * math.sin(th), th
    th1 = th + u * t
    return x + (math.sin(th1) - math.sin(th)) / u, y - (math.cos(th1) - math.cos(th)) / u, th1


def _near(x: float, y: float, th: float, rho: float, tol: float) -> bool:
    pos_err = abs(math.hypot(x, y) - rho)
    return pos_err <= tol and abs(math.remainder(th - math.atan2(x, -y), 2.0 * math.pi)) <= tol


def _feedback_scalar(
    x: float, y: float, th: float, rho: float, dt: float, prev: float, horizon: float = 0.0
) -> float:
    """:func:`feedback_turn_rates` for one state, normalised units, on the scalar fast path."""
    if _near(x, y, th, rho, CAPTURE_TOL):
        return 1.0 / rho
    t_x, pieces = time_optimal_scalar.shortest(x, y, th, rho)
    padded = list(pieces) + [(0.0, 0.0)] * (3 - len(pieces))
    first = padded[0][1]
    if first < 0.01 * dt:
        padded[0] = (padded[1][0], first)
        first += padded[1][1]  # a sliver flown as the next piece: the turn is the two together
    if (
        horizon > dt
        and padded[0][0] != 0.0
        and first < horizon
        and abs(math.hypot(x, y) - rho) > horizon + 2.0 * CAPTURE_TOL
    ):
        # C is farther than the horizon: no arrival in it
        return min(max(_mean_over(padded, horizon), -1.0), 1.0)
    mean = _mean_over(padded, dt, rho)
    trial = [min(max(mean + o, -1.0), 1.0) for o in _OFFSETS] + [1.0, 0.0, -1.0]
    fast = _lookahead_fast(x, y, th, rho, dt, prev, trial, t_x)
    return fast if fast is not None else _lookahead(x, y, th, rho, dt, prev, trial)


def _mean_over(padded: list[Segment], window: float, rho: float = math.inf) -> float:
    """The plan's mean turn rate over its first ``window`` (then C's, 1 / rho, if it ends)."""
    start, total = 0.0, 0.0
    for s_k, piece in padded:
        total += s_k * max(min(start + piece, window) - min(start, window), 0.0)
        start += piece
    return (total + max(window - start, 0.0) / rho) / window


def _lookahead_fast(
    x: float,
    y: float,
    th: float,
    rho: float,
    dt: float,
    prev: float,
    trial: list[float],
    t_x: float,
) -> float | None:
    """:func:`_lookahead`'s pick from one or two solves, or None where that is not certain.

    No trial costs less than T(x), the minimum time (holding any rate for dt, then flying
    optimally, is one way to C), so a trial 0 (the plan's mean rate) that costs T(x) within the
    tie is within the tie of the best, whatever the others cost. It does when the plan's first
    piece lasts the period (it then lands on the optimal path; Bellman) or is a sliver. It is
    then the pick unless a trial equal to the previous command is within the tie too (those
    rank first). Only far enough from C that no trial lands within CAPTURE_TOL of it (there a
    cost is clipped to dt and can be below T(x)). Saves 5 of the 7 solves of a step on the
    approach; tests/guidance check it picks what :func:`_lookahead` picks.
    """
    if abs(math.hypot(x, y) - rho) <= dt + 2.0 * CAPTURE_TOL:
        return None
    tie = LOOKAHEAD_TIE * dt
    slack = 1e-9 * max(1.0, t_x)  # rounding in the solves, far below the tie
    floor = t_x - slack  # no cost is below this
    cost0 = dt + time_optimal_scalar.shortest(*_flow(x, y, th, trial[0], dt), rho)[0]
    if cost0 > floor + tie:
        return None
    if abs(trial[0] - prev) <= 1e-12:
        return trial[0]
    for u in trial[1:]:
        if abs(u - prev) <= 1e-12:
            cost = dt + time_optimal_scalar.shortest(*_flow(x, y, th, u, dt), rho)[0]
            if cost <= floor + tie:
                return u  # within the tie of any best: ranks 1, before trial 0
            if cost <= cost0 + tie:
                return None  # within the tie of some best, maybe not of the true one
    return trial[0]


def _lookahead(
    x: float, y: float, th: float, rho: float, dt: float, prev: float, trial: list[float]
) -> float:
    """The one-period look-ahead: each trial held for dt, then the minimum time from there;
    ties go to the previous command, then to the plan's mean rate (trial 0)."""
    costs = []
    for u in trial:
        x1, y1, t1 = _flow(x, y, th, u, dt)
        if _near(x1, y1, t1, rho, CAPTURE_TOL):
            costs.append(dt)
        else:
            costs.append(dt + time_optimal_scalar.shortest(x1, y1, t1, rho)[0])
    best = min(costs)
    ranked = [
        (0 if cst <= best + LOOKAHEAD_TIE * dt else 4)
        + (0 if abs(u - prev) <= 1e-12 else 2)
        + (0 if i == 0 else 1)
        for i, (u, cst) in enumerate(zip(trial, costs, strict=True))
    ]
    return trial[ranked.index(min(ranked))]
