"""The orbit radius policy, ``guidance.radius``.

Issue 6 "Radius"; docs/design.md "Physical limits".

- ``min``: the paper's exact minimum turning radius r_min.
- a number: that radius (config loading refuses one below r_min).
- ``auto``: the smallest flyable radius plus a margin (``smooth``: at least 1.1 r_min). A circle
  carried by a target moving at ground velocity v_t through wind W moves through the air at
  v_t - W; it is flyable at airspeed V only if R >= r_min (1 + |v_t - W| / V)^2, and while the
  target also accelerates by a (a convoy's corner), only if R >= r_min (1 + |v_t - W| / V)^2 /
  (1 - a r_min / V^2) (``flyable_radius_m``; a, across the target's track, is
  ``guidance.radius_target_accel_m_s2``, 0 by default: a corner may then need more turn than the
  airframe has). W is the vehicle's
  ground velocity minus its air velocity, fitted over laps (``estimation/wind.py``: the reported
  airspeed scaled to the true one); |v_t - W| is low-pass filtered (time constant
  ``radius_smoothing_s``), and the radius only moves when the wanted value differs from the
  current one by more than ``radius_hysteresis_m``, so the orbit does not jitter with the
  estimates; it then slews to the new value at ``RADIUS_SLEW_M_S`` instead of jumping.

The wind is estimated whatever the radius choice: the tracker flies every orbit in the
air-mass frame.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.config import SMOOTH_MIN_RADIUS_FRACTION, GuidanceConfig, VehicleConfig
from companion.estimation.wind import WindEstimator
from companion.validation import finite, finite_array

Vec2 = NDArray[np.float64]

RADIUS_SLEW_M_S = 2.0  # auto: how fast the orbit radius moves to a new wanted value


def flyable_radius_m(
    r_min_m: float,
    airspeed_m_s: float,
    relative_speed_m_s: float,
    centre_accel_m_s2: float = 0.0,
) -> float:
    """r_min (1 + v/V)^2 / (1 - a r_min / V^2): the smallest circle flyable, at the turn-rate
    limit V / r_min, around a centre moving at v through the air and accelerating by a across
    its track (a corner at constant speed).

    Held exactly on the circle, the vehicle needs the most turn where it flies against the
    centre (relative speed V + v, centripetal (V + v)^2 / R) while the centre accelerates
    across its track away from the circle's side the vehicle is on: (V + v)^2 / R + a <= V^2 /
    r_min. That is exact at any v for a across the track. An acceleration along the track
    (braking) needs no more while v <= V / 2 and a <= 0.6 V^2 / r_min; beyond, up to 12 % more
    (v = V / 2, a = 0.95 V^2 / r_min). In wind a road's corner is across the ground track, so
    oblique to v_t - W. At a = 0 it is the classic r_min (1 + v/V)^2. ``v`` is capped at V:
    beyond it the centre outruns the vehicle and no circle is flyable; the cap keeps the radius
    finite (4 r_min / (1 - a r_min / V^2)) instead of growing without bound. ``a`` must leave
    room for the turn: a < V^2 / r_min.
    """
    v = min(max(finite("relative_speed_m_s", relative_speed_m_s), 0.0), airspeed_m_s)
    a = finite("centre_accel_m_s2", centre_accel_m_s2)
    room = 1.0 - a * r_min_m / airspeed_m_s**2
    if a < 0.0 or room <= 0.0:
        raise ValueError(
            f"centre_accel_m_s2 must be in [0, V^2 / r_min = {airspeed_m_s**2 / r_min_m:g}) "
            f"m/s^2, got {centre_accel_m_s2!r}"
        )
    return r_min_m * (1.0 + v / airspeed_m_s) ** 2 / room


class RadiusPolicy:
    """Chooses the orbit radius each step; pure (time is handed in)."""

    def __init__(self, guidance: GuidanceConfig, vehicle: VehicleConfig) -> None:
        self._g = guidance
        self._v = vehicle
        self._t_s: float | None = None
        self._target_vel: Vec2 | None = None
        self._speed_m_s: float | None = None  # |v_t - W|, low-passed
        self._wind = WindEstimator(vehicle.airspeed_m_s)
        self._radius_m: float | None = None
        self._moving = False

    @property
    def wind_enu_m_s(self) -> Vec2 | None:
        """The filtered wind estimate (E, N), or None before the first vehicle velocity."""
        return self._wind.wind_enu_m_s

    @property
    def airspeed_scale(self) -> float | None:
        """True / reported airspeed (``WindEstimator.airspeed_scale``)."""
        return self._wind.airspeed_scale

    def reset(self) -> None:
        self._t_s = None
        self._target_vel = None
        self._speed_m_s = None
        self._wind.reset()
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
        if (
            vehicle_vel_enu_m_s is not None
            and vehicle_heading_rad is not None
            and vehicle_airspeed_m_s is not None
        ):
            self._wind.update(t, vehicle_vel_enu_m_s, vehicle_heading_rad, vehicle_airspeed_m_s)
        if self._g.radius == "min":
            return self._v.r_min_m
        if not isinstance(self._g.radius, str):
            return float(self._g.radius)
        dt = 0.0 if self._t_s is None else max(t - self._t_s, 0.0)
        self._t_s = t
        tau = self._g.radius_smoothing_s
        alpha = 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)
        if target_vel_enu_m_s is not None:
            self._target_vel = finite_array("target_vel_enu_m_s", target_vel_enu_m_s)[:2]
        wind = self._wind.wind_enu_m_s
        rel = np.zeros(2)
        if self._target_vel is not None:
            rel = rel + self._target_vel
        if wind is not None:
            rel = rel - wind
        # The speed is filtered, not the velocity: a convoy turning a corner keeps its speed,
        # and a filtered velocity vector would shrink through the turn (to 0.71 of it at a
        # right angle), pulling R in by 8 m at every corner (real ArduPlane SITL, 5.5 m/s).
        speed = float(np.hypot(*rel))
        self._speed_m_s = (
            speed
            if self._speed_m_s is None
            else (self._speed_m_s + alpha * (speed - self._speed_m_s))
        )
        wanted = (
            flyable_radius_m(
                self._v.r_min_m,
                self._v.airspeed_m_s,
                self._speed_m_s,
                self._g.radius_target_accel_m_s2,
            )
            + self._g.radius_margin_m
        )
        if self._g.law == "smooth":  # the smallest circle it flies (smoothed_synthesis)
            wanted = max(wanted, SMOOTH_MIN_RADIUS_FRACTION * self._v.r_min_m)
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
