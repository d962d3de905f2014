"""Paper §4.2 STEP 1 for the Lyapunov laws: t*, the time the closed loop needs to reach C's band.

The law (eq. 2.4, or eq. 2.9-2.11 in 3D) is flown forward from the given state, in nondimensional
scalar arithmetic, until the vehicle is within ``eps_m`` of the circle: | |(x, y)| - R | < eps
(3D: and |altitude| < eps). The crossing inside the last step is interpolated (2D linearly, 3D on
cubic Hermites). Returns math.inf if it does not happen within ``horizon_s``; 0.0 if the start is
already inside the band.

2D: the control is held over each step and the step is an exact circular arc. Steps are ``dt_s``
where the control varies. Where eq. 2.4's k-bar is exactly constant (x_bar <= -eps, or x_bar >= 0
on the minimum-radius circle) a step runs to the bound at which x_bar could first leave that
region (|x_bar'| <= 1 + |u| |X|), which is exact; elsewhere a step doubles, up to H_CAP, while the
held control changes by less than DU_TOL / 4 per step. No step is longer than the distance to the
band (speed 1: the band cannot be reached sooner).

3D: eq. 2.5 in the body frame, x_bar' = e1 + x_bar x u and g' = g x u with g = R^T e3, which is
all eq. 2.9-2.11 and the band depend on (C1 is symmetric about the vertical). The closed loop is
stiff: each control feeds back on itself with rates down to -12 per time unit (roll and pitch
through tanh, yaw through k-bar's transition while x_bar1 slides on it), so explicit steps, Lie
group (RKMK) or not, are held to ~0.2 time units by stability, not accuracy. Each step holds the
mean over the step of each channel's linearised closed loop, k_i(t) = k_i + d_i (e^(j_i t) - 1) /
j_i + drift (an exponential integrator: phi2 and phi3 of h j_i; d_i = dk_i/dt, j_i its part
through u_i, the drift measured over the previous step, yaw's extrapolated to this one), and
flies it exactly: SO(3)'s exponential map and left Jacobian, with the second-order Magnus term
h^3 / 12 [A, A'] of the twist (u, e1). That is second order also where a channel is stiff, and g
stays a unit vector. The local error (the held mean's error, from k at the step's end, in rad)
is held below ``tol_rad`` by a PI step-size controller, and may shrink a step to STEP_FLOOR dt_s
where k-bar switches within a step far out.
Band guard: each step is the exact flow of a constant twist, whose derivatives are bounded
(|X^(k)| <= |omega|^(k-1) |nu|), so z and rho^2 stay within a known distance of their cubic
Hermite interpolants between the step's ends; a step that these bounds cannot keep out of the
band is cut to the earliest time the band can be entered (_band_reach_nd), but dt_s there, and
such a dt_s step is searched for a dip into the band on the interpolants themselves (to their
h^4 error). So a band entered and left within a step is caught by a bound, or on a dt_s step
by the interpolants; and steps run through the approach to the band at the accuracy's length
instead of shrinking to the distance left (Zeno-like, ~10 steps).
"""

from __future__ import annotations

import contextlib
import functools
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from companion.guidance.lyapunov2d import kbar_nd, law_2d
from companion.guidance.lyapunov3d import ROTATION_TOL, Law3D, _checked_state, law_3d
from companion.validation import finite, positive

# Step control (nondimensional): where the control varies, a step may grow past dt_s only while
# the held control changes by less than DU_TOL (fraction of the yaw bound) per step, up to H_CAP
# (a tenth of the time to turn one radian at full rate), and never beyond the band's distance.
DU_TOL = 0.01
H_CAP = 0.1
# 3D: local error allowed per step, in rad of attitude (the held control's error x the step),
# at a band of eps = TOL_EPS_ND r_min; by default it scales with the band (time_to_band_3d): the
# entry of a shallow approach moves by about the position error over eps. 2e-3 at eps = r_min/2:
# with the PI controller and yaw's extrapolated drift ~60 steps a call, t* within 0.19 s median
# and 0.57 s worst of DOP853 (docs/benchmarks.md); unscaled, 2e-3 was up to 11 s off (old code
# 2.7 s) at eps = 0.1 r_min near the band, scaled 2.0 s.
TOL_RAD = 2e-3
TOL_EPS_ND = 0.5
# ... which may shorten a step down to this fraction of dt_s (far out, k-bar switches within
# 0.05 r_min / V: x_bar1 runs at up to 1 + |X| u3).
STEP_FLOOR = 0.01
# Step-size controller (PI; Hairer's form h (tol / err)^ALPHA (err_prev / tol)^BETA, i.e.
# Gustafsson's kI = ALPHA - BETA, kP = BETA): with the previous error in it the sequence is
# smooth, which takes rejected steps from 15 to 6 per call and keeps each step's drift,
# measured on the previous step, a good guess (t*'s median error fell 8x at the same tol).
STEP_SAFETY = 0.9
STEP_ALPHA = 0.2
STEP_BETA = 0.1
STEP_GROWTH = 4.0
# A dt_s step near the band that the guard could not clear is searched for a dip at this many
# points of its interpolants (about 1 % of dt_s apart, 3 % at the least).
DIP_SAMPLES = 32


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


def _kbar_slope_nd(x_bar: float, a: float, eps: float, u_circle: float) -> tuple[float, float]:
    """Eq. 2.4's k-bar (lyapunov2d.kbar_nd) and its slope d k-bar / d x_bar, nondimensional."""
    if x_bar < 0.0:
        t, lo, hi = x_bar, a, u_circle
    elif u_circle >= 1.0:
        return 1.0, 0.0
    else:
        t, lo, hi = x_bar - eps, u_circle, 1.0
    if t >= 0.0:
        return hi, 0.0
    if t <= -eps:
        return lo, 0.0
    # lyapunov2d._smooth_step's logistic 1 / (1 + exp(z)), z = 1/(t + eps) + 1/t, inlined
    ti = 1.0 / (t + eps)
    tj = 1.0 / t
    z = ti + tj
    if z > 0.0:
        ez = math.exp(-z)
        f = ez / (1.0 + ez)
    else:
        f = 1.0 / (1.0 + math.exp(z))
    return lo + (hi - lo) * f, (hi - lo) * f * (1.0 - f) * (ti * ti + tj * tj)


def _reach_time(gap: float, speed: float, accel: float) -> float:
    """Earliest t with gap - speed t - accel t^2 / 2 <= 0 (gap >= 0): a distance closing at
    ``speed`` now, accelerating by at most ``accel``, and never faster than 1."""
    root = speed + math.sqrt(speed * speed + 2.0 * accel * gap)
    return max(gap, 2.0 * gap / root if root > 0.0 else 0.0)  # and speed <= 1


def _band_reach_nd(
    x1: float, g1: float, z: float, rho: float, rc: float, eps: float, w: float
) -> float:
    """A lower bound on the time until C1's band can be entered (nondimensional, speed 1).

    The band needs both |rho - R_c| < eps and |z| < eps, so the later of the two bounds holds.
    z' = g1 and |z''| <= w, the turn rate of the velocity (w = |(u2, u3)|max); from outside,
    rho' = (x_bar1 - z g1) / rho and rho'' >= -w; from inside, only |rho'| <= 1 is used.
    """
    t_z = 0.0
    if abs(z) >= eps:
        t_z = _reach_time(abs(z) - eps, -g1 if z > 0.0 else g1, w)
    if rho >= rc + eps:
        t_rho = _reach_time(rho - rc - eps, -(x1 - z * g1) / rho, w)
    else:
        t_rho = max(rc - eps - rho, 0.0)
    return max(t_z, t_rho)


def _cubic_range(f0: float, s0: float, f1: float, s1: float) -> tuple[float, float]:
    """(min, max) over u in [0, 1] of the cubic with values f0, f1 and slopes s0, s1 at 0, 1."""
    c = 3.0 * (f1 - f0) - 2.0 * s0 - s1
    d = 2.0 * (f0 - f1) + s0 + s1
    lo, hi = min(f0, f1), max(f0, f1)
    # stationary points: s0 + 2 c u + 3 d u^2 = 0
    if d != 0.0:
        disc = c * c - 3.0 * d * s0
        if disc > 0.0:
            r = math.sqrt(disc)
            for u in ((-c - r) / (3.0 * d), (-c + r) / (3.0 * d)):
                if 0.0 < u < 1.0:
                    f = f0 + u * (s0 + u * (c + u * d))
                    lo, hi = min(lo, f), max(hi, f)
    elif c != 0.0:
        u = -0.5 * s0 / c
        if 0.0 < u < 1.0:
            f = f0 + u * (s0 + u * c)
            lo, hi = min(lo, f), max(hi, f)
    return lo, hi


def _hermite_band(
    h: float,
    a: tuple[float, float, float, float],
    b: tuple[float, float, float, float],
    eps: float,
) -> Callable[[float], float]:
    """max(|a(s)|, |b(s)|) - eps on a step of length h (a = rho - R_c, b = z), a and b given as
    (value, slope) at the step's start and then at its end and taken as their cubic Hermite
    interpolants (steps at the band are up to ~1 time unit: a chord would be off by a tenth)."""
    a0, da0, a1, da1 = a
    b0, db0, b1, db1 = b

    def band(s: float) -> float:
        u = s / h
        v = 1.0 - u
        p0 = v * v * (1.0 + 2.0 * u)  # Hermite basis: values at 0, h; slopes at 0, h
        p1 = u * u * (3.0 - 2.0 * u)
        q0 = s * v * v
        q1 = -s * u * v
        fa = abs(p0 * a0 + p1 * a1 + q0 * da0 + q1 * da1)
        fb = abs(p0 * b0 + p1 * b1 + q0 * db0 + q1 * db1)
        return max(fa, fb) - eps

    return band


def _hermite_entry(
    h: float,
    a: tuple[float, float, float, float],
    b: tuple[float, float, float, float],
    eps: float,
    inside_s: float | None = None,
) -> float:
    """Time within a step of length h at which the band error (``_hermite_band``) falls to eps:
    outside at 0, inside at ``inside_s`` (default h); regula falsi (Illinois)."""
    band = _hermite_band(h, a, b, eps)
    lo, hi = 0.0, h if inside_s is None else inside_s
    f_lo, f_hi = band(lo), band(hi)
    side = 0
    for _ in range(40):
        s = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        f = band(s)
        if f > 0.0:
            lo, f_lo = s, f
            if side == 1:
                f_hi *= 0.5
            side = 1
        else:
            hi, f_hi = s, f
            if side == -1:
                f_lo *= 0.5
            side = -1
        if hi - lo < 1e-6 * h:
            break
    return 0.5 * (lo + hi)


def _hermite_dip(
    h: float,
    a: tuple[float, float, float, float],
    b: tuple[float, float, float, float],
    eps: float,
) -> float | None:
    """The entry time if the interpolated band error dips below eps inside a step that ends
    outside (sampled at 32 points, then located), else None: for a dt_s step the guard's
    bounds could not clear, the band entered and left within it."""
    band = _hermite_band(h, a, b, eps)
    for k in range(1, DIP_SAMPLES):
        s = h * k / DIP_SAMPLES
        if band(s) < 0.0:
            return _hermite_entry(h, a, b, eps, inside_s=s)
    return None


def _closed_loop_3d(
    law: Law3D,
    xb: tuple[float, float, float],
    g: tuple[float, float, float],
    t_end: float,
    h_min: float,
    tol: float,
) -> tuple[float, tuple[float, float, float], tuple[float, float, float]]:
    """Fly eq. 2.5 under eq. 2.9-2.11 in the body frame until C1's band or ``t_end`` (all nd).

    State: xb = R^T X and g = R^T e3 (R's third row), which is all the law and the band see.
    Returns (entry time or inf, xb, g at the end).
    """
    eps, rc = law.eps_nd, law.circle_nd
    sr, u1m, u2m, a3 = law.sigma * rc, law.u1_nd, law.u2_nd, law.a_nd
    uc = 1.0 / rc
    x_hi = 0.0 if uc >= 1.0 else eps  # k-bar is u_max from here up (and a up to -eps)
    out2 = (rc + eps) * (rc + eps)  # the band in rho^2
    in2 = (rc - eps) * (rc - eps) if rc > eps else -1.0
    x1, x2, x3 = xb
    g1, g2, g3 = g
    w = math.sqrt(1.0 + u2m * u2m)  # bound on the velocity's turn rate, |(k2, k3)|
    z_s = g1 * x1 + g2 * x2 + g3 * x3
    rho_s = math.sqrt(max(x1 * x1 + x2 * x2 + x3 * x3 - z_s * z_s, 0.0))
    e = max(abs(rho_s - rc), abs(z_s))
    if e < eps:
        return 0.0, xb, g
    th1 = math.tanh(sr * x3 + 2.0 * g2)
    th2 = math.tanh(-2.0 * g1)
    k3, s3 = _kbar_slope_nd(x1, a3, eps, uc)
    # dr_i: the drift of k_i'' the linear model misses (the quasi-steady control moving with the
    # slow state), measured over the previous step: with it the step is second order also
    # where the channel is stiff (without it, first order there).
    dr1 = dr2 = dr3 = 0.0
    # Yaw's drift, sliding on k-bar (h j3 down to -10), is the one at the previous step's
    # middle; it grows steadily as the spiral tightens, so held it lags one-signed and t* came
    # out early (-0.14 s mean at tol 1e-3, -0.07 s with dd3). dd3 (its slope over the last two
    # steps, h_p the previous one) takes it to this step's middle. Roll's and pitch's change
    # within their transients: extrapolated, t* got worse.
    dd3 = h_p = 0.0
    # the hot loop's names as locals (a global or attribute lookup costs about an addition)
    tanh, expm1, sqrt, cbrt = math.tanh, math.expm1, math.sqrt, math.cbrt
    sin, cos = math.sin, math.cos
    kbar_slope = _kbar_slope_nd
    safety, alpha, beta, growth = STEP_SAFETY, STEP_ALPHA, STEP_BETA, STEP_GROWTH
    h_floor = STEP_FLOOR * h_min
    h = h_min
    err_p = tol
    err_lo = 1e-3 * tol  # the PI controller's floor on the error (a step that made none)
    t = 0.0
    while t < t_end:
        # eq. 2.9-2.11; per channel, dk_i/dt along the flow (xb' = e1 + xb x u, g' = g x u)
        # d_i, and j_i = d(dk_i/dt)/du_i, its feedback through the channel's own control
        k1, k2 = -u1m * th1, -u2m * th2
        s1 = -u1m * (1.0 - th1 * th1)
        s2 = -u2m * (1.0 - th2 * th2)
        j1 = s1 * (2.0 * g3 - sr * x2)
        j2 = s2 * 2.0 * g3
        j3 = s3 * x2
        d1 = s1 * (sr * (x1 * k2 - x2 * k1) + 2.0 * (g3 * k1 - g1 * k3))
        d2 = s2 * -2.0 * (g2 * k3 - g3 * k2)
        d3 = s3 * (1.0 + x2 * k3 - x3 * k2)
        guarded = False  # cut to the band guard's bound: no further band test
        floored = False  # ... and the bound was below dt_s: the step may cross the band
        if h > t_end - t:
            h = t_end - t
        while True:
            # held control: the mean over the step of k_i(t) = k_i + d_i (e^(j_i t) - 1) / j_i,
            # the channel's linearised closed loop (exponential integrator). j_i is as low as
            # -12 per time unit: an explicit stage (midpoint k_i + h d_i / 2) would be unstable
            # for the steps the slow drift allows.
            # phi2(z) = (e^z - 1 - z) / z^2 and phi3(z) = (e^z - 1 - z - z^2/2) / z^3 at z = h j_i,
            # series near 0 (inlined: a call costs as much as the arithmetic)
            z = h * j1
            if -1e-2 < z < 1e-2:
                q1 = 0.5 + z * (1.0 / 6.0 + z * (1.0 / 24.0 + z / 120.0))
                r1 = 1.0 / 6.0 + z * (1.0 / 24.0 + z * (1.0 / 120.0 + z / 720.0))
            else:
                if z > 50.0:
                    z = 50.0
                q1 = (expm1(z) / z - 1.0) / z
                r1 = (q1 - 0.5) / z
            z = h * j2
            if -1e-2 < z < 1e-2:
                q2 = 0.5 + z * (1.0 / 6.0 + z * (1.0 / 24.0 + z / 120.0))
                r2 = 1.0 / 6.0 + z * (1.0 / 24.0 + z * (1.0 / 120.0 + z / 720.0))
            else:
                if z > 50.0:
                    z = 50.0
                q2 = (expm1(z) / z - 1.0) / z
                r2 = (q2 - 0.5) / z
            if s3 == 0.0:  # on k-bar's flat parts (most of the flight) j3 = d3 = 0
                q3, r3 = 0.5, 1.0 / 6.0
            else:
                z = h * j3
                if -1e-2 < z < 1e-2:
                    q3 = 0.5 + z * (1.0 / 6.0 + z * (1.0 / 24.0 + z / 120.0))
                    r3 = 1.0 / 6.0 + z * (1.0 / 24.0 + z * (1.0 / 120.0 + z / 720.0))
                else:
                    if z > 50.0:
                        z = 50.0
                    q3 = (expm1(z) / z - 1.0) / z
                    r3 = (q3 - 0.5) / z
            hh = h * h
            e3 = dr3 + dd3 * (0.5 * (h_p + h))
            u1 = k1 + h * d1 * q1 + hh * dr1 * r1
            u2 = k2 + h * d2 * q2 + hh * dr2 * r2
            u3 = k3 + h * d3 * q3 + hh * e3 * r3
            # Magnus to second order in the control's slope over the step, (u - k) 2 / h: the
            # twist h (u, e1) plus h^3 / 12 [A, A'] (this, not u's mean, is the attitude-to-
            # position coupling that biased t* early)
            c = hh / 6.0
            w1 = h * u1 - c * (u2 * k3 - u3 * k2)
            w2 = h * u2 - c * (u3 * k1 - u1 * k3)
            w3 = h * u3 - c * (u1 * k2 - u2 * k1)
            v2, v3 = -c * (u3 - k3), c * (u2 - k2)
            t2 = w1 * w1 + w2 * w2 + w3 * w3
            # so3.rodrigues_coefficients inlined, in closed form: at small angles b and c lose
            # relative digits to cancellation but not absolute ones of the map (they multiply
            # |w|^2), and sin^2 + cos^2 = 1 keeps g a unit vector
            if t2 < 1e-8:
                ca, cb, cc = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
            else:
                an = sqrt(t2)
                sn = sin(an)
                ca = sn / an
                cb = (1.0 - cos(an)) / t2
                cc = (an - sn) / (t2 * an)
            # exact flow of the twist (w, v = (h, v2, v3)): xb <- E^T (xb + Jl(w) v), g <- E^T g,
            # E = exp(hat w)
            c1, c2, c3 = w2 * v3 - w3 * v2, w3 * h - w1 * v3, w1 * v2 - w2 * h
            y1 = x1 + h + cb * c1 + cc * (w2 * c3 - w3 * c2)
            y2 = x2 + v2 + cb * c2 + cc * (w3 * c1 - w1 * c3)
            y3 = x3 + v3 + cb * c3 + cc * (w1 * c2 - w2 * c1)
            c1, c2, c3 = w2 * y3 - w3 * y2, w3 * y1 - w1 * y3, w1 * y2 - w2 * y1
            n1 = y1 - ca * c1 + cb * (w2 * c3 - w3 * c2)
            n2 = y2 - ca * c2 + cb * (w3 * c1 - w1 * c3)
            n3 = y3 - ca * c3 + cb * (w1 * c2 - w2 * c1)
            c1, c2, c3 = w2 * g3 - w3 * g2, w3 * g1 - w1 * g3, w1 * g2 - w2 * g1
            f1 = g1 - ca * c1 + cb * (w2 * c3 - w3 * c2)
            f2 = g2 - ca * c2 + cb * (w3 * c1 - w1 * c3)
            f3 = g3 - ca * c3 + cb * (w1 * c2 - w2 * c1)
            # k_i at the step's end against the held control's linear prediction k_i + h (d_i +
            # j_i (u_i - k_i)): the miss is dr_i h^2 / 2, which gives this step's drift; the held
            # mean is off by h^2 phi3 times its change (the error estimate, rad of attitude)
            n_th1 = tanh(sr * n3 + 2.0 * f2)
            n_th2 = tanh(-2.0 * f1)
            if n1 <= -eps:
                n_k3, n_s3 = a3, 0.0
            elif n1 >= x_hi:
                n_k3, n_s3 = 1.0, 0.0
            else:
                n_k3, n_s3 = kbar_slope(n1, a3, eps, uc)
            c = 2.0 / hh
            m1 = c * (-u1m * n_th1 - k1 - h * (d1 + j1 * (u1 - k1)))
            m2 = c * (-u2m * n_th2 - k2 - h * (d2 + j2 * (u2 - k2)))
            m3 = c * (n_k3 - k3 - h * (d3 + j3 * (u3 - k3)))
            # (conditionals, not max and abs: a builtin call costs several multiplications)
            err = (m1 - dr1) * r1
            if err < 0.0:
                err = -err
            c = (m2 - dr2) * r2
            if c < 0.0:
                c = -c
            if c > err:
                err = c
            c = (m3 - e3) * r3
            if c < 0.0:
                c = -c
            if c > err:
                err = c
            err *= h * hh
            if err > tol and h > h_floor:
                h = max(h_floor, h * max(0.2, safety * cbrt(tol / err)))
                continue
            z = f1 * n1 + f2 * n2 + f3 * n3
            rho = n1 * n1 + n2 * n2 + n3 * n3 - z * z
            rho = sqrt(rho) if rho > 0.0 else 0.0
            e_now = rho - rc if rho > rc else rc - rho
            if z > e_now:
                e_now = z
            elif -z > e_now:
                e_now = -z
            if e_now < eps or guarded:
                break
            # The band guard. The step's flight is the exact flow of a constant twist: speed
            # |nu|, nu = (1, v2, v3) / h, and |X^(k)| <= |omega|^(k-1) |nu|, omega = w / h.
            # (i) |rho'|, |z'| <= |nu|: the band is at least e - eps away from either end.
            c = e + e_now - 2.0 * eps
            sp = hh + v2 * v2 + v3 * v3  # (h |nu|)^2
            if c > 0.0 and c * c >= sp:
                break
            sp = sqrt(sp)
            # (ii) z and rho^2 are within |f''''| h^4 / 384 of their cubic Hermite interpolants
            # from both ends' values and slopes; with |z''''| <= |omega|^3 |nu| and
            # |(rho^2)''''| <= 2 |nu| (rho |omega|^3 + 7 |nu| |omega|^2), either one staying
            # outside its band over the whole step keeps the flight out of C1's band.
            an = sqrt(t2)
            gv0 = g1 * h + g2 * v2 + g3 * v3  # h z' at either end (g . nu h)
            gv1 = f1 * h + f2 * v2 + f3 * v3
            rz = an * t2 * sp / 384.0
            lo, hi = _cubic_range(z_s, gv0, z, gv1)
            if lo - rz >= eps or hi + rz <= -eps:
                break
            rho_max = max(rho_s, rho) + 0.5 * sp
            rr = 2.0 * sp * (rho_max * an * t2 + 7.0 * sp * t2) / 384.0
            lo, hi = _cubic_range(
                rho_s * rho_s,
                2.0 * (x1 * h + x2 * v2 + x3 * v3 - z_s * gv0),
                rho * rho,
                2.0 * (n1 * h + n2 * v2 + n3 * v3 - z * gv1),
            )
            if lo - rr >= out2 or hi + rr <= in2:
                break
            # could have entered and left unseen: cut to the earliest possible entry (but
            # dt_s there: such a step is searched on its interpolants below)
            reach = _band_reach_nd(x1, g1, z_s, rho_s, rc, eps, w)
            if reach >= h:
                break
            floored = reach < h_min
            h = reach if reach > h_min else h_min
            guarded = True
        if e_now < eps or floored:
            # the entry, on the cubic Hermite of rho - R_c and z: rho' = (x . nu - z z') / rho
            gv0 = g1 + (g2 * v2 + g3 * v3) / h
            gv1 = f1 + (f2 * v2 + f3 * v3) / h
            rs0 = (x1 + (x2 * v2 + x3 * v3) / h - z_s * gv0) / rho_s if rho_s > 0.0 else 0.0
            rs1 = (n1 + (n2 * v2 + n3 * v3) / h - z * gv1) / rho if rho > 0.0 else 0.0
            a_nd, b_nd = (rho_s - rc, rs0, rho - rc, rs1), (z_s, gv0, z, gv1)
            t_in = _hermite_entry(h, a_nd, b_nd, eps) if e_now < eps else None
            if t_in is None:
                t_in = _hermite_dip(h, a_nd, b_nd, eps)
            if t_in is not None:
                return t + t_in, (n1, n2, n3), (f1, f2, f3)
        x1, x2, x3, g1, g2, g3 = n1, n2, n3, f1, f2, f3
        th1, th2, k3, s3 = n_th1, n_th2, n_k3, n_s3
        if err <= tol:
            if h_p > 0.0:
                dd3 = (m3 - dr3) * 2.0 / (h_p + h)
            dr1, dr2, dr3 = m1, m2, m3
            h_p = h
        else:  # a step at the floor that did not resolve k: no drift from it
            dr1 = dr2 = dr3 = 0.0
            dd3 = h_p = 0.0
        e, z_s, rho_s = e_now, z, rho
        t += h
        c = safety * (tol / err) ** alpha * (err_p / tol) ** beta if err > err_lo else growth
        h *= c if c < growth else growth
        err_p = err if err > err_lo else err_lo
    return math.inf, (x1, x2, x3), (g1, g2, g3)


def _body_state_nd(
    pos_m: ArrayLike, R: ArrayLike, radius_m: float
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(R^T pos_m / radius_m, R's third row) as floats, refused as lyapunov3d._checked_state does.

    In scalar arithmetic: numpy's checks and products on 3x3 arrays cost more than the rest of
    a call's setup. Whatever this does not accept goes through _checked_state, which reports it.
    """
    try:
        p = np.asarray(pos_m, dtype=np.float64)
        m = np.asarray(R, dtype=np.float64)
    except (TypeError, ValueError):
        p = m = np.empty(0)
    if p.shape == (3,) and m.shape == (3, 3):
        x, y, z = p.tolist()
        (r11, r12, r13), (r21, r22, r23), (r31, r32, r33) = m.tolist()
        # max|R^T R - I| and det R; a hair stricter than ROTATION_TOL, so that a rounding
        # difference to _checked_state's can only send a matrix there
        off = max(
            abs(r11 * r11 + r21 * r21 + r31 * r31 - 1.0),
            abs(r12 * r12 + r22 * r22 + r32 * r32 - 1.0),
            abs(r13 * r13 + r23 * r23 + r33 * r33 - 1.0),
            abs(r11 * r12 + r21 * r22 + r31 * r32),
            abs(r11 * r13 + r21 * r23 + r31 * r33),
            abs(r12 * r13 + r22 * r23 + r32 * r33),
        )
        det = r11 * (r22 * r33 - r23 * r32) - r12 * (r21 * r33 - r23 * r31)
        det += r13 * (r21 * r32 - r22 * r31)
        if math.isfinite(x + y + z) and off <= ROTATION_TOL * (1.0 - 1e-9) and det > 0.0:
            s = 1.0 / radius_m
            xb = (
                (r11 * x + r21 * y + r31 * z) * s,
                (r12 * x + r22 * y + r32 * z) * s,
                (r13 * x + r23 * y + r33 * z) * s,
            )
            return xb, (r31, r32, r33)
    pc, mc = _checked_state(pos_m, R)
    xc = mc.T @ (pc / radius_m)
    return (float(xc[0]), float(xc[1]), float(xc[2])), (
        float(mc[2, 0]),
        float(mc[2, 1]),
        float(mc[2, 2]),
    )


# The daemon asks with the same few laws every step (a_rad_s moves with the circle's radius);
# their checks cost as much as 4 % of a call. Keyed on the arguments themselves: a value the
# checks refuse raises, and an exception is not cached.
_law_3d_cached = functools.lru_cache(maxsize=16)(law_3d)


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
    tol_rad: float | None = None,
) -> float:
    """Seconds until the 3D closed loop of eq. 2.9-2.11 is within ``eps_m`` of C1's band, or inf.

    Band: horizontal distance within eps of R_c and altitude within eps of the circle's.
    ``dt_s``: the first step and the step at the band's edge; ``tol_rad``: the local error
    allowed per step (module docstring); None: TOL_RAD scaled by eps / (TOL_EPS_ND r_min). At
    the default t* is within 0.19 s (median) and 0.57 s (worst) of DOP853 on the benchmark's
    100 starts (eps = r_min / 2, t* ~2 min; 0.17 s and 0.80 s on 100 others).
    """
    kw: dict[str, Any] = dict(
        radius_m=radius_m,
        speed_m_s=speed_m_s,
        rate_limits_rad_s=rate_limits_rad_s,
        sigma=sigma,
        eps_m=eps_m,
        a_rad_s=a_rad_s,
        circle_radius_m=circle_radius_m,
    )
    law = None
    # a tuple as the config holds it; an array or a list is not hashable
    if isinstance(rate_limits_rad_s, tuple):
        with contextlib.suppress(TypeError):  # an unhashable element: afresh, below
            law = _law_3d_cached(**kw)
    if law is None:
        law = law_3d(**kw)
    xb, g = _body_state_nd(pos_m, R, law.radius_m)
    ts = law.time_scale_s
    h_min = positive("dt_s", dt_s) / ts
    t_end = positive("horizon_s", horizon_s) / ts
    tol = TOL_RAD * law.eps_nd / TOL_EPS_ND if tol_rad is None else positive("tol_rad", tol_rad)
    t, _, _ = _closed_loop_3d(law, xb, g, t_end, h_min, tol)
    return t * ts
