"""Paper §4.2 STEP 1 for the Lyapunov laws: t*, the time the closed loop needs to reach C's band.

The law (eq. 2.4, or eq. 2.9-2.11 in 3D) is flown forward from the given state with its control
held over each step and the step integrated exactly (a circular arc in 2D; the exponential map and
the left Jacobian of SO(3) in 3D), in nondimensional scalar arithmetic, until the vehicle is within
``eps_m`` of the circle: | |(x, y)| - R | < eps (3D: and |altitude| < eps). The crossing inside the
last step is interpolated linearly. Returns math.inf if it does not happen within ``horizon_s``;
0.0 if the start is already inside the band.

Steps are ``dt_s`` where the control varies. Where eq. 2.4's k-bar is exactly constant
(x_bar <= -eps, or x_bar >= 0 on the minimum-radius circle) a 2D step runs to the bound at which
x_bar could first leave that region (|x_bar'| <= 1 + |u| |X|), which is exact; elsewhere a step
doubles, up to H_CAP, while the held control changes by less than DU_TOL / 4 per step. No step is
longer than the distance to the band (speed 1: the band cannot be reached sooner).
"""

from __future__ import annotations

import math

from numpy.typing import ArrayLike

from companion.geometry.so3 import rodrigues_coefficients
from companion.guidance.lyapunov2d import kbar_nd, law_2d
from companion.guidance.lyapunov3d import _checked_state, law_3d, rates_nd
from companion.validation import finite, positive

# Step control (nondimensional): where the control varies, a step may grow past dt_s only while
# the held control changes by less than DU_TOL (fraction of the yaw bound) per step, up to H_CAP
# (a tenth of the time to turn one radian at full rate), and never beyond the band's distance.
DU_TOL = 0.01
H_CAP = 0.1


def _sinc(x: float) -> float:
    if abs(x) < 1e-4:
        return 1.0 - x * x / 6.0
    return math.sin(x) / x


def _adapt(h: float, du: float, h_min: float, gap: float) -> float:
    """Next step: double while the held control changes by < DU_TOL / 4 per step, halve above."""
    if du < 0.25 * DU_TOL:
        h = min(2.0 * h, H_CAP)
    elif du > DU_TOL:
        h = 0.5 * h
    return max(h_min, min(h, gap))


def _entry_time(t_prev: float, h: float, e_prev: float, e_now: float, eps: float) -> float:
    """Linear interpolation of the time the band error e crosses eps within the last step."""
    frac = (e_prev - eps) / (e_prev - e_now) if e_prev > e_now else 1.0
    return t_prev + h * min(max(frac, 0.0), 1.0)


def time_to_band_2d(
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
    dt_s: float = 0.1,
    horizon_s: float = 600.0,
) -> float:
    """Seconds until the 2D closed loop of eq. 2.4 is within ``eps_m`` of the circle, or inf."""
    law = law_2d(
        radius_m=radius_m,
        speed_m_s=speed_m_s,
        a_rad_s=a_rad_s,
        eps_m=eps_m,
        direction=direction,
        circle_radius_m=circle_radius_m,
    )
    ts = law.time_scale_s
    h_min = positive("dt_s", dt_s) / ts
    t_end = positive("horizon_s", horizon_s) / ts
    s = law.sign
    x = finite("x_m", x_m) / law.radius_m
    y = s * finite("y_m", y_m) / law.radius_m
    th = s * finite("theta_rad", theta_rad)
    a, eps, uc, rc = law.a_nd, law.eps_nd, law.u_circle_nd, law.circle_nd

    rho = math.hypot(x, y)
    e = abs(rho - rc)
    if e < eps:
        return 0.0
    # k-bar is exactly constant for x_bar <= -eps (u = a) and x_bar >= x_hi (u = u_max)
    x_hi = 0.0 if uc >= 1.0 else eps
    c, sn = math.cos(th), math.sin(th)
    h = h_min
    u_prev = math.nan
    t = 0.0
    while t < t_end:
        xb = c * x + sn * y
        u = kbar_nd(xb, a, eps, uc)
        gap = e - eps  # |d rho / dt| <= 1: the band is at least this far in time
        dist = -eps - xb if xb <= -eps else (xb - x_hi if xb >= x_hi else 0.0)
        if dist > 0.0:
            # exact arcs: stay inside the constant region, |x_bar'| = |u y~ + 1| <= 1 + |u| rho
            h = max(h_min, min(dist / (1.0 + abs(u) * (rho + dist)), gap))
        else:
            h = _adapt(h, abs(u - u_prev), h_min, gap)
        h = min(h, t_end - t)  # the last step ends exactly at the horizon
        u_prev = u
        d = u * h
        mid = th + 0.5 * d
        f = h * _sinc(0.5 * d)
        x += f * math.cos(mid)
        y += f * math.sin(mid)
        th += d
        c, sn = math.cos(th), math.sin(th)
        rho = math.hypot(x, y)
        e_now = abs(rho - rc)
        if e_now < eps:
            return _entry_time(t, h, e, e_now, eps) * ts
        e = e_now
        t += h
    return math.inf


def time_to_band_3d(
    pos_m: ArrayLike,
    R: ArrayLike,
    *,
    radius_m: float,
    speed_m_s: float,
    rate_limits_rad_s: ArrayLike,
    sigma: float,
    eps_m: float,
    a_rad_s: float,
    circle_radius_m: float | None = None,
    dt_s: float = 0.1,
    horizon_s: float = 600.0,
) -> float:
    """Seconds until the 3D closed loop of eq. 2.9-2.11 is within ``eps_m`` of C1's band, or inf.

    Band: horizontal distance within eps of R_c and altitude within eps of the circle's.
    """
    law = law_3d(
        radius_m=radius_m,
        speed_m_s=speed_m_s,
        rate_limits_rad_s=rate_limits_rad_s,
        sigma=sigma,
        eps_m=eps_m,
        a_rad_s=a_rad_s,
        circle_radius_m=circle_radius_m,
    )
    p, m = _checked_state(pos_m, R)
    ts = law.time_scale_s
    h_min = positive("dt_s", dt_s) / ts
    t_end = positive("horizon_s", horizon_s) / ts
    eps, rc = law.eps_nd, law.circle_nd
    x1, x2, x3 = (float(v) / law.radius_m for v in p)
    r11, r12, r13 = (float(v) for v in m[0])
    r21, r22, r23 = (float(v) for v in m[1])
    r31, r32, r33 = (float(v) for v in m[2])

    e = max(abs(math.hypot(x1, x2) - rc), abs(x3))
    if e < eps:
        return 0.0
    h = h_min
    p1 = p2 = p3 = math.nan
    t = 0.0
    while t < t_end:
        xb1 = r11 * x1 + r21 * x2 + r31 * x3
        xb3 = r13 * x1 + r23 * x2 + r33 * x3
        k1, k2, k3 = rates_nd(law, xb1, xb3, r31, r32)
        du = max(abs(k1 - p1), abs(k2 - p2), abs(k3 - p3))
        h = min(_adapt(h, du, h_min, e - eps), t_end - t)  # last step ends at the horizon
        p1, p2, p3 = k1, k2, k3
        w1, w2, w3 = k1 * h, k2 * h, k3 * h
        t2 = w1 * w1 + w2 * w2 + w3 * w3
        ca, cb, cc = rodrigues_coefficients(math.sqrt(t2))
        # body-frame displacement h Jl(w) e1 = h (e1 + cb w x e1 + cc w x (w x e1))
        d1 = h * (1.0 + cc * (w1 * w1 - t2))
        d2 = h * (cb * w3 + cc * w1 * w2)
        d3 = h * (-cb * w2 + cc * w1 * w3)
        x1 += r11 * d1 + r12 * d2 + r13 * d3
        x2 += r21 * d1 + r22 * d2 + r23 * d3
        x3 += r31 * d1 + r32 * d2 + r33 * d3
        # E = exp(hat w) = I + ca hat(w) + cb (w w^T - t2 I); R <- R E
        e11 = 1.0 + cb * (w1 * w1 - t2)
        e22 = 1.0 + cb * (w2 * w2 - t2)
        e33 = 1.0 + cb * (w3 * w3 - t2)
        e12 = -ca * w3 + cb * w1 * w2
        e21 = ca * w3 + cb * w1 * w2
        e13 = ca * w2 + cb * w1 * w3
        e31 = -ca * w2 + cb * w1 * w3
        e23 = -ca * w1 + cb * w2 * w3
        e32 = ca * w1 + cb * w2 * w3
        r11, r12, r13 = (
            r11 * e11 + r12 * e21 + r13 * e31,
            r11 * e12 + r12 * e22 + r13 * e32,
            r11 * e13 + r12 * e23 + r13 * e33,
        )
        r21, r22, r23 = (
            r21 * e11 + r22 * e21 + r23 * e31,
            r21 * e12 + r22 * e22 + r23 * e32,
            r21 * e13 + r22 * e23 + r23 * e33,
        )
        r31, r32, r33 = (
            r31 * e11 + r32 * e21 + r33 * e31,
            r31 * e12 + r32 * e22 + r33 * e32,
            r31 * e13 + r32 * e23 + r33 * e33,
        )
        e_now = max(abs(math.hypot(x1, x2) - rc), abs(x3))
        if e_now < eps:
            return _entry_time(t, h, e, e_now, eps) * ts
        e = e_now
        t += h
    return math.inf
