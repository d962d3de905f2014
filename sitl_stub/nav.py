"""Lateral navigation controllers the emulated autopilots fly with (ENU, metres, seconds).

Each controller turns the true state into a bank demand (rad, > 0 right wing down, the
aviation sense of :mod:`sitl_stub.vehicles`). They are written from the published behaviour of
the firmware, not copied:

- :class:`L1Loiter`: ArduPlane's L1 loiter (Park, Deyst & How's L1 law as AP_L1_Control uses
  it): a capture phase steering at the centre, then a circle phase with centripetal feed-forward
  v_t^2 / rho plus a PD term on the radial error. It has no integral term, so a plane that turns
  less than asked (turn efficiency < 1) settles *outside* its circle: with plane.parm's
  NAVL1_PERIOD (15 s) and the 0.70 efficiency of ArduPlane SITL's plane model, the 64 m that
  ArduPlane makes of 60 m (EAS2TAS^2, autopilot/ardupilot.py) becomes ~79 m (78 m measured in
  real SITL, docs/design.md).
- :func:`goto_bank`: PX4's go-to-point for fixed wing in OFFBOARD: steer the course at the
  point with the bank saturating at the limit, so once over the point it keeps circling it at
  its tightest turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from sitl_stub.vehicles import VehicleTruth, wrap_pi

G_M_S2 = 9.80665
FloatArray = NDArray[np.float64]


def bank_for_left_accel(accel_left_m_s2: float, roll_limit_rad: float) -> float:
    """Coordinated-turn bank for a lateral acceleration (> 0 to the left), clipped to the limit."""
    bank = -math.atan(accel_left_m_s2 / G_M_S2)
    return max(-roll_limit_rad, min(roll_limit_rad, bank))


class Loiter(Protocol):
    """A loiter controller as the autopilots hold one: re-centred in place, a bank per tick."""

    centre_en_m: tuple[float, float]
    radius_m: float
    ccw: bool

    def retarget(self, centre_en_m: tuple[float, float], radius_m: float, ccw: bool) -> None: ...

    def bank(self, truth: VehicleTruth, roll_limit_rad: float, dt_s: float) -> float: ...


@dataclass
class L1Loiter:
    """Loiter on the circle (centre_en_m, radius_m), counter-clockwise if ``ccw``.

    ``period_s`` and ``damping`` are NAVL1_PERIOD and NAVL1_DAMPING (ArduPlane defaults 17, 0.75;
    plane.parm sets the period to 15).
    """

    centre_en_m: tuple[float, float]
    radius_m: float
    ccw: bool = False
    period_s: float = 17.0
    damping: float = 0.75

    def retarget(self, centre_en_m: tuple[float, float], radius_m: float, ccw: bool) -> None:
        """Move the circle (the law keeps no state)."""
        self.centre_en_m = centre_en_m
        self.radius_m = radius_m
        self.ccw = ccw

    def bank(self, truth: VehicleTruth, roll_limit_rad: float, dt_s: float) -> float:
        d = 1.0 if self.ccw else -1.0
        ve, vn = float(truth.vel_enu_m_s[0]), float(truth.vel_enu_m_s[1])
        speed = max(math.hypot(ve, vn), 1.0)
        de = float(truth.pos_enu_m[0]) - self.centre_en_m[0]
        dn = float(truth.pos_enu_m[1]) - self.centre_en_m[1]
        rho = math.hypot(de, dn)
        if rho < 1e-6:
            ue, un = -vn / speed, ve / speed  # over the centre: any outward direction will do
        else:
            ue, un = de / rho, dn / rho
        omega = 2.0 * math.pi / self.period_s
        kx, kv = omega * omega, 2.0 * self.damping * omega
        k_l1 = 4.0 * self.damping * self.damping
        l1_m = self.damping * self.period_s * speed / math.pi
        err = rho - self.radius_m
        v_radial = ve * ue + vn * un  # > 0 moving away from the centre
        v_tangent = d * (ue * vn - un * ve)  # > 0 moving round in the commanded direction
        # Capture: L1 pursuit of the centre, |Nu| <= pi/2 (AP_L1_Control::update_loiter).
        nu = wrap_pi(math.atan2(-un, -ue) - math.atan2(vn, ve))
        nu = max(-0.5 * math.pi, min(0.5 * math.pi, nu))
        acc_cap = k_l1 * speed * speed / l1_m * math.sin(nu)  # > 0 left
        pd = kx * err + kv * v_radial
        if v_radial > 0.0 and v_tangent < 0.0:
            # Moving out and the wrong way round: never steer further into the wrong circulation
            # (AP_L1_Control::update_loiter, ltrackVelCap < 0 && velTangent < 0).
            pd = max(pd, 0.0)
        centripetal = v_tangent * v_tangent / max(0.5 * self.radius_m, rho)
        acc_circ = d * (pd + centripetal)
        acc = acc_cap if err > 0.0 and d * acc_cap < d * acc_circ else acc_circ
        return bank_for_left_accel(acc, roll_limit_rad)


def goto_bank(
    truth: VehicleTruth, point_en_m: tuple[float, float], roll_limit_rad: float, gain: float = 2.0
) -> float:
    """Steer the ground course at a point; the bank saturates at the limit (PX4 OFFBOARD)."""
    de = point_en_m[0] - float(truth.pos_enu_m[0])
    dn = point_en_m[1] - float(truth.pos_enu_m[1])
    ve, vn = float(truth.vel_enu_m_s[0]), float(truth.vel_enu_m_s[1])
    course_err = wrap_pi(math.atan2(dn, de) - math.atan2(vn, ve))  # > 0: point is to the left
    speed = max(math.hypot(ve, vn), 1.0)
    return bank_for_left_accel(gain * speed * course_err, roll_limit_rad)


def course_bank(
    truth: VehicleTruth, course_rad: float, roll_limit_rad: float, gain: float = 2.0
) -> float:
    """Steer the ground course (ENU, from East CCW) to ``course_rad``."""
    ve, vn = float(truth.vel_enu_m_s[0]), float(truth.vel_enu_m_s[1])
    err = wrap_pi(course_rad - math.atan2(vn, ve))
    return bank_for_left_accel(gain * max(math.hypot(ve, vn), 1.0) * err, roll_limit_rad)


def bank_for_turn_rate(turn_rate_left_rad_s: float, airspeed_m_s: float) -> float:
    """phi = atan(V w / g) with the aviation sign (a left turn banks left, phi < 0)."""
    return -math.atan(airspeed_m_s * turn_rate_left_rad_s / G_M_S2)


def max_coordinated_bank_rad(
    airspeed_m_s: float,
    max_turn_rate_rad_s: float,
    body_rate_limits_rad_s: tuple[float, float, float],
    margin: float = 0.8,
) -> float:
    """Largest bank whose level coordinated turn the rigid body of eq. 2.5 can fly.

    A level turn at bank phi turns at w = g tan(phi) / V and needs the body rates R^T (0, 0, w)
    = (0, w sin(phi), w cos(phi)) (FLU, zero pitch). The bank is capped so that w <= V / r_min,
    w <= margin u3_max (also while the roll is still building up) and w sin(phi) <= margin
    u2_max; the margin is left to the roll and pitch correction loops. Past that cap the pitch
    axis saturates, the rotation tilts off the vertical and the aircraft loses height.
    """
    if not (math.isfinite(airspeed_m_s) and airspeed_m_s > 0.0):
        raise ValueError(f"airspeed_m_s must be finite and > 0, got {airspeed_m_s!r}")
    if not 0.0 < margin <= 1.0:
        raise ValueError(f"margin must be in (0, 1], got {margin!r}")
    _, u2_max, u3_max = (float(x) for x in body_rate_limits_rad_s)
    if not (u2_max > 0.0 and u3_max > 0.0 and max_turn_rate_rad_s > 0.0):
        raise ValueError(
            "max_turn_rate_rad_s and body_rate_limits_rad_s must be > 0, got"
            f" {max_turn_rate_rad_s!r}, {body_rate_limits_rad_s!r}"
        )
    w_max = min(max_turn_rate_rad_s, margin * u3_max)
    tan_yaw = w_max * airspeed_m_s / G_M_S2
    # Pitch axis: (g / V) sin(phi) tan(phi) <= c, i.e. s^4 = c^2 (1 - s^2) with s = sin(phi).
    c = margin * u2_max * airspeed_m_s / G_M_S2
    s2 = 0.5 * (math.sqrt(c**4 + 4.0 * c * c) - c * c)
    phi_pitch = math.asin(math.sqrt(min(1.0, s2)))
    return min(math.atan(tan_yaw), phi_pitch)


def climb_pitch_rad(
    truth: VehicleTruth,
    altitude_m: float,
    time_constant_s: float = 5.0,
    max_climb_m_s: float = 2.0,
) -> float:
    """Pitch (= flight-path angle: no vertical wind) closing an altitude error, TECS-like."""
    climb = (altitude_m - float(truth.pos_enu_m[2])) / time_constant_s
    climb = max(-max_climb_m_s, min(max_climb_m_s, climb))
    return math.asin(max(-1.0, min(1.0, climb / max(truth.airspeed_m_s, 1.0))))


def attitude_rates_flu(
    truth: VehicleTruth, bank_rad: float, pitch_rad: float, time_constant_s: float = 0.5
) -> FloatArray:
    """Body rates (FLU) flying a coordinated turn at ``bank_rad`` and holding ``pitch_rad``.

    The feed-forward is the coordinated-turn rate R^T (0, 0, w); roll and pitch errors are
    closed with a first-order loop of ``time_constant_s`` (the MALE model takes rates, eq. 2.5).
    The caller caps the bank to what the body-rate limits allow (:func:`max_coordinated_bank_rad`).
    """
    w_up = -G_M_S2 * math.tan(bank_rad) / max(truth.airspeed_m_s, 1.0)
    r = truth.body_to_enu
    rates = r.T @ np.array([0.0, 0.0, w_up])
    k = 1.0 / time_constant_s
    rates[0] += k * wrap_pi(bank_rad - truth.roll_rad)
    rates[1] -= k * (pitch_rad - truth.pitch_rad)  # nose up is a negative rotation about +y (left)
    return rates


def turn_rate_of_body_rates(truth: VehicleTruth, rates_flu_rad_s: FloatArray) -> float:
    """World-vertical component of a body-rate vector (> 0 turns left)."""
    return float((truth.body_to_enu @ np.asarray(rates_flu_rad_s, dtype=float))[2])
