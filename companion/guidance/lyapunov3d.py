"""Paper §2.2: the smooth Lyapunov-LaSalle body-rate law on R^3 x SO(3) (eq. 2.5-2.11).

Model (eq. 2.5): X' = V R e1, R' = R hat(u), X in ENU relative to the circle's centre, R body
(FLU) to ENU, u the FLU body rates. With X_tilde = R^T X and X_bar = X_tilde - (0, -R_c, 0), in
nondimensional units (lengths / r_min, times x V / r_min, so V = 1 and the yaw bound is 1),
the Lyapunov function of eq. 2.8 is

    V = sigma/2 |X_bar|^2 + 2 + tr(R J3 R^T J3) = sigma/2 |X_bar|^2 + 2 (1 - R33)

and V' = sigma x_bar1 (1 - R_c u3) + u1 xi1 + u2 xi2 with
xi1 = sigma R_c x_bar3 - tr(R J2 R^T J3) = sigma R_c x_bar3 + 2 R32 and
xi2 = tr(R J1 R^T J3) = -2 R31. The law takes (eq. 2.9-2.11)
k1 = -u1max tanh(xi1), k2 = -u2max tanh(xi2) (smooth, saturated, sign opposite to xi), and
k3 = the 2D k-bar of eq. 2.4 in x_bar1 (lyapunov2d.kbar_nd): a far inside, V/R_c on the circle.

C1 (level, circle altitude) is the stable limit cycle; C2 (inverted, R33 = -1) is invariant but
unstable (Theorem 2.6).

Vertical damping (issue 12 §3, ``vertical="damped"``). V is blind to the difference between
horizontal and vertical distance, so far from C the law rolls up to 110 degrees and its yaw
turns the nose through the vertical: flown through the core it climbed 80 m past the circle's
height from the e2e MALE start (390 m out, 40 m low), 116 m from the closed-loop test's. Every
term of V' = sigma x_bar1 (1 - R_c u3) + u1 xi1 + u2 xi2 is <= 0 on its own, so each control may
be changed inside its sign: V, and V' <= 0, are the paper's. The damped law (i) scales k1 by a
factor in [0, 1] where it banks further (levelling keeps its full authority): none far from C
(full within ``DAMPED_ROLL_REACH_ND`` of radial error, none beyond twice that) and none at the
bank limit (fading over the 0.1 rad before it), (ii) levels the nose with tanh(g xi2), g =
``DAMPED_PITCH_GAIN``, and (iii) takes k3 from a 2D turn rate (the smooth synthesis, near the
minimum time) put on the side of V/R_c that keeps sigma x_bar1 (1 - R_c u3) <= 0: at most V/R_c
while x_bar1 < 0, at least V/R_c (up to V/r_min) while x_bar1 > 0, blended over eps so it stays
continuous in x_bar1. V' <= 0 is the paper's; the set where V' = 0 is larger (k1 = 0 far out or
at the bank limit whatever xi1; k3 = V/R_c on a side where eq. 2.11 turns strictly less), so
convergence to C1 is checked numerically here, not by Theorem 2.6.

``sigma`` weighs |X_bar| measured in units of r_min (the paper's example has r_min = 2 length
units, so its sigma = 1 is sigma = 4 here). The yaw bound is V / radius_m, which must not exceed
the yaw rate limit. ``a_rad_s`` and ``eps_m`` are as in lyapunov2d.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.geometry.so3 import is_rotation, orthonormality_error
from companion.guidance.lyapunov2d import kbar_nd
from companion.validation import circle_radius, finite, finite_array, positive

# Orthonormality demanded of R: MAVLink attitude quaternions are float32, whose rotation
# matrices are orthonormal to about 1e-7 only.
ROTATION_TOL = 1e-5
# The damped law's constants (module docstring), tuned on the e2e MALE starts (issue 12 §3).
DAMPED_BANK_LIMIT_RAD = math.radians(30.0)
DAMPED_BANK_SOFT_RAD = 0.1  # roll authority fades over the last 0.1 rad before the limit
DAMPED_PITCH_GAIN = 0.5
DAMPED_ROLL_REACH_ND = (
    0.5  # eq. 2.9's roll within 0.5 r_min of C (radially); beyond 1 r_min, levelling
)
DAMPED_LEVEL_GAIN = 2.0  # the wings-levelling roll rate far out: u1max tanh(2 roll)
VERTICAL_MODES = ("paper", "damped")


@dataclass(frozen=True)
class Law3D:
    """Validated parameters of the 3D law, nondimensional except ``radius_m``, ``speed_m_s``."""

    radius_m: float
    speed_m_s: float
    circle_nd: float  # R_c / r_min
    u1_nd: float  # roll-rate bound x r_min / V
    u2_nd: float  # pitch-rate bound x r_min / V
    a_nd: float
    eps_nd: float
    sigma: float

    @property
    def time_scale_s(self) -> float:
        """r_min / V: one nondimensional time unit, in seconds."""
        return self.radius_m / self.speed_m_s


def law_3d(
    *,
    radius_m: float,
    speed_m_s: float,
    rate_limits_rad_s: ArrayLike,
    sigma: float,
    eps_m: float,
    a_rad_s: float,
    circle_radius_m: float | None = None,
) -> Law3D:
    """Check the parameters of eq. 2.8-2.11 and scale them to nondimensional units."""
    r = positive("radius_m", radius_m)
    v = positive("speed_m_s", speed_m_s)
    big_r = circle_radius(r, circle_radius_m)
    lim = finite_array("rate_limits_rad_s", rate_limits_rad_s, (3,))
    if not np.all(lim > 0.0):
        raise ValueError(f"rate_limits_rad_s must all be > 0, got {rate_limits_rad_s!r}")
    u_max = v / r
    if lim[2] < u_max * (1.0 - 1e-12):
        raise ValueError(
            f"rate_limits_rad_s[2] (yaw) must be >= speed_m_s / radius_m = {u_max!r} so that "
            f"the minimum-radius circle is flyable, got {rate_limits_rad_s!r}"
        )
    sig = positive("sigma", sigma)
    eps = positive("eps_m", eps_m)
    a = finite("a_rad_s", a_rad_s)
    u_circle = v / big_r
    if not -u_max <= a < u_circle:
        raise ValueError(
            f"a_rad_s must satisfy -speed/radius ({-u_max!r}) <= a_rad_s < speed/circle radius "
            f"({u_circle!r}), got {a_rad_s!r}"
        )
    return Law3D(
        r, v, big_r / r, float(lim[0]) / u_max, float(lim[1]) / u_max, a / u_max, eps / r, sig
    )


def rates_nd(
    law: Law3D, xb1: float, xb3: float, r31: float, r32: float
) -> tuple[float, float, float]:
    """Eq. 2.9-2.11 in nondimensional units: (k1, k2, k3) from x_bar1, x_bar3, R31, R32."""
    xi1 = law.sigma * law.circle_nd * xb3 + 2.0 * r32
    xi2 = -2.0 * r31
    k1 = -law.u1_nd * math.tanh(xi1)
    k2 = -law.u2_nd * math.tanh(xi2)
    k3 = kbar_nd(xb1, law.a_nd, law.eps_nd, 1.0 / law.circle_nd)
    return k1, k2, k3


def damped_rates_nd(
    law: Law3D,
    xb1: float,
    xb3: float,
    r31: float,
    r32: float,
    r33: float,
    radial_error_nd: float,
    turn_2d_nd: float,
    bank_limit_rad: float = DAMPED_BANK_LIMIT_RAD,
) -> tuple[float, float, float]:
    """The damped law (module docstring): (k1, k2, k3), each of the sign eq. 2.9-2.11 allow."""
    xi1 = law.sigma * law.circle_nd * xb3 + 2.0 * r32
    xi2 = -2.0 * r31
    k1 = -law.u1_nd * math.tanh(xi1)
    roll = math.atan2(r32, r33)
    if k1 * roll >= 0.0:  # banking further: not at the bank limit
        k1 *= min(1.0, max(0.0, (bank_limit_rad - abs(roll)) / DAMPED_BANK_SOFT_RAD))
    # Far from C the wings are levelled instead (outside the Lyapunov argument, see above).
    reach = min(1.0, max(0.0, 2.0 - abs(radial_error_nd) / DAMPED_ROLL_REACH_ND))
    if reach < 1.0:
        k1 = reach * k1 - (1.0 - reach) * law.u1_nd * math.tanh(DAMPED_LEVEL_GAIN * roll)
    k2 = -law.u2_nd * math.tanh(DAMPED_PITCH_GAIN * xi2)
    u_c = 1.0 / law.circle_nd
    w = law.eps_nd
    below = min(1.0, max(0.0, -xb1 / w))
    above = min(1.0, max(0.0, xb1 / w))
    k3 = u_c + min(0.0, turn_2d_nd - u_c) * below + max(0.0, turn_2d_nd - u_c) * above
    return k1, k2, k3


def _checked_state(
    pos_m: ArrayLike, r: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    p = finite_array("pos_m", pos_m, (3,))
    m = finite_array("R", r, (3, 3))
    if not is_rotation(m, ROTATION_TOL):
        raise ValueError(
            f"R must be a rotation matrix (max|R^T R - I| <= {ROTATION_TOL}, det > 0), got "
            f"{m.tolist()!r} with max|R^T R - I| = {orthonormality_error(m):.3g} and "
            f"det = {float(np.linalg.det(m)):.6g}"
        )
    return p, m


def body_rates(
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
    vertical: str = "paper",
    turn_rate_2d_rad_s: float | None = None,
    bank_limit_rad: float = DAMPED_BANK_LIMIT_RAD,
) -> NDArray[np.float64]:
    """FLU body rates (3,) in rad/s of eq. 2.9-2.11 at ``pos_m`` (ENU from centre), attitude ``R``.

    Each |u_i| stays below its rate limit (yaw: below V / radius_m); on C1 u = (0, 0, V/R_c).
    ``vertical="damped"``: the damped law, k3 from ``turn_rate_2d_rad_s`` (module docstring),
    which is saturated at +-V / radius_m; with ``"paper"`` it must be None.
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
    xt = m.T @ p / law.radius_m
    if vertical == "paper":
        if turn_rate_2d_rad_s is not None:
            raise ValueError(
                f"turn_rate_2d_rad_s is only used with vertical='damped', got "
                f"{turn_rate_2d_rad_s!r} with vertical='paper'"
            )
        k = rates_nd(law, float(xt[0]), float(xt[2]), float(m[2, 0]), float(m[2, 1]))
        return np.array(k, dtype=np.float64) / law.time_scale_s
    if vertical != "damped":
        raise ValueError(f"vertical must be one of {VERTICAL_MODES}, got {vertical!r}")
    if turn_rate_2d_rad_s is None:
        raise ValueError("turn_rate_2d_rad_s is required with vertical='damped'")
    t2d = finite("turn_rate_2d_rad_s", turn_rate_2d_rad_s) * law.time_scale_s
    radial = math.hypot(float(p[0]), float(p[1])) / law.radius_m - law.circle_nd
    k = damped_rates_nd(
        law,
        float(xt[0]),
        float(xt[2]),
        float(m[2, 0]),
        float(m[2, 1]),
        float(m[2, 2]),
        radial,
        max(-1.0, min(1.0, t2d)),
        positive("bank_limit_rad", bank_limit_rad),
    )
    return np.array(k, dtype=np.float64) / law.time_scale_s


def lyapunov_3d(
    pos_m: ArrayLike,
    R: ArrayLike,
    *,
    radius_m: float,
    sigma: float,
    circle_radius_m: float | None = None,
) -> float:
    """V of eq. 2.8 (nondimensional): sigma/2 |X_bar / r_min|^2 + 2 (1 - R33); zero on C1."""
    r = positive("radius_m", radius_m)
    big_r = circle_radius(r, circle_radius_m)
    sig = positive("sigma", sigma)
    p, m = _checked_state(pos_m, R)
    xb = m.T @ p / r + np.array([0.0, big_r / r, 0.0])
    return 0.5 * sig * float(xb @ xb) + 2.0 * (1.0 - float(m[2, 2]))
