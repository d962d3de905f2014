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
from companion.guidance import dubins

Segment = tuple[float, float]  # (turn_rate_rad_s, duration_s)

# Pieces shorter than this (in units of r) are dropped from a plan: rounding, not manoeuvres.
_MIN_PIECE = 1e-12
# On C to this (units of r, rad) counts as on C: the plan is empty, the command is V/R.
ON_CIRCLE_TOL = 1e-9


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
    x: NDArray[np.float64], y: NDArray[np.float64], th: NDArray[np.float64], rho: float
) -> NDArray[np.bool_]:
    pos_err = np.abs(np.hypot(x, y) - rho)
    head_err = np.abs(np.angle(np.exp(1j * (th - np.arctan2(x, -y)))))
    return (pos_err <= ON_CIRCLE_TOL) & (head_err <= ON_CIRCLE_TOL)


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
    c = dubins.candidates(x, y, th, rho)
    t = np.min(c.length, axis=0)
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


def _plans(
    x_m: float,
    y_m: float,
    theta_rad: float,
    radius_m: float,
    speed_m_s: float,
    direction: str,
    circle_radius_m: float | None,
) -> list[Plan]:
    """Every candidate plan, shortest first (candidates without a solution left out)."""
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
    """Minimum-time plan from (x, y, theta) to C (paper §3; R > r per the issue's §4)."""
    return _plans(x_m, y_m, theta_rad, radius_m, speed_m_s, direction, circle_radius_m)[0]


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
