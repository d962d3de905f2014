"""The orbit radius policy, ``guidance.radius``.

Issue 6 "Radius"; docs/design.md "Physical limits".

- ``min``: the paper's exact minimum turning radius r_min.
- a number: that radius (config loading refuses one below r_min).
- ``auto``: the smallest flyable radius plus a margin. A circle carried by a target moving at
  ground velocity v_t through wind W moves through the air at v_t - W; it is flyable at airspeed
  V only if R >= r_min (1 + |v_t - W| / V)^2. W is estimated from the vehicle's ground velocity
  minus its air velocity (airspeed along the air-relative heading). Both velocities are low-pass
  filtered (time constant ``radius_smoothing_s``) and the radius only moves when the wanted value
  differs from the current one by more than ``radius_hysteresis_m``, so the orbit does not jitter
  with the estimate; it then slews to the new value at ``RADIUS_SLEW_M_S`` instead of jumping.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.config import GuidanceConfig, VehicleConfig
from companion.validation import finite, finite_array

Vec2 = NDArray[np.float64]

RADIUS_SLEW_M_S = 2.0  # auto: how fast the orbit radius moves to a new wanted value


def flyable_radius_m(r_min_m: float, airspeed_m_s: float, relative_speed_m_s: float) -> float:
    """r_min (1 + v/V)^2: the smallest circle flyable around a centre moving at v through the air.

    ``v`` is capped at V: beyond it the centre outruns the vehicle and no circle is flyable; the
    cap keeps the radius finite (4 r_min) instead of growing without bound.
    """
    v = min(max(finite("relative_speed_m_s", relative_speed_m_s), 0.0), airspeed_m_s)
    return r_min_m * (1.0 + v / airspeed_m_s) ** 2


class RadiusPolicy:
    """Chooses the orbit radius each step; pure (time is handed in)."""

    def __init__(self, guidance: GuidanceConfig, vehicle: VehicleConfig) -> None:
        self._g = guidance
        self._v = vehicle
        self._t_s: float | None = None
        self._target_vel: Vec2 | None = None
        self._wind: Vec2 | None = None
        self._radius_m: float | None = None
        self._moving = False

    @property
    def wind_enu_m_s(self) -> Vec2 | None:
        """The filtered wind estimate (E, N), or None before the first vehicle velocity."""
        return None if self._wind is None else self._wind.copy()

    def reset(self) -> None:
        self._t_s = None
        self._target_vel = None
        self._wind = None
        self._radius_m = None
        self._moving = False

    def update(
        self,
        t_s: float,
        target_vel_enu_m_s: ArrayLike | None,
        vehicle_vel_enu_m_s: ArrayLike | None = None,
        vehicle_heading_rad: float | None = None,
        vehicle_airspeed_m_s: float | None = None,
    ) -> float:
        """The radius to fly at ``t_s`` (m). Unknown inputs (None) keep their last estimate."""
        t = finite("t_s", t_s)
        if self._g.radius == "min":
            return self._v.r_min_m
        if not isinstance(self._g.radius, str):
            return float(self._g.radius)
        dt = 0.0 if self._t_s is None else max(t - self._t_s, 0.0)
        self._t_s = t
        tau = self._g.radius_smoothing_s
        alpha = 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)
        if target_vel_enu_m_s is not None:
            vt = finite_array("target_vel_enu_m_s", target_vel_enu_m_s)[:2]
            self._target_vel = _blend(self._target_vel, vt, alpha)
        if (
            vehicle_vel_enu_m_s is not None
            and vehicle_heading_rad is not None
            and vehicle_airspeed_m_s is not None
        ):
            vg = finite_array("vehicle_vel_enu_m_s", vehicle_vel_enu_m_s)[:2]
            th = finite("vehicle_heading_rad", vehicle_heading_rad)
            va = finite("vehicle_airspeed_m_s", vehicle_airspeed_m_s)
            w = vg - va * np.array([math.cos(th), math.sin(th)])
            self._wind = _blend(self._wind, w, alpha)
        rel = np.zeros(2)
        if self._target_vel is not None:
            rel = rel + self._target_vel
        if self._wind is not None:
            rel = rel - self._wind
        wanted = (
            flyable_radius_m(self._v.r_min_m, self._v.airspeed_m_s, float(np.hypot(*rel)))
            + self._g.radius_margin_m
        )
        if self._radius_m is None:
            self._radius_m = wanted
        elif self._moving or abs(wanted - self._radius_m) > self._g.radius_hysteresis_m:
            # Slew, not jump: a step in R is a step in radial error the orbit must recover from.
            step = RADIUS_SLEW_M_S * dt
            if abs(wanted - self._radius_m) <= step:
                self._radius_m, self._moving = wanted, False
            else:
                self._radius_m += math.copysign(step, wanted - self._radius_m)
                self._moving = True
        return self._radius_m


def _blend(old: Vec2 | None, new: Vec2, alpha: float) -> Vec2:
    if old is None:
        return new.copy()
    return old + alpha * (new - old)
