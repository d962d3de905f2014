"""Vehicle kinematics: HALE Dubins model (eq. 2.1) and MALE rigid body on SO(3) (eq. 2.5).

Frames: world ENU, body FLU, heading from East counter-clockwise (paper's theta). Attitude
angles follow the aviation sense so that they map one to one onto MAVLink ATTITUDE:
``roll_rad`` > 0 is right wing down, ``pitch_rad`` > 0 is nose up, and
body_to_enu = Rz(heading) Ry(-pitch) Rx(roll).

Air-relative kinematics: the air velocity follows the body x axis at the airspeed; the ground
velocity is air velocity + wind. Over a step the wind is held constant, which the HALE model
then integrates exactly (closed-form arcs: a trochoid over ground).

The HALE airframe also has a longitudinal state (height, airspeed) and a rudder, for what
ArduPlane does with forced attitudes (:class:`HaleInputs`, :class:`HaleVehicle`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from sitl_stub.scenario import G_M_S2, VehicleSpec

FloatArray = NDArray[np.float64]

# HALE airframe constants (calibration in HaleVehicle's docstring).
TRIM_PITCH_DEG = 2.5  # level-flight pitch at the trim airspeed, wings level
SLIP_AT_FULL_RUDDER_DEG = 10.0  # sideslip of a full rudder deflection
RUDDER_CANCELS_BANK_DEG = 39.0  # full rudder against this bank leaves no turn (trim airspeed)
RUDDER_DRAG_G = 0.1  # extra drag / weight of a full rudder deflection at the trim airspeed
LIFT_TO_DRAG = 10.0  # drag / weight = 1 / L/D at the trim airspeed (idle glide sink V / 10)
CLIMB_MAX_M_S = 5.0  # TECS_CLMB_MAX: climb rate at full throttle and trim airspeed
SINK_MAX_M_S = 5.0  # TECS_SINK_MAX
TECS_TIME_CONST_S = 5.0  # TECS_TIME_CONST: height and energy errors close with it
MIN_AIRSPEED_FRACTION = 0.25  # numerical floor of the airspeed (no stall is modelled)


@dataclass(frozen=True)
class HaleInputs:
    """What the autopilot asks of a HALE airframe besides the bank (ENU up, SI units).

    ``altitude_m``: TECS's height demand; None keeps the one it last had (at first the start
    height). ``pitch_rad``: a forced pitch (> 0 nose up); None lets TECS fly the pitch.
    ``rudder``: a forced rudder deflection in [-1, 1], > 0 yaws the nose right; 0 is the
    coordinated turn. ``throttle``: a forced throttle in [0, 1]; None is TECS's throttle.
    """

    altitude_m: float | None = None
    pitch_rad: float | None = None
    rudder: float = 0.0
    throttle: float | None = None

    def check(self) -> None:
        for name in ("altitude_m", "pitch_rad", "throttle"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise ValueError(f"HaleInputs.{name} must be finite or None, got {value!r}")
        if not (math.isfinite(self.rudder) and -1.0 <= self.rudder <= 1.0):
            raise ValueError(f"HaleInputs.rudder must be in [-1, 1], got {self.rudder!r}")
        if self.throttle is not None and not 0.0 <= self.throttle <= 1.0:
            raise ValueError(f"HaleInputs.throttle must be in [0, 1], got {self.throttle!r}")


class InputPort:
    """A HALE airframe's input register: the autopilot leaves its :class:`HaleInputs` here in
    its update (reached through :attr:`VehicleTruth.input_port`), the model reads them at its
    next step. The simulation loop hands the model only the bank."""

    __slots__ = ("inputs",)

    def __init__(self) -> None:
        self.inputs = HaleInputs()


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
    # HALE only: where the autopilot leaves the airframe's other inputs (not part of the state).
    input_port: InputPort | None = field(default=None, compare=False, repr=False)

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


def bank_response(b0: float, cmd: float, t_s: float, tau_s: float, rate_max: float) -> float:
    """The bank ``t_s`` after ``b0`` under a held command ``cmd``: a first-order lag (time
    constant ``tau_s``) whose rate is at most ``rate_max`` rad/s (inf: none), exactly.

    ArduPlane's roll loop (AP_RollController): the bank error over RLL2SRV_TCONST is the
    demanded roll rate, limited to RLL2SRV_RMAX. Far from the command it slews at the limit,
    within rate_max tau of it the lag takes over. ``rate_max`` > 0."""
    if not rate_max > 0.0:
        raise ValueError(f"rate_max must be > 0 (inf: no limit), got {rate_max!r}")
    err = cmd - b0
    sign = 1.0 if err >= 0.0 else -1.0
    if t_s <= 0.0:
        return b0
    if tau_s <= 0.0:
        return b0 + sign * min(abs(err), rate_max * t_s)
    slew_s = (abs(err) - rate_max * tau_s) / rate_max if math.isfinite(rate_max) else 0.0
    if slew_s > 0.0:
        if t_s <= slew_s:
            return b0 + sign * rate_max * t_s
        return cmd - sign * rate_max * tau_s * math.exp(-(t_s - slew_s) / tau_s)
    return cmd - err * math.exp(-t_s / tau_s)


class HaleVehicle:
    """Dubins vehicle, eq. 2.1, with a longitudinal state (height h, airspeed V) and a rudder.

    Horizontal (eq. 2.1): bank command (rad, > 0 right wing down, clipped to roll_limit_deg) ->
    a dead time of bank_delay_s (whole physics steps) -> first-order lag (time constant
    bank_lag_s) slewing at most bank_rate_max_deg_s (``bank_response``, exact) -> turn rate
    -(eff g tan(bank) + a_r delta (V / V_t)^2) / V clipped to +-V / r_min -> exact circular
    arc of the horizontal air path (speed V cos(gamma)), plus wind * dt. While the bank is
    still settling the step's arc uses the Simpson mean of the turn rate over the step (exact
    once settled, and without lag).
    With nothing longitudinal moving (h at TECS's demand, V = V_t the trim airspeed, rudder 0,
    pitch not forced) this is the constant-speed level model, arcs exact.

    Rudder (ArduPlane's forced yaw, Plane::calc_nav_yaw_coordinated: commanded_rudder =
    forced_rpy_cd.z, +-4500 full scale; delta = clip(yaw_cd / 4500, -1, 1), > 0 nose right):
    a side acceleration a_r delta (V / V_t)^2 that adds to the turn (skid) or cancels it (slip),
    with a_r = eff g tan(RUDDER_CANCELS_BANK_DEG): a full rudder against a 39 deg bank leaves no
    turn at the trim airspeed, as real ArduPlane SITL flew it ("banked 39 degrees and flew a
    straight line"). With the current heading sent as the yaw the rudder turns the aircraft
    until the NED yaw reaches +-180 deg (due south), where it flips sign and cancels the bank on
    each side: a straight line. The rudder's sideslip (SLIP_AT_FULL_RUDDER_DEG delta) tilts the
    flight path by beta delta sin(bank) (climbs in a skid, sinks in a slip, the pitch held) and
    its drag RUDDER_DRAG_G delta^2 (V / V_t)^2 (times the weight) costs energy.

    Longitudinal, E = h + V^2 / (2 g) the specific energy (m), dot(E) its rate (m/s):

    - TECS flies the pitch (``HaleInputs.pitch_rad`` None): it closes the energy balance
      B = h - V^2 / (2 g) (TECS_SPDWEIGHT 1) while the throttle closes E: h' = (dot(E) +
      (B* - B) / tau) / 2, limited to SINK_MAX / CLIMB_MAX, tau = TECS_TIME_CONST_S, h* =
      ``HaleInputs.altitude_m``, B* = h* - V_t^2 / (2 g). With TECS's throttle too (unsaturated)
      this is h' = (h* - h) / tau with V -> V_t at the same rate: first-order returns.
    - Forced pitch theta: h' = V sin(gamma), gamma = theta - theta_t (V_t / V)^2 / cos(bank) +
      beta delta sin(bank). theta_t = TRIM_PITCH_DEG is the pitch of level flight at the trim
      airspeed (the angle of attack that carries the weight; it grows as 1 / V^2 and with the
      load factor of the bank), so a forced pitch of 0 sinks: ModeGuided::update replaces
      TECS's pitch by the forced one and nothing holds the height.
    - Throttle: dot(E) = P_T - P_D - P_R (specific powers, m/s): parasitic drag P_D = (V_t /
      LIFT_TO_DRAG) (V / V_t)^3, rudder drag P_R, full throttle P_T = V_t / LIFT_TO_DRAG +
      CLIMB_MAX. TECS's throttle holds the total energy: dot(E) = (E* - E) / tau within what the
      throttle can give (0 .. full), E* = h* + V_t^2 / (2 g); a forced throttle T gives P_T = T
      times full throttle. V' = g (dot(E) - h') / V (kept >= MIN_AIRSPEED_FRACTION V_t; no stall).

    So with TECS in charge h and V return to h* and V_t (the trim airspeed), as real SITL held
    them (+-1 m); with the pitch forced, the energy TECS's throttle holds is traded between
    height and airspeed by the forced pitch, and a saturated rudder adds slip and drag. The
    attitude's pitch is the flight-path angle gamma (body x on the air velocity: the angle of
    attack is not in the attitude). Integrated with the midpoint rule per step (bank and inputs
    as above), exact at the fixed point.

    Calibration against real ArduPlane SITL (22 m/s, turn efficiency 0.75), qualitative: with
    0x47 and the heading in q (roll 39 deg, pitch 0, full rudder against the bank at the wrap)
    the stub flies straight and, once due south, sinks 2.8 m/s at ~29 m/s (30 deg of bank: 1.9 m/s
    at 28 m/s; real: straight, 11 m lower after 360 s: the stub overstates the sink by far, see
    the README); with roll 30 deg, pitch 0 and a yaw of 170 deg
    (full rudder with the bank: a skid) it climbs ~10 m and slows to ~17 m/s (real: +23 m,
    8.3 m/s); with only the roll forced (0xC6) it turns at eff g tan(bank) / V and holds h, V.
    """

    def __init__(self, spec: VehicleSpec) -> None:
        if spec.model != "hale":
            raise ValueError(f"HaleVehicle needs model 'hale', got {spec.model!r}")
        self.spec = spec
        self._t_s = 0.0
        self._pos = np.array(spec.start_enu_m, dtype=float)
        self._heading = wrap_pi(math.radians(spec.heading_deg))
        self._bank = 0.0
        self._bank_cmds: deque[float] = deque()  # the dead time's commands, oldest first
        self._bank_rate = 0.0
        self._turn_rate = 0.0
        self._wind = np.zeros(3)
        self._roll_limit = math.radians(spec.roll_limit_deg)
        rate_deg_s = spec.bank_rate_max_deg_s
        self._bank_rate_max = math.radians(rate_deg_s) if rate_deg_s > 0.0 else math.inf
        self._airspeed = float(spec.airspeed_m_s)
        self._climb = 0.0  # mean vertical speed over the last step
        self._altitude_target = float(spec.start_enu_m[2])  # TECS's last height demand
        self.input_port = InputPort()
        v_t = spec.airspeed_m_s
        self._rudder_accel = (
            spec.turn_efficiency * G_M_S2 * math.tan(math.radians(RUDDER_CANCELS_BANK_DEG))
        )
        self._drag_power = v_t / LIFT_TO_DRAG  # P_D at the trim airspeed
        self._full_power = self._drag_power + CLIMB_MAX_M_S
        self._eff = spec.turn_efficiency
        self._faults: dict[str, float] = {}
        self._stuck_bank: float | None = None

    def set_faults(self, faults: dict[str, float]) -> None:
        """Airframe faults in force (scenario ``faults.vehicle_faults``): ``roll_reversed`` (the
        bank flown is minus the demand), ``roll_stuck`` (the bank stays at ``value`` rad, or
        where it was when the fault began if NaN), ``thrust_loss`` (full throttle gives
        ``value`` of its power), ``turn_efficiency`` (it turns at ``value`` g tan(bank) / V),
        ``attitude_setpoint_nan`` (the attitude loop has no setpoint: the bank stays where it
        was, as real PX4's kept its HOLD bank)."""
        stuck_now = "roll_stuck" in faults or "attitude_setpoint_nan" in faults
        if stuck_now and self._stuck_bank is None:
            stuck = faults.get("roll_stuck", math.nan)
            self._stuck_bank = self._bank if math.isnan(stuck) else stuck
        elif not stuck_now:
            self._stuck_bank = None
        self._eff = faults.get("turn_efficiency", self.spec.turn_efficiency)
        self._faults = faults

    def turn_rate_for_bank(
        self, bank_rad: float, airspeed_m_s: float | None = None, rudder: float = 0.0
    ) -> float:
        """Coordinated turn scaled by the turn efficiency, plus the rudder's side acceleration,
        limited to V / r_min (> 0 turns left; ``airspeed_m_s`` None: the trim airspeed)."""
        v = self.spec.airspeed_m_s if airspeed_m_s is None else airspeed_m_s
        accel = self._eff * G_M_S2 * math.tan(bank_rad)
        if rudder != 0.0:
            accel += self._rudder_accel * rudder * (v / self.spec.airspeed_m_s) ** 2
        w = -accel / v
        u_max = v / self.spec.r_min_m
        return max(-u_max, min(u_max, w))

    def _longitudinal_rates(
        self, h: float, v: float, bank: float, inputs: HaleInputs, h_star: float
    ) -> tuple[float, float]:
        """(h', V') of the model in the docstring."""
        v_t = self.spec.airspeed_m_s
        delta = inputs.rudder
        ratio = v / v_t
        drag = self._drag_power * ratio**3
        if delta != 0.0:
            drag += RUDDER_DRAG_G * delta * delta * v * ratio * ratio
        height_error = h_star - h
        kinetic_error = (v_t * v_t - v * v) / (2.0 * G_M_S2)
        full_power = self._full_power * self._faults.get("thrust_loss", 1.0)
        if inputs.throttle is None:
            e_dot = (height_error + kinetic_error) / TECS_TIME_CONST_S
            e_dot = max(-drag, min(full_power - drag, e_dot))
        else:
            e_dot = inputs.throttle * full_power - drag
        if inputs.pitch_rad is None:
            b_dot = (height_error - kinetic_error) / TECS_TIME_CONST_S
            h_dot = max(-SINK_MAX_M_S, min(CLIMB_MAX_M_S, 0.5 * (e_dot + b_dot)))
        else:
            trim = math.radians(TRIM_PITCH_DEG) / (ratio * ratio * math.cos(bank))
            gamma = inputs.pitch_rad - trim
            if delta != 0.0:
                gamma += math.radians(SLIP_AT_FULL_RUDDER_DEG) * delta * math.sin(bank)
            h_dot = v * math.sin(max(-0.5 * math.pi, min(0.5 * math.pi, gamma)))
        return h_dot, G_M_S2 * (e_dot - h_dot) / v

    def step(
        self,
        dt_s: float,
        wind_enu_m_s: FloatArray,
        *,
        bank_cmd_rad: float,
        inputs: HaleInputs | None = None,
    ) -> None:
        """Advance by ``dt_s`` with the wind held constant over the step.

        ``inputs`` None: the ones the autopilot left in :attr:`input_port`.
        """
        wind = _check_step(dt_s, wind_enu_m_s)
        if not math.isfinite(bank_cmd_rad):
            raise ValueError(f"bank_cmd_rad must be finite, got {bank_cmd_rad!r}")
        if inputs is None:
            inputs = self.input_port.inputs
        inputs.check()
        if inputs.altitude_m is not None:
            self._altitude_target = inputs.altitude_m
        h_star = self._altitude_target
        if "roll_reversed" in self._faults:
            bank_cmd_rad = -bank_cmd_rad
        if self._stuck_bank is not None:
            bank_cmd_rad = self._stuck_bank
        cmd = max(-self._roll_limit, min(self._roll_limit, bank_cmd_rad))
        if self.spec.bank_delay_s > 0.0:
            self._bank_cmds.append(cmd)
            steps = round(self.spec.bank_delay_s / dt_s)
            cmd = self._bank_cmds[0] if len(self._bank_cmds) > steps else self._bank
            while len(self._bank_cmds) > steps:
                self._bank_cmds.popleft()
        b0 = self._bank
        tau = self.spec.bank_lag_s
        lagged = tau > 0.0 or self.spec.bank_rate_max_deg_s > 0.0
        if lagged:
            b_mid = bank_response(b0, cmd, 0.5 * dt_s, tau, self._bank_rate_max)
            b1 = bank_response(b0, cmd, dt_s, tau, self._bank_rate_max)
        else:
            b_mid = b1 = cmd
        # Longitudinal: midpoint rule (a fixed point stays exactly where it is).
        h0, v0 = float(self._pos[2]), self._airspeed
        k1h, k1v = self._longitudinal_rates(h0, v0, b0, inputs, h_star)
        hm = h0 + 0.5 * dt_s * k1h
        vm = max(MIN_AIRSPEED_FRACTION * self.spec.airspeed_m_s, v0 + 0.5 * dt_s * k1v)
        k2h, k2v = self._longitudinal_rates(hm, vm, b_mid, inputs, h_star)
        h1 = h0 + dt_s * k2h
        v1 = max(MIN_AIRSPEED_FRACTION * self.spec.airspeed_m_s, v0 + dt_s * k2v)
        v_mid = 0.5 * (v0 + v1)
        delta = inputs.rudder
        if lagged:
            # Mean turn rate over the step (Simpson on the exact bank history).
            w = (
                self.turn_rate_for_bank(b0, v_mid, delta)
                + 4.0 * self.turn_rate_for_bank(b_mid, v_mid, delta)
                + self.turn_rate_for_bank(b1, v_mid, delta)
            ) / 6.0
        else:
            w = self.turn_rate_for_bank(cmd, v_mid, delta)
        climb = (h1 - h0) / dt_s
        # Mean horizontal air speed over the step (V exactly when level at constant speed).
        v_h = v_mid if climb == 0.0 else math.sqrt(max(0.0, v_mid * v_mid - climb * climb))
        half = 0.5 * w * dt_s
        # Exact arc: integral of V (cos, sin)(psi0 + w s) ds = V dt sinc(w dt/2) (cos, sin)(mid).
        sinc = math.sin(half) / half if abs(half) > 1e-6 else 1.0 - half * half / 6.0
        chord = v_h * dt_s * sinc
        mid = self._heading + half
        self._pos[0] += chord * math.cos(mid) + wind[0] * dt_s
        self._pos[1] += chord * math.sin(mid) + wind[1] * dt_s
        self._pos[2] = h1
        self._heading = wrap_pi(self._heading + w * dt_s)
        self._bank_rate = (b1 - b0) / dt_s
        self._bank = b1
        self._turn_rate = w
        self._airspeed = v1
        self._climb = climb
        self._wind = wind
        self._t_s += dt_s

    def truth(self) -> VehicleTruth:
        v = self._airspeed
        climb = max(-v, min(v, self._climb))
        gamma = math.asin(climb / v) if climb != 0.0 else 0.0
        v_h = v * math.cos(gamma)
        air = np.array([v_h * math.cos(self._heading), v_h * math.sin(self._heading), climb])
        ground = air + np.array([self._wind[0], self._wind[1], 0.0])
        r = attitude_matrix(self._heading, gamma, self._bank)
        # Body rates of a turn: R^T (0, 0, turn rate) plus the roll rate.
        rates = r[2, :] * self._turn_rate
        rates[0] += self._bank_rate
        return VehicleTruth(
            t_s=self._t_s,
            pos_enu_m=self._pos.copy(),
            vel_enu_m_s=ground,
            air_vel_enu_m_s=air,
            body_to_enu=r,
            roll_rad=self._bank,
            pitch_rad=gamma,
            heading_rad=self._heading,
            airspeed_m_s=v,
            turn_rate_rad_s=self._turn_rate,
            body_rates_flu_rad_s=rates,
            input_port=self.input_port,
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
