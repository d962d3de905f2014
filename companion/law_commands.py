"""Paper §4.2 STEP 3: the command toward C from the configured law.

time-optimal -> ``feedback_turn_rate`` (with the previous command, for its hysteresis); smooth ->
``smoothed_synthesis.turn_rate`` (with its slew); lyapunov2d -> eq. 2.4 on the motion relative
to the centre; lyapunov3d -> ``body_rates`` (paper or damped), its k3 on the relative motion
around a moving centre. ``tracking.Tracker`` decides t*, C and the holds, and calls this.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from companion.config import Config
from companion.core_types import Vec3
from companion.guidance import smoothed_synthesis, time_optimal
from companion.guidance.lyapunov2d import turn_rate as lyap2d_turn_rate
from companion.guidance.lyapunov3d import DAMPED_BANK_LIMIT_RAD, body_rates

# The Lyapunov laws need a < V/R (lyapunov2d docstring): a wide circle would make a fixed
# a_rad_s invalid, so it is capped at this fraction of V/R.
A_CAP_FRACTION = 0.8
RELATIVE_3D_MIN_SPEED = 0.1  # lyapunov3d: k3 from the relative-motion law above this fraction of V
# time-optimal, rates: corrections are spread over this many turn lags. The plan is made from
# the state a lag ahead, and an airframe faster than its configured lag then sees each
# correction overshoot by lag / horizon of itself: 1 (a horizon of one lag) never decays
# (266 reversals in 30 s, in-process: docs/design.md); 1/2 does.
CORRECTION_HORIZON_LAGS = 2.0


class LawCommands:
    """STEP 3 for one configured law: pure functions of the state handed in."""

    def __init__(self, config: Config) -> None:
        self._cfg = config
        self._speed = config.vehicle.airspeed_m_s
        self._r_min = config.vehicle.r_min_m
        self._dir = config.guidance.direction
        # The time a command is flown for: 1 / output.rate_hz until the daemon steps at a
        # lowered stream rate (CompanionCore.set_control_period).
        self.control_period_s = 1.0 / config.output.rate_hz
        # Rates are flown through the airframe's roll loop: a correction shorter than about
        # twice its lag is spread over that horizon (time_optimal.feedback_turn_rates).
        self._horizon_s = (
            CORRECTION_HORIZON_LAGS * config.vehicle.turn_lag_s
            if config.output.style == "rates"
            else 0.0
        )

    def a_rad_s(self, radius_m: float) -> float:
        """The Lyapunov laws' a, capped at ``A_CAP_FRACTION`` V/R."""
        return min(self._cfg.guidance.a_rad_s, A_CAP_FRACTION * self._speed / radius_m)

    def law_3d_kwargs(self, radius_m: float) -> dict[str, Any]:
        """lyapunov3d's parameters (eq. 2.8-2.11) for ``body_rates`` / ``time_to_band_3d``."""
        g = self._cfg.guidance
        return {
            "radius_m": self._r_min,
            "speed_m_s": self._speed,
            "rate_limits_rad_s": self._cfg.vehicle.rate_limits_rad_s,
            "sigma": g.sigma,
            "eps_m": g.eps_m,
            "a_rad_s": self.a_rad_s(radius_m),
            "circle_radius_m": radius_m,
        }

    def turn_rate_2d(
        self,
        x: float,
        y: float,
        heading: float,
        radius_m: float,
        prev: float | None,
        v_c: tuple[float, float] | None = None,
    ) -> float:
        g = self._cfg.guidance
        if g.law == "smooth":
            return smoothed_synthesis.turn_rate(
                x,
                y,
                heading,
                self._r_min,
                self._speed,
                self._dir,
                radius_m,
                g.boundary_layer,
                previous_turn_rate_rad_s=prev,
                control_period_s=self.control_period_s,
                slew_s=g.turn_slew_s,
            )
        if g.law == "time-optimal":
            return float(
                time_optimal.feedback_turn_rate(
                    x,
                    y,
                    heading,
                    self._r_min,
                    self._speed,
                    self._dir,
                    radius_m,
                    previous_turn_rate_rad_s=prev,
                    control_period_s=self.control_period_s,
                    correction_horizon_s=self._horizon_s,
                )
            )
        return self.lyapunov_relative(x, y, heading, radius_m, v_c)

    def lyapunov_relative(
        self, x: float, y: float, heading: float, radius_m: float, v_c: tuple[float, float] | None
    ) -> float:
        """Eq. 2.4 applied to the motion relative to a centre moving at ``v_c``."""
        g = self._cfg.guidance

        def law(theta_rel: float, w: float) -> float:
            return lyap2d_turn_rate(
                x,
                y,
                theta_rel,
                radius_m=self._r_min,
                speed_m_s=w,
                a_rad_s=min(g.a_rad_s, A_CAP_FRACTION * w / radius_m),
                eps_m=g.eps_m,
                direction=self._dir,
                circle_radius_m=radius_m,
            )

        return self.relative(heading, v_c, law)

    def relative(
        self,
        heading: float,
        v_c: tuple[float, float] | None,
        law: Callable[[float, float], float],
    ) -> float:
        """A 2D law ``law(theta_rel, w)`` steering the velocity relative to a centre moving at
        ``v_c``: the relative velocity V e(theta) - v_c has course theta_rel and speed w; the
        law's rate is mapped back to the heading rate by theta_rel' = V theta' (V - v_c .
        e(theta)) / w^2 (constant v_c). With v_c None this is the law unchanged.
        """
        v = self._speed
        theta_rel, w = heading, v
        e0, e1 = math.cos(heading), math.sin(heading)
        if v_c is not None and v_c[0] * v_c[0] + v_c[1] * v_c[1] > 1e-6:
            rel_e, rel_n = v * e0 - v_c[0], v * e1 - v_c[1]
            w = math.hypot(rel_e, rel_n)
            along = v - (v_c[0] * e0 + v_c[1] * e1)
            if w > 0.2 * v and along > 0.2 * v:
                theta_rel = math.atan2(rel_n, rel_e)
            else:  # centre about as fast as the vehicle: fall back to the quasi-static law
                v_c, w = None, v
        u_rel = law(theta_rel, w)
        if v_c is None:
            return u_rel
        u = u_rel * w * w / (v * (v - (v_c[0] * e0 + v_c[1] * e1)))
        u_max = v / self._r_min
        return min(max(u, -u_max), u_max)

    def command(
        self,
        rel: tuple[float, float, float],
        heading: float,
        attitude: NDArray[np.float64] | None,
        radius_m: float,
        v_c: tuple[float, float],
        prev: float | None,
    ) -> tuple[float, Vec3 | None, float | None]:
        """(turn rate, lyapunov3d's body rates or None, the law's roll rate on a path or None)
        toward C at ``rel`` (from C's centre), ``prev`` the previous command."""
        g = self._cfg.guidance
        x, y = float(rel[0]), float(rel[1])
        if g.law != "lyapunov3d":
            return self.turn_rate_2d(x, y, heading, radius_m, prev, v_c), None, None
        assert attitude is not None  # lyapunov3d's
        damped = g.vertical == "damped"
        law_3d = self.law_3d_kwargs(radius_m)

        def rates(turn_2d: float | None) -> NDArray[np.float64]:
            return body_rates(
                rel,
                attitude,
                **law_3d,
                vertical=g.vertical,
                turn_rate_2d_rad_s=turn_2d,
                bank_limit_rad=min(
                    DAMPED_BANK_LIMIT_RAD, math.radians(self._cfg.vehicle.roll_limit_deg)
                ),
            )

        def smooth(theta: float, speed_m_s: float) -> float:
            return smoothed_synthesis.turn_rate(
                x, y, theta, self._r_min, speed_m_s, self._dir, radius_m, g.boundary_layer
            )

        u = rates(smooth(heading, self._speed) if damped else None)
        if v_c[0] * v_c[0] + v_c[1] * v_c[1] > (RELATIVE_3D_MIN_SPEED * self._speed) ** 2:
            # Moving centre: k3 from the law applied to the motion relative to the centre (as
            # lyapunov2d does), near-level flight: the paper's k-bar, or the damped k3 (the
            # smooth synthesis put on eq. 2.8's side of V/R_c), mapped back to the heading rate.
            u3 = self.lyapunov_relative(x, y, heading, radius_m, v_c)
            if damped:
                # near C the paper's k-bar (it holds a moving circle; the smooth synthesis's is
                # written for a still one), blended into the damped k3 over eps .. 2 eps out
                far = min(1.0, max(0.0, abs(math.hypot(x, y) - radius_m) / g.eps_m - 1.0))
                if far > 0.0:
                    u3_smooth = self.relative(
                        heading, v_c, lambda th, w: float(rates(smooth(th, w))[2])
                    )
                    u3 = (1.0 - far) * u3 + far * u3_smooth
            u = np.array([u[0], u[1], u3])
        if self._cfg.output.style == "path":
            return _nose_heading_rate(attitude, u), u, float(u[0])
        # ENU yaw rate of the body rates: the z component of R u (for the 2D encodings).
        return float((attitude @ u)[2]), u, None


def _nose_heading_rate(attitude: NDArray[np.float64], u: Vec3) -> float:
    """Heading rate of the nose x = R e1 under body rates u (eq. 2.5: x' = R (u x e1) =
    u3 R e2 - u2 R e3): the course's turn a path carries (not (R u)_z, which mixes in the
    roll rate when the nose is pitched)."""
    x = attitude[:, 0]
    dx = float(u[2]) * attitude[:, 1] - float(u[1]) * attitude[:, 2]
    h2 = float(x[0] * x[0] + x[1] * x[1])
    if h2 < 1e-9:
        return 0.0
    return float(x[0] * dx[1] - x[1] * dx[0]) / h2
