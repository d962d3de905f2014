"""Paper §2.1: the smooth Lyapunov-LaSalle turn-rate law for the Dubins model (eq. 2.1-2.4).

Written once in nondimensional units (docs/design.md "Scaling": lengths / r_min, times
x V / r_min, so speed 1 and u_max = 1) and scaled back to SI. In reduced coordinates
(eq. before 2.3) x_bar = cos(theta) x + sin(theta) y and y_bar = -sin(theta) x + cos(theta) y + R,
where R is the circle's radius; the Lyapunov function V = x_bar^2 + y_bar^2 has
V' = 2 x_bar (1 - R u).

Paper's case R = r_min (eq. 2.4 with the paper's example k-bar, applied in nondimensional units):
u = a for x_bar <= -eps, u = u_max for x_bar >= 0, and in between the C-infinity transition
u = a + (u_max - a) / (1 + exp(1 / (x_bar + eps) + 1 / x_bar)).

Wider circle R > r_min (beyond the paper, issue 2 part 4): V' <= 0 needs u <= V/R for x_bar < 0
and u >= V/R for x_bar > 0, so the same transition climbs from a to V/R on (-eps, 0), and a mirror
transition climbs on from V/R to u_max on (0, eps). On the circle u = V/R; V' < 0 off x_bar = 0
then, so LaSalle's set E shrinks to the line x_bar = 0, whose only invariant point is the origin.

``a_rad_s`` is the paper's a: the turn rate (rad/s, SI) flown far on the inside, x_bar <= -eps;
it must satisfy -V/r_min <= a < V/R. ``eps_m`` is the paper's epsilon, a length (m).
The clockwise circle is the mirror image: y -> -y, theta -> -theta, u -> -u.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.validation import circle_radius, direction_sign, finite, positive


def _smooth_step(t: float, eps: float) -> float:
    """The paper's k-bar transition on (-eps, 0): 0 at -eps, 1 at 0, all derivatives 0 at both.

    Evaluated as a logistic of z = 1/(t + eps) + 1/t without overflow: exp only ever sees -|z|.
    """
    if t >= 0.0:
        return 1.0
    if t <= -eps:
        return 0.0
    z = 1.0 / (t + eps) + 1.0 / t  # t + eps > 0 and t < 0 here, so no division by zero
    if z != z:  # inf - inf, only for an eps near the smallest float
        return 0.5
    if z > 0.0:
        e = math.exp(-z)
        return e / (1.0 + e)
    return 1.0 / (1.0 + math.exp(z))


def kbar_nd(x_bar: float, a: float, eps: float, u_circle: float) -> float:
    """Eq. 2.4's k-bar in nondimensional units (u_max = 1): turn rate as a function of x_bar.

    ``u_circle`` = r_min / R is the turn rate on the circle (1 in the paper's case).
    """
    if x_bar < 0.0:
        return a + (u_circle - a) * _smooth_step(x_bar, eps)
    if u_circle >= 1.0:
        return 1.0
    return u_circle + (1.0 - u_circle) * _smooth_step(x_bar - eps, eps)


@dataclass(frozen=True)
class Law2D:
    """Validated parameters of the 2D law, nondimensional except ``radius_m`` and ``speed_m_s``."""

    radius_m: float
    speed_m_s: float
    sign: float  # +1 ccw (the paper's C), -1 cw
    circle_nd: float  # R / r_min
    a_nd: float  # a r_min / V
    eps_nd: float  # eps / r_min

    @property
    def u_circle_nd(self) -> float:
        return 1.0 / self.circle_nd

    @property
    def time_scale_s(self) -> float:
        """r_min / V: one nondimensional time unit, in seconds."""
        return self.radius_m / self.speed_m_s


def law_2d(
    *,
    radius_m: float,
    speed_m_s: float,
    a_rad_s: float,
    eps_m: float,
    direction: str = "ccw",
    circle_radius_m: float | None = None,
) -> Law2D:
    """Check the parameters of eq. 2.4 and scale them to nondimensional units."""
    r = positive("radius_m", radius_m)
    v = positive("speed_m_s", speed_m_s)
    big_r = circle_radius(r, circle_radius_m)
    sign = direction_sign(direction)
    a = finite("a_rad_s", a_rad_s)
    eps = positive("eps_m", eps_m)
    u_max = v / r
    u_circle = v / big_r
    if not -u_max <= a < u_circle:
        raise ValueError(
            f"a_rad_s must satisfy -speed/radius ({-u_max!r}) <= a_rad_s < speed/circle radius "
            f"({u_circle!r}), got {a_rad_s!r}"
        )
    return Law2D(r, v, sign, big_r / r, a / u_max, eps / r)


def reduced_x_bar_nd(law: Law2D, x_m: float, y_m: float, theta_rad: float) -> float:
    """x_bar / r_min of the reduced coordinates, mirrored for a clockwise circle."""
    s = law.sign
    th = s * theta_rad
    return (math.cos(th) * x_m + math.sin(th) * s * y_m) / law.radius_m


def turn_rate(
    x_m: float,
    y_m: float,
    theta_rad: float,
    *,
    radius_m: float,
    speed_m_s: float,
    a_rad_s: float,
    eps_m: float,
    direction: str = "ccw",
    circle_radius_m: float | None = None,
) -> float:
    """Turn rate (rad/s, positive left) of eq. 2.4 at ENU position (x_m, y_m) from the centre.

    ``theta_rad`` is the heading from East, counter-clockwise; ``radius_m`` the minimum turning
    radius r_min; the result lies in [-V/r_min, V/r_min] and is V/R on the circle.
    """
    law = law_2d(
        radius_m=radius_m,
        speed_m_s=speed_m_s,
        a_rad_s=a_rad_s,
        eps_m=eps_m,
        direction=direction,
        circle_radius_m=circle_radius_m,
    )
    x = finite("x_m", x_m)
    y = finite("y_m", y_m)
    th = finite("theta_rad", theta_rad)
    xb = reduced_x_bar_nd(law, x, y, th)
    return law.sign * kbar_nd(xb, law.a_nd, law.eps_nd, law.u_circle_nd) / law.time_scale_s


def lyapunov_2d(
    x_m: float, y_m: float, theta_rad: float, *, circle_radius_m: float, direction: str = "ccw"
) -> float:
    """V = x_bar^2 + y_bar^2 (m^2) of §2.1, Lemma 2.4: zero exactly on the circle C."""
    s = direction_sign(direction)
    big_r = positive("circle_radius_m", circle_radius_m)
    th = s * finite("theta_rad", theta_rad)
    x = finite("x_m", x_m)
    y = s * finite("y_m", y_m)
    xb = math.cos(th) * x + math.sin(th) * y
    yb = -math.sin(th) * x + math.cos(th) * y + big_r
    return xb * xb + yb * yb
