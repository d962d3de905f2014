"""Vehicle kinematics: HALE Dubins model (eq. 2.1) and MALE rigid body on SO(3) (eq. 2.5).

Frames: world ENU, body FLU, heading from East counter-clockwise (paper's theta). Attitude
angles follow the aviation sense so that they map one to one onto MAVLink ATTITUDE:
``roll_rad`` > 0 is right wing down, ``pitch_rad`` > 0 is nose up, and
body_to_enu = Rz(heading) Ry(-pitch) Rx(roll).

Air-relative kinematics: the air velocity follows the body x axis at the airspeed; the ground
velocity is air velocity + wind. Over a step the wind is held constant, which the HALE model
then integrates exactly (closed-form arcs: a trochoid over ground).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sitl_stub.scenario import G_M_S2, VehicleSpec

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class VehicleTruth:
    """True state of one vehicle at ``t_s`` (simulated seconds since the start)."""

    t_s: float
    pos_enu_m: FloatArray
    vel_enu_m_s: FloatArray  # ground velocity
    air_vel_enu_m_s: FloatArray
    body_to_enu: FloatArray  # 3x3, FLU -> ENU
    roll_rad: float  # > 0 right wing down
    pitch_rad: float  # > 0 nose up
    heading_rad: float  # body x from East, counter-clockwise, in (-pi, pi]
    airspeed_m_s: float
    turn_rate_rad_s: float  # d(heading)/dt, > 0 turns left
    body_rates_flu_rad_s: FloatArray

    @property
    def ground_speed_m_s(self) -> float:
        return float(math.hypot(self.vel_enu_m_s[0], self.vel_enu_m_s[1]))


def wrap_pi(angle_rad: float) -> float:
    """Wrap to (-pi, pi]."""
    a = math.fmod(angle_rad + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def hat(w: FloatArray) -> FloatArray:
    """so(3) matrix of a rate vector: hat(w) v = w x v (eq. 2.5's Omega for w = u)."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _so3_coefficients(angle: float) -> tuple[float, float, float]:
    """sin(a)/a, (1-cos a)/a^2, (a - sin a)/a^3, with series near 0."""
    if angle < 1e-4:
        a2 = angle * angle
        return 1.0 - a2 / 6.0, 0.5 - a2 / 24.0, 1.0 / 6.0 - a2 / 120.0
    s, c = math.sin(angle), math.cos(angle)
    return s / angle, (1.0 - c) / angle**2, (angle - s) / angle**3


def expm_so3(phi: FloatArray) -> FloatArray:
    """Exponential map so(3) -> SO(3) (Rodrigues): exp(hat(phi))."""
    a, b, _ = _so3_coefficients(float(np.linalg.norm(phi)))
    k = hat(phi)
    return np.eye(3) + a * k + b * (k @ k)


def so3_integral(phi: FloatArray) -> FloatArray:
    """(1/h) integral_0^h exp(s hat(phi)/h) ds: the mean rotation over a step (left Jacobian)."""
    _, b, c = _so3_coefficients(float(np.linalg.norm(phi)))
    k = hat(phi)
    return np.eye(3) + b * k + c * (k @ k)


def attitude_matrix(heading_rad: float, pitch_rad: float, roll_rad: float) -> FloatArray:
    """body_to_enu = Rz(heading) Ry(-pitch) Rx(roll), FLU -> ENU."""
    ch, sh = math.cos(heading_rad), math.sin(heading_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    # Rows of Ry(-pitch) Rx(roll), then rotated by Rz(heading).
    a = (cp, -sp * sr, -sp * cr)
    b = (0.0, cr, -sr)
    return np.array(
        [
            [ch * a[0] - sh * b[0], ch * a[1] - sh * b[1], ch * a[2] - sh * b[2]],
            [sh * a[0] + ch * b[0], sh * a[1] + ch * b[1], sh * a[2] + ch * b[2]],
            [sp, cp * sr, cp * cr],
        ]
    )


def euler_from_matrix(r: FloatArray) -> tuple[float, float, float]:
    """(heading, pitch, roll) of body_to_enu = Rz(heading) Ry(-pitch) Rx(roll)."""
    pitch = math.asin(max(-1.0, min(1.0, float(r[2, 0]))))
    roll = math.atan2(float(r[2, 1]), float(r[2, 2]))
    heading = math.atan2(float(r[1, 0]), float(r[0, 0]))
    return wrap_pi(heading), pitch, roll


def _check_step(dt_s: float, wind_enu_m_s: FloatArray) -> FloatArray:
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise ValueError(f"dt_s must be finite and > 0, got {dt_s!r}")
    wind = np.asarray(wind_enu_m_s, dtype=float)
    if wind.shape != (3,) or not np.all(np.isfinite(wind)):
        raise ValueError(f"wind_enu_m_s must be 3 finite numbers, got {wind_enu_m_s!r}")
    return wind


class HaleVehicle:
    """Dubins vehicle, eq. 2.1, at constant altitude and airspeed V.

    Bank command (rad, > 0 right wing down, clipped to roll_limit_deg) -> first-order lag
    (time constant bank_lag_s, exact) -> turn rate -eff g tan(bank) / V clipped to
    +-V / r_min -> exact circular arc of the air-relative path, plus wind * dt. While the bank
    is still settling, the step's arc uses the Simpson mean of the turn rate over the step
    (exact once the bank has settled, and always without lag).
    """

    def __init__(self, spec: VehicleSpec) -> None:
        if spec.model != "hale":
            raise ValueError(f"HaleVehicle needs model 'hale', got {spec.model!r}")
        self.spec = spec
        self._t_s = 0.0
        self._pos = np.array(spec.start_enu_m, dtype=float)
        self._heading = wrap_pi(math.radians(spec.heading_deg))
        self._bank = 0.0
        self._bank_rate = 0.0
        self._turn_rate = 0.0
        self._wind = np.zeros(3)
        self._roll_limit = math.radians(spec.roll_limit_deg)

    def turn_rate_for_bank(self, bank_rad: float) -> float:
        """Coordinated turn, scaled by the turn efficiency, limited to V / r_min."""
        v = self.spec.airspeed_m_s
        w = -self.spec.turn_efficiency * G_M_S2 * math.tan(bank_rad) / v
        u_max = self.spec.max_turn_rate_rad_s
        return max(-u_max, min(u_max, w))

    def step(self, dt_s: float, wind_enu_m_s: FloatArray, *, bank_cmd_rad: float) -> None:
        """Advance by ``dt_s`` with the wind held constant over the step."""
        wind = _check_step(dt_s, wind_enu_m_s)
        if not math.isfinite(bank_cmd_rad):
            raise ValueError(f"bank_cmd_rad must be finite, got {bank_cmd_rad!r}")
        cmd = max(-self._roll_limit, min(self._roll_limit, bank_cmd_rad))
        b0 = self._bank
        tau = self.spec.bank_lag_s
        if tau > 0.0:
            # phi(t) = cmd + (phi0 - cmd) exp(-t / tau): exact first-order response.
            def bank_at(t: float) -> float:
                return cmd + (b0 - cmd) * math.exp(-t / tau)

            b1 = bank_at(dt_s)
            # Mean turn rate over the step (Simpson on the exact bank history).
            w = (
                self.turn_rate_for_bank(b0)
                + 4.0 * self.turn_rate_for_bank(bank_at(0.5 * dt_s))
                + self.turn_rate_for_bank(b1)
            ) / 6.0
        else:
            b1 = cmd
            w = self.turn_rate_for_bank(cmd)
        half = 0.5 * w * dt_s
        # Exact arc: integral of V (cos, sin)(psi0 + w s) ds = V dt sinc(w dt/2) (cos, sin)(mid).
        sinc = math.sin(half) / half if abs(half) > 1e-6 else 1.0 - half * half / 6.0
        chord = self.spec.airspeed_m_s * dt_s * sinc
        mid = self._heading + half
        self._pos[0] += chord * math.cos(mid) + wind[0] * dt_s
        self._pos[1] += chord * math.sin(mid) + wind[1] * dt_s
        self._heading = wrap_pi(self._heading + w * dt_s)
        self._bank_rate = (b1 - b0) / dt_s
        self._bank = b1
        self._turn_rate = w
        self._wind = wind
        self._t_s += dt_s

    def truth(self) -> VehicleTruth:
        v = self.spec.airspeed_m_s
        air = np.array([v * math.cos(self._heading), v * math.sin(self._heading), 0.0])
        ground = air + np.array([self._wind[0], self._wind[1], 0.0])
        r = attitude_matrix(self._heading, 0.0, self._bank)
        # Body rates of a level turn: R^T (0, 0, turn rate) plus the roll rate.
        rates = r[2, :] * self._turn_rate
        rates[0] += self._bank_rate
        return VehicleTruth(
            t_s=self._t_s,
            pos_enu_m=self._pos.copy(),
            vel_enu_m_s=ground,
            air_vel_enu_m_s=air,
            body_to_enu=r,
            roll_rad=self._bank,
            pitch_rad=0.0,
            heading_rad=self._heading,
            airspeed_m_s=v,
            turn_rate_rad_s=self._turn_rate,
            body_rates_flu_rad_s=rates,
        )


class MaleVehicle:
    """Rigid body of eq. 2.5: X' = R (V, 0, 0) + wind, R' = R hat(u), u clipped per axis.

    Body rates are held constant over a step, so R(t+h) = R exp(h hat(u)) and the position
    integral R (integral of exp) (V, 0, 0) are exact for that step.
    """

    def __init__(self, spec: VehicleSpec) -> None:
        if spec.model != "male":
            raise ValueError(f"MaleVehicle needs model 'male', got {spec.model!r}")
        self.spec = spec
        self._t_s = 0.0
        self._pos = np.array(spec.start_enu_m, dtype=float)
        self._r = attitude_matrix(math.radians(spec.heading_deg), 0.0, 0.0)
        self._rates = np.zeros(3)
        self._wind = np.zeros(3)
        self._limits = np.array(spec.body_rate_limits_rad_s, dtype=float)

    def step(
        self, dt_s: float, wind_enu_m_s: FloatArray, *, body_rates_cmd_flu_rad_s: FloatArray
    ) -> None:
        """Advance by ``dt_s``; rates (p, q, r) in FLU rad/s, clipped to the per-axis limits."""
        wind = _check_step(dt_s, wind_enu_m_s)
        u = np.asarray(body_rates_cmd_flu_rad_s, dtype=float)
        if u.shape != (3,) or not np.all(np.isfinite(u)):
            raise ValueError(
                "body_rates_cmd_flu_rad_s must be 3 finite numbers,"
                f" got {body_rates_cmd_flu_rad_s!r}"
            )
        u = np.clip(u, -self._limits, self._limits)
        phi = u * dt_s
        v_body = np.array([self.spec.airspeed_m_s, 0.0, 0.0])
        self._pos += self._r @ (so3_integral(phi) @ v_body) * dt_s + wind * dt_s
        self._r = self._r @ expm_so3(phi)
        self._rates = u
        self._wind = wind
        self._t_s += dt_s

    def truth(self) -> VehicleTruth:
        heading, pitch, roll = euler_from_matrix(self._r)
        air = self._r[:, 0] * self.spec.airspeed_m_s
        # Heading rate from the body rates: d/dt atan2(R10, R00) with R' = R hat(u).
        rdot = self._r @ hat(self._rates)
        den = self._r[0, 0] ** 2 + self._r[1, 0] ** 2
        turn_rate = (
            float(self._r[0, 0] * rdot[1, 0] - self._r[1, 0] * rdot[0, 0]) / den
            if den > 1e-12
            else 0.0
        )
        return VehicleTruth(
            t_s=self._t_s,
            pos_enu_m=self._pos.copy(),
            vel_enu_m_s=air + self._wind,
            air_vel_enu_m_s=air,
            body_to_enu=self._r.copy(),
            roll_rad=roll,
            pitch_rad=pitch,
            heading_rad=heading,
            airspeed_m_s=self.spec.airspeed_m_s,
            turn_rate_rad_s=turn_rate,
            body_rates_flu_rad_s=self._rates.copy(),
        )


def make_vehicle(spec: VehicleSpec) -> HaleVehicle | MaleVehicle:
    """The kinematic model named by ``spec.model``."""
    if spec.model == "hale":
        return HaleVehicle(spec)
    if spec.model == "male":
        return MaleVehicle(spec)
    raise ValueError(f"spec.model must be 'hale' or 'male', got {spec.model!r}")
