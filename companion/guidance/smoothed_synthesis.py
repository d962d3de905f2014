"""A smooth turn-rate law near the minimum time: the synthesis of §3 with a boundary layer.

Beyond the paper (issue 12 §2). In units of r_min and r_min / V (V = 1, |u| <= 1) the minimum
time T(x, y, theta) to C (§3, :mod:`companion.guidance.time_optimal`) solves the
Hamilton-Jacobi-Bellman equation of eq. 2.1 wherever it is differentiable:

    min over |u| <= 1 of  T_x cos(theta) + T_y sin(theta) + T_theta u  =  -1,
    i.e.  T_x cos(theta) + T_y sin(theta) = -1 + |T_theta|,

whose minimiser u = -sign(T_theta) is the bang-bang synthesis. This law replaces the sign by a
saturated ramp of width ``delta`` (a boundary layer on the switching function T_theta):

    u = -sat(T_theta / delta).

Along it dT/dt = -1 + |T_theta| (1 - min(1, |T_theta| / delta)) <= -(1 - delta / 4): T is a
Lyapunov function that falls at least at 1 - delta/4 of real time, so C is reached within
T(x0) / (1 - delta/4) (1.14 T for the default delta = 0.5), the command is continuous wherever
T_theta is (it crosses zero through the layer instead of jumping at the switching curves), and
|u| <= 1 by construction. The bound holds where T is differentiable: T_theta jumps on the
dispersal sets (two optimal plans, turning either way), which the flow leaves on both sides (no
sliding, no chattering), and T itself jumps on a few curves (Remark 3.12), which a sampled
approach may cross, costing the jump. Near C at R close to r_min nearly every approach crosses
one just before arrival (T up by 1-3.4 r_min / V at R <= 1.02 r_min; 0.4 at 1.3 r_min), so the
daemon flies it on R >= 1.1 r_min (``config.SMOOTH_MIN_RADIUS_FRACTION``). On C itself the
minimum time is 0 and discontinuous: C is held by the circle hold the daemon uses for the time-
optimal law (``tracking``), a smooth vector-field law. The slew limit is outside the bound
(while it slews the command may be on the wrong side of the layer); its cost is measured, not
proven.
"""

from __future__ import annotations

import math

from companion import validation
from companion.guidance import time_optimal, time_optimal_scalar

DELTA_DEFAULT = 0.5  # boundary-layer width, units of r_min / V per rad
# Central-difference step for T_theta (rad): small against the layer, large against rounding.
H_RAD = 1e-5


def _time_nd(x: float, y: float, theta: float, rho: float) -> float:
    """Minimum time to C in units of r_min / V (0 on C)."""
    pos_err = abs(math.hypot(x, y) - rho)
    head_err = abs(math.remainder(theta - math.atan2(x, -y), 2.0 * math.pi))
    if pos_err <= time_optimal.ON_CIRCLE_TOL and head_err <= time_optimal.ON_CIRCLE_TOL:
        return 0.0
    return time_optimal_scalar.shortest(x, y, theta, rho)[0]


def time_gradient_nd(x: float, y: float, theta: float, rho: float) -> float:
    """T_theta (units of r_min / V per rad) at a nondimensional, counter-clockwise state."""
    return (_time_nd(x, y, theta + H_RAD, rho) - _time_nd(x, y, theta - H_RAD, rho)) / (2.0 * H_RAD)


def turn_rate(
    x_m: float,
    y_m: float,
    theta_rad: float,
    radius_m: float,
    speed_m_s: float,
    direction: str = "ccw",
    circle_radius_m: float | None = None,
    delta: float = DELTA_DEFAULT,
    *,
    previous_turn_rate_rad_s: float | None = None,
    control_period_s: float = 0.0,
    slew_s: float = 0.0,
) -> float:
    """Turn rate (rad/s, > 0 left) of u = -sat(T_theta / delta) at (x, y, theta) from C's centre.

    ``radius_m`` is r_min, ``circle_radius_m`` C's radius (default r_min); ``direction`` "cw"
    is the mirror image, as in :func:`companion.guidance.time_optimal.plan_to_circle`. With a
    previous command and ``slew_s`` > 0 the command moves at most u_max per ``slew_s`` from it:
    T_theta jumps where the straight piece meets the last turn (its curvature in theta grows
    as the straight shortens), and the slew turns that step into a ramp."""
    x = validation.finite("x_m", x_m)
    y = validation.finite("y_m", y_m)
    th = validation.finite("theta_rad", theta_rad)
    r = validation.positive("radius_m", radius_m)
    v = validation.positive("speed_m_s", speed_m_s)
    d = validation.positive("delta", delta)
    rho = validation.circle_radius(r, circle_radius_m) / r
    sign = validation.direction_sign(direction)
    s = time_gradient_nd(x / r, sign * y / r, sign * th, rho)
    u = sign * (v / r) * -max(-1.0, min(1.0, s / d))
    slew = validation.finite("slew_s", slew_s)
    if slew < 0.0:
        raise ValueError(f"slew_s must be >= 0 (0: no slew limit), got {slew_s!r}")
    if previous_turn_rate_rad_s is None or slew == 0.0:
        return u
    prev = validation.finite("previous_turn_rate_rad_s", previous_turn_rate_rad_s)
    step = (v / r) * validation.positive("control_period_s", control_period_s) / slew
    return max(prev - step, min(prev + step, u))


def descent_rate_bound(delta: float) -> float:
    """The least rate at which T falls along the law: 1 - delta/4 (no bound from delta = 4)."""
    d = validation.positive("delta", delta)
    return max(1.0 - d / 4.0, 0.0)
