"""PX4 v1.16's fixed-wing path following for offboard PATH setpoints (release/1.16, b67c65bfe6).

A port, function by function, of what FW_POSCTRL_MODE_AUTO_PATH runs, so that the ``px4``
profile flies a position + velocity + acceleration setpoint the way the firmware does:

- :func:`offboard_loiter_radius_m`: FixedwingPositionControl.cpp ``Run()``, the offboard
  ``trajectory_setpoint`` branch: ``loiter_radius = direction |v|^2 / |a_n|`` with
  ``direction = -v_hat.cross(a_n_hat)``, copied with its sign. For a turn to the right (a_n to
  the right of v) this gives ``loiter_radius < 0``, i.e. the curvature navigateLoiter gives a
  *left* (counter-clockwise) circle: the feed-forward turns the other way.
- :func:`path_curvature`: ``control_auto_path``: ``1 / loiter_radius`` if finite, else 0.
- :class:`Npfg`: src/lib/npfg/npfg.cpp ``NPFG::guideToPath`` and every helper it calls
  (adaptPeriod, pGain, timeConst, trackErrorBound, normalizedTrackError, lookAheadAngle,
  trackProximity, bearingVec, bearingFeasibility, minGroundSpeed, refAirVelocity,
  lateralAccel, lateralAccelFF, updateRollSetpoint), with the parameter defaults of
  fw_path_navigation_params.c. Nothing of the wind handling is dropped.
- :meth:`Npfg.navigate_path_tangent`: ``FixedwingPositionControl::navigatePathTangent``.
- :meth:`Npfg.navigate_loiter`: ``FixedwingPositionControl::navigateLoiter``, which
  ``control_auto_loiter`` (HOLD, and MAV_CMD_DO_ORBIT's re-centred loiter) runs.
- :class:`RollSlewRate`: ``Run()``'s roll slew (FW_PN_R_SLEW_MAX, lib/slew_rate SlewRate).

Not modelled: ``NPFG::canRun`` (the stub's wind estimate is the true wind, so it is valid and
the factor is 1), EAS2TAS (1 at these heights) and TECS itself (the caller hands the setpoint's
altitude to the airframe's height hold).

Frames as in the firmware: 2D NED (north, east) metres, m/s, m/s^2; ``a.cross(b)`` is
``a[0] b[1] - a[1] b[0]``; a positive lateral acceleration / roll turns right. Arithmetic keeps
IEEE semantics where the firmware relies on them (a zero vector normalises to NaN; a NaN roll
leaves the previous roll setpoint in place).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vec2 = tuple[float, float]
G_M_S2 = 9.80665  # CONSTANTS_ONE_G
NAN = math.nan

# npfg.hpp
NPFG_EPSILON = 1.0e-6
MIN_RADIUS = 0.5  # minimum effective radius [m]
NTE_FRACTION = 0.5  # normalized track error fraction
AIRSPEED_BUFFER = 1.5  # [m/s]
# FixedwingPositionControl.hpp
MIN_AUTO_TIMESTEP = 0.01
MAX_AUTO_TIMESTEP = 0.05
FLT_EPSILON = 1.1920929e-07
# fw_performance_model defaults: the ratio is applied to the stub's airspeed.
FW_AIRSPD_TRIM = 15.0
FW_AIRSPD_MAX = 20.0


def _div(a: float, b: float) -> float:
    """a / b with IEEE 754 results (the firmware's float division) instead of an exception."""
    if b != 0.0:
        return a / b
    if a == 0.0 or math.isnan(a):
        return NAN
    return math.copysign(math.inf, a) * math.copysign(1.0, b)


def _max(a: float, b: float) -> float:
    """math::max: ``a > b ? a : b`` (NaN propagation as in the firmware)."""
    return a if a > b else b


def _min(a: float, b: float) -> float:
    """math::min: ``a < b ? a : b``."""
    return a if a < b else b


def _constrain(v: float, lo: float, hi: float) -> float:
    """math::constrain: ``v < lo ? lo : (v > hi ? hi : v)``."""
    return lo if v < lo else (hi if v > hi else v)


def cross(a: Vec2, b: Vec2) -> float:
    """matrix::Vector2::cross: a(0) b(1) - a(1) b(0)."""
    return a[0] * b[1] - a[1] * b[0]


def dot(a: Vec2, b: Vec2) -> float:
    return a[0] * b[0] + a[1] * b[1]


def norm(a: Vec2) -> float:
    return math.hypot(a[0], a[1])


def normalized(a: Vec2) -> Vec2:
    """matrix::Vector::normalized (= unit(): divides by the norm, NaN for a zero vector)."""
    n = norm(a)
    return (_div(a[0], n), _div(a[1], n))


# ----- FixedwingPositionControl.cpp ---------------------------------------------------------------
def offboard_loiter_radius_m(
    velocity_ned_m_s: tuple[float, float, float], acceleration_ned_m_s2: tuple[float, float, float]
) -> float:
    """``FixedwingPositionControl::Run()``, offboard branch: the signed loiter radius, or NaN.

    As in the source: NaN unless all three acceleration components are finite (the caller has
    checked the velocity); ``a_n`` = the acceleration's part normal to the 2D velocity;
    ``direction = -v_hat.cross(a_n_hat)``; ``loiter_radius = direction |v|^2 / |a_n|``. A
    zero normal acceleration normalises to NaN, so the radius is NaN (curvature 0).
    """
    if not all(math.isfinite(x) for x in acceleration_ned_m_s2):
        return NAN
    v = (velocity_ned_m_s[0], velocity_ned_m_s[1])
    v_hat = normalized(v)
    a = (acceleration_ned_m_s2[0], acceleration_ned_m_s2[1])
    along = dot(a, v_hat)
    a_n = (a[0] - along * v_hat[0], a[1] - along * v_hat[1])
    direction = -cross(v_hat, normalized(a_n))
    return _div(direction * norm(v) * norm(v), norm(a_n))


def path_curvature(loiter_radius_m: float) -> float:
    """``control_auto_path``: ``PX4_ISFINITE(loiter_radius) ? 1 / loiter_radius : 0``."""
    return _div(1.0, loiter_radius_m) if math.isfinite(loiter_radius_m) else 0.0


def loiter_radius_for_curvature(
    velocity_ned_m_s: Vec2, curvature_1_m: float
) -> tuple[float, float]:
    """The inverse of :func:`offboard_loiter_radius_m`: an acceleration giving ``curvature``.

    Returns the NED (north, east) acceleration, normal to the velocity, for which PX4 computes
    ``1 / loiter_radius = curvature`` (> 0: NPFG's feed-forward turns right). Note that this
    acceleration points to the *left* of the velocity for a positive curvature.
    """
    v_hat = normalized(velocity_ned_m_s)
    speed2 = dot(velocity_ned_m_s, velocity_ned_m_s)
    mag = abs(curvature_1_m) * speed2
    # direction = -v_hat x a_hat = sign(k)  ->  a_hat = -sign(k) * (right normal of v_hat)
    right = (-v_hat[1], v_hat[0])
    s = -math.copysign(1.0, curvature_1_m)
    return (s * mag * right[0], s * mag * right[1])


@dataclass
class RollSlewRate:
    """``Run()``'s ``_roll_slew_rate`` (SlewRate<float>, FW_PN_R_SLEW_MAX = 90 deg/s)."""

    slew_rate_rad_s: float = math.radians(90.0)
    value: float = 0.0

    def set_forced_value(self, value: float) -> None:
        self.value = value

    def update(self, new_value: float, dt_s: float) -> float:
        dmax = self.slew_rate_rad_s * dt_s
        self.value += _constrain(new_value - self.value, -dmax, dmax)
        return self.value


def control_interval_s(dt_s: float) -> float:
    """``Run()``: the control interval, constrained to [MIN_AUTO_TIMESTEP, MAX_AUTO_TIMESTEP]."""
    return _constrain(dt_s, MIN_AUTO_TIMESTEP, MAX_AUTO_TIMESTEP)


# ----- src/lib/npfg -------------------------------------------------------------------------------
@dataclass(frozen=True)
class NpfgParams:
    """fw_path_navigation_params.c defaults (release/1.16) as FixedwingPositionControl sets them."""

    period_s: float = 10.0  # NPFG_PERIOD
    damping: float = 0.7  # NPFG_DAMPING
    en_period_lb: bool = True  # NPFG_LB_PERIOD
    en_period_ub: bool = True  # NPFG_UB_PERIOD
    en_track_keeping: bool = True  # NPFG_TRACK_KEEP
    en_min_ground_speed: bool = True  # NPFG_EN_MIN_GSP
    en_wind_excess_regulation: bool = True  # NPFG_WIND_REG
    track_keeping_gsp_max_m_s: float = 5.0  # NPFG_GSP_MAX_TK
    roll_time_const_s: float = 0.5  # NPFG_ROLL_TC
    switch_distance_multiplier: float = 0.32  # NPFG_SW_DST_MLT
    period_safety_factor: float = 1.5  # NPFG_PERIOD_SF
    min_ground_speed_m_s: float = 5.0  # FW_GND_SPD_MIN
    roll_limit_rad: float = math.radians(50.0)  # FW_R_LIM


class Npfg:
    """NPFG (npfg.cpp / npfg.hpp): lateral acceleration and roll for a path point + tangent.

    Member names follow the firmware's (``signed_track_error_`` -> ``signed_track_error``);
    initial values are npfg.hpp's.
    """

    def __init__(self, params: NpfgParams | None = None) -> None:
        p = params or NpfgParams()
        # The setters' clamps (npfg.hpp).
        self.period = _max(p.period_s, NPFG_EPSILON)
        self.damping = _constrain(p.damping, NPFG_EPSILON, 1.0)
        self.en_period_lb = p.en_period_lb
        self.en_period_ub = p.en_period_ub
        self.en_min_ground_speed = p.en_min_ground_speed
        self.en_track_keeping = p.en_track_keeping
        self.en_wind_excess_regulation = p.en_wind_excess_regulation
        self.min_gsp_desired = _max(p.min_ground_speed_m_s, 0.0)
        self.min_gsp_track_keeping_max = _max(p.track_keeping_gsp_max_m_s, 0.0)
        self.roll_time_const = p.roll_time_const_s
        self.switch_distance_multiplier = _max(p.switch_distance_multiplier, 0.1)
        self.period_safety_factor = _max(p.period_safety_factor, 1.0)
        self.roll_lim_rad = p.roll_limit_rad
        self.airspeed_nom = 15.0
        self.airspeed_max = 20.0
        # State / outputs.
        self.p_gain = 0.8885
        self.time_const = 7.071
        self.adapted_period = 10.0
        self.min_gsp_track_keeping = 0.0
        self.min_ground_speed_ref = 0.0
        self.feas = 1.0
        self.feas_on_track = 1.0
        self.track_error_bound = 212.13
        self.track_proximity = 0.0
        self.signed_track_error = 0.0
        self.bearing_vec: Vec2 = (1.0, 0.0)
        self.airspeed_ref = 15.0
        self.air_vel_ref: Vec2 = (15.0, 0.0)
        self.lateral_accel = 0.0
        self.lateral_accel_ff = 0.0
        self.roll_setpoint = 0.0

    def set_airspeed_nom(self, airspeed: float) -> None:
        self.airspeed_nom = _max(airspeed, 0.1)

    def set_airspeed_max(self, airspeed: float) -> None:
        self.airspeed_max = _max(airspeed, 0.1)

    # ----- FixedwingPositionControl::navigatePathTangent ------------------------------------------
    def navigate_path_tangent(
        self,
        vehicle_pos: Vec2,
        position_setpoint: Vec2,
        tangent_setpoint: Vec2,
        ground_vel: Vec2,
        wind_vel: Vec2,
        curvature: float,
    ) -> None:
        """Degenerate (zero) tangent: keep the last command; else guideToPath on the tangent.

        A NaN tangent (a zero velocity normalised upstream) passes the ``<= FLT_EPSILON`` test
        as in the firmware; its NaN roll is then not taken (updateRollSetpoint).
        """
        if norm(tangent_setpoint) <= FLT_EPSILON:
            return
        self.guide_to_path(
            vehicle_pos,
            ground_vel,
            wind_vel,
            normalized(tangent_setpoint),
            position_setpoint,
            curvature,
        )

    # ----- FixedwingPositionControl::navigateLoiter ----------------------------------------------
    def navigate_loiter(
        self,
        loiter_center: Vec2,
        vehicle_pos: Vec2,
        radius: float,
        counter_clockwise: bool,
        ground_vel: Vec2,
        wind_vel: Vec2,
    ) -> None:
        """guideToPath on the circle's closest point, its tangent and curvature +-1 / radius.

        The direction multiplier is -1 counter-clockwise (NED: a positive curvature turns
        right). Within 0.1 m of the centre the point is taken along the ground velocity, or
        due north below 0.1 m/s.
        """
        mult = -1.0 if counter_clockwise else 1.0
        to_vehicle = (vehicle_pos[0] - loiter_center[0], vehicle_pos[1] - loiter_center[1])
        if norm(to_vehicle) < 0.1:
            unit = (1.0, 0.0) if norm(ground_vel) < 0.1 else normalized(ground_vel)
        else:
            unit = normalized(to_vehicle)
        tangent = (mult * -unit[1], mult * unit[0])  # 90 deg clockwise times the direction
        point = (loiter_center[0] + unit[0] * radius, loiter_center[1] + unit[1] * radius)
        self.guide_to_path(vehicle_pos, ground_vel, wind_vel, tangent, point, mult / radius)

    # ----- NPFG::guideToPath ----------------------------------------------------------------------
    def guide_to_path(
        self,
        curr_pos_local: Vec2,
        ground_vel: Vec2,
        wind_vel: Vec2,
        unit_path_tangent: Vec2,
        position_on_path: Vec2,
        path_curvature: float,
    ) -> None:
        """``NPFG::guideToPath``: sets lateral_accel (> 0 right) and roll_setpoint."""
        inputs = (*curr_pos_local, *ground_vel, *wind_vel, *unit_path_tangent, *position_on_path)
        if not all(math.isfinite(x) for x in (*inputs, path_curvature)):
            # In the firmware any NaN/inf input ends as a NaN lateral acceleration, whose roll
            # updateRollSetpoint does not take: the previous roll setpoint stays.
            self.lateral_accel = NAN
            self.update_roll_setpoint()
            return
        ground_speed = norm(ground_vel)
        air_vel = (ground_vel[0] - wind_vel[0], ground_vel[1] - wind_vel[1])
        airspeed = norm(air_vel)
        wind_speed = norm(wind_vel)

        path_pos_to_vehicle = (
            curr_pos_local[0] - position_on_path[0],
            curr_pos_local[1] - position_on_path[1],
        )
        self.signed_track_error = cross(unit_path_tangent, path_pos_to_vehicle)

        wind_cross_upt = cross(wind_vel, unit_path_tangent)
        wind_dot_upt = dot(wind_vel, unit_path_tangent)
        self.feas_on_track = self.bearing_feasibility(
            wind_cross_upt, wind_dot_upt, airspeed, wind_speed
        )
        track_error = abs(self.signed_track_error)

        self.adapted_period = self.adapt_period(
            ground_speed,
            airspeed,
            wind_speed,
            track_error,
            path_curvature,
            wind_vel,
            unit_path_tangent,
            self.feas_on_track,
        )
        self.p_gain = self.p_gain_of(self.adapted_period, self.damping)
        self.time_const = self.time_const_of(self.adapted_period, self.damping)

        self.track_error_bound = self.track_error_bound_of(ground_speed, self.time_const)
        normalized_track_error = self.normalized_track_error(track_error, self.track_error_bound)
        look_ahead_ang = self.look_ahead_angle(normalized_track_error)
        self.track_proximity = self.track_proximity_of(look_ahead_ang)
        self.bearing_vec = self.bearing_vec_of(
            unit_path_tangent, look_ahead_ang, self.signed_track_error
        )

        wind_cross_bearing = cross(wind_vel, self.bearing_vec)
        wind_dot_bearing = dot(wind_vel, self.bearing_vec)
        self.feas = self.bearing_feasibility(
            wind_cross_bearing, wind_dot_bearing, airspeed, wind_speed
        )
        feas_combined = self.feas * self.feas_on_track

        self.min_ground_speed_ref = self.min_ground_speed(normalized_track_error, feas_combined)
        self.air_vel_ref = self.ref_air_velocity(
            wind_vel,
            self.bearing_vec,
            wind_cross_bearing,
            wind_dot_bearing,
            wind_speed,
            self.min_ground_speed_ref,
        )
        self.airspeed_ref = norm(self.air_vel_ref)

        lateral_accel = self.lateral_accel_of(air_vel, self.air_vel_ref, airspeed)
        self.lateral_accel_ff = self.lateral_accel_ff_of(
            unit_path_tangent,
            ground_vel,
            wind_dot_upt,
            wind_cross_upt,
            airspeed,
            wind_speed,
            self.signed_track_error,
            path_curvature,
        )
        self.lateral_accel = (
            lateral_accel + feas_combined * self.track_proximity * self.lateral_accel_ff
        )
        self.update_roll_setpoint()

    # ----- helpers (npfg.cpp, same order) ---------------------------------------------------------
    def adapt_period(
        self,
        ground_speed: float,
        airspeed: float,
        wind_speed: float,
        track_error: float,
        path_curvature: float,
        wind_vel: Vec2,
        unit_path_tangent: Vec2,
        feas_on_track: float,
    ) -> float:
        """``NPFG::adaptPeriod``: the period bounded below (roll time constant) and above."""
        period = self.period
        air_turn_rate = abs(path_curvature * airspeed)
        wind_factor = self.wind_factor(airspeed, wind_speed)
        if self.en_period_lb and self.roll_time_const > NPFG_EPSILON:
            period_lb_zero_curvature = (
                self.period_lower_bound(0.0, wind_factor, feas_on_track) * self.period_safety_factor
            )
            period_lb = (
                self.period_lower_bound(air_turn_rate, wind_factor, feas_on_track)
                * self.period_safety_factor
            )
            time_const = self.time_const_of(period_lb_zero_curvature, self.damping)
            track_error_bound = self.track_error_bound_of(ground_speed, time_const)
            normalized_track_error = self.normalized_track_error(track_error, track_error_bound)
            look_ahead_ang = self.look_ahead_angle(normalized_track_error)
            track_proximity = self.track_proximity_of(look_ahead_ang)
            period_lb = period_lb * track_proximity + (1.0 - track_proximity) * (
                period_lb_zero_curvature
            )
            period = _max(period_lb, period)
            if self.en_period_ub:
                period_ub = self.period_upper_bound(air_turn_rate, wind_factor, feas_on_track)
                if math.isfinite(period_ub) and period > period_ub:
                    period_adapted = _max(period_lb, period_ub)
                    period = period_adapted * track_proximity + (1.0 - track_proximity) * period
        return period

    @staticmethod
    def normalized_track_error(track_error: float, track_error_bound: float) -> float:
        return _constrain(_div(track_error, track_error_bound), 0.0, 1.0)

    @staticmethod
    def wind_factor(airspeed: float, wind_speed: float) -> float:
        if wind_speed > airspeed or airspeed < NPFG_EPSILON:
            return 2.0
        return 2.0 * (1.0 - math.sqrt(1.0 - _min(1.0, wind_speed / airspeed)))

    def period_upper_bound(
        self, air_turn_rate: float, wind_factor: float, feas_on_track: float
    ) -> float:
        if air_turn_rate * wind_factor > NPFG_EPSILON:
            return _div(4.0 * math.pi * self.damping, air_turn_rate * wind_factor * feas_on_track)
        return math.inf

    def period_lower_bound(
        self, air_turn_rate: float, wind_factor: float, feas_on_track: float
    ) -> float:
        period_lb = math.pi * self.roll_time_const / self.damping
        if air_turn_rate * wind_factor < NPFG_EPSILON or self.damping < 0.5:
            return period_lb
        period_windy_curved_damped = 4.0 * math.pi * self.roll_time_const * self.damping
        return period_windy_curved_damped * feas_on_track + (1.0 - feas_on_track) * period_lb

    @staticmethod
    def track_proximity_of(look_ahead_ang: float) -> float:
        s = math.sin(look_ahead_ang)
        return s * s

    @staticmethod
    def track_error_bound_of(ground_speed: float, time_const: float) -> float:
        if ground_speed > 1.0:
            return ground_speed * time_const
        return 0.5 * time_const * (ground_speed * ground_speed + 1.0)

    @staticmethod
    def p_gain_of(period: float, damping: float) -> float:
        return 4.0 * math.pi * damping / period

    @staticmethod
    def time_const_of(period: float, damping: float) -> float:
        return period * damping

    @staticmethod
    def look_ahead_angle(normalized_track_error: float) -> float:
        return 0.5 * math.pi * (normalized_track_error - 1.0) * (normalized_track_error - 1.0)

    @staticmethod
    def bearing_vec_of(
        unit_path_tangent: Vec2, look_ahead_ang: float, signed_track_error: float
    ) -> Vec2:
        c, s = math.cos(look_ahead_ang), math.sin(look_ahead_ang)
        unit_path_normal = (-unit_path_tangent[1], unit_path_tangent[0])
        sign = -1.0 if signed_track_error < 0.0 else 1.0
        unit_track_error = (-sign * unit_path_normal[0], -sign * unit_path_normal[1])
        return (
            c * unit_track_error[0] + s * unit_path_tangent[0],
            c * unit_track_error[1] + s * unit_path_tangent[1],
        )

    def min_ground_speed(self, normalized_track_error: float, feas: float) -> float:
        self.min_gsp_track_keeping = 0.0
        if self.en_track_keeping and self.en_wind_excess_regulation:
            self.min_gsp_track_keeping = (
                (1.0 - feas)
                * self.min_gsp_track_keeping_max
                * _constrain(normalized_track_error / NTE_FRACTION, 0.0, 1.0)
            )
        min_gsp_desired = 0.0
        if self.en_min_ground_speed and self.en_wind_excess_regulation:
            min_gsp_desired = self.min_gsp_desired
        return _max(self.min_gsp_track_keeping, min_gsp_desired)

    def ref_air_velocity(
        self,
        wind_vel: Vec2,
        bearing_vec: Vec2,
        wind_cross_bearing: float,
        wind_dot_bearing: float,
        wind_speed: float,
        min_ground_speed: float,
    ) -> Vec2:
        if (
            min_ground_speed > wind_dot_bearing
            and (self.en_min_ground_speed or self.en_track_keeping)
            and self.en_wind_excess_regulation
        ):
            airspeed_min = math.sqrt(
                (min_ground_speed - wind_dot_bearing) ** 2 + wind_cross_bearing**2
            )
            if airspeed_min > self.airspeed_max:
                if self.bearing_is_feasible(
                    wind_cross_bearing, wind_dot_bearing, self.airspeed_max, wind_speed
                ):
                    along = self.project_airsp_on_bearing(self.airspeed_max, wind_cross_bearing)
                    return self.solve_wind_triangle(wind_cross_bearing, along, bearing_vec)
                return self.infeasible_air_vel_ref(
                    wind_vel, bearing_vec, wind_speed, self.airspeed_max
                )
            if airspeed_min > self.airspeed_nom:
                along = self.project_airsp_on_bearing(airspeed_min, wind_cross_bearing)
                return self.solve_wind_triangle(wind_cross_bearing, along, bearing_vec)
            along = self.project_airsp_on_bearing(self.airspeed_nom, wind_cross_bearing)
            return self.solve_wind_triangle(wind_cross_bearing, along, bearing_vec)
        if self.bearing_is_feasible(
            wind_cross_bearing, wind_dot_bearing, self.airspeed_nom, wind_speed
        ):
            along = self.project_airsp_on_bearing(self.airspeed_nom, wind_cross_bearing)
            return self.solve_wind_triangle(wind_cross_bearing, along, bearing_vec)
        if (
            self.bearing_is_feasible(
                wind_cross_bearing, wind_dot_bearing, self.airspeed_max, wind_speed
            )
            and self.en_wind_excess_regulation
        ):
            if wind_dot_bearing <= 0.0:
                return wind_vel
            return self.solve_wind_triangle(wind_cross_bearing, 0.0, bearing_vec)
        airspeed_input = self.airspeed_max if self.en_wind_excess_regulation else self.airspeed_nom
        return self.infeasible_air_vel_ref(wind_vel, bearing_vec, wind_speed, airspeed_input)

    @staticmethod
    def project_airsp_on_bearing(airspeed: float, wind_cross_bearing: float) -> float:
        return math.sqrt(_max(airspeed * airspeed - wind_cross_bearing * wind_cross_bearing, 0.0))

    @staticmethod
    def bearing_is_feasible(
        wind_cross_bearing: float, wind_dot_bearing: float, airspeed: float, wind_speed: float
    ) -> bool:
        return abs(wind_cross_bearing) < airspeed and (
            wind_dot_bearing > 0.0 or wind_speed < airspeed
        )

    @staticmethod
    def solve_wind_triangle(
        wind_cross_bearing: float, airsp_dot_bearing: float, bearing_vec: Vec2
    ) -> Vec2:
        return (
            airsp_dot_bearing * bearing_vec[0] - wind_cross_bearing * bearing_vec[1],
            wind_cross_bearing * bearing_vec[0] + airsp_dot_bearing * bearing_vec[1],
        )

    @staticmethod
    def infeasible_air_vel_ref(
        wind_vel: Vec2, bearing_vec: Vec2, wind_speed: float, airspeed: float
    ) -> Vec2:
        k = math.sqrt(_max(wind_speed * wind_speed - airspeed * airspeed, 0.0))
        ref = normalized((k * bearing_vec[0] - wind_vel[0], k * bearing_vec[1] - wind_vel[1]))
        return (ref[0] * airspeed, ref[1] * airspeed)

    @staticmethod
    def bearing_feasibility(
        wind_cross_bearing: float, wind_dot_bearing: float, airspeed: float, wind_speed: float
    ) -> float:
        wind_cross_bearing = wind_speed if wind_dot_bearing < 0.0 else abs(wind_cross_bearing)
        s = math.sin(
            0.5 * math.pi * _constrain((airspeed - wind_cross_bearing) / AIRSPEED_BUFFER, 0.0, 1.0)
        )
        return s * s

    def lateral_accel_ff_of(
        self,
        unit_path_tangent: Vec2,
        ground_vel: Vec2,
        wind_dot_upt: float,
        wind_cross_upt: float,
        airspeed: float,
        wind_speed: float,
        signed_track_error: float,
        path_curvature: float,
    ) -> float:
        """``NPFG::lateralAccelFF``: the acceleration holding the curvature at the track error."""
        path_frame_curvature = _div(
            path_curvature,
            _max(1.0 - path_curvature * signed_track_error, abs(path_curvature) * MIN_RADIUS),
        )
        tangent_ground_speed = _max(dot(ground_vel, unit_path_tangent), 0.0)
        path_frame_rate = path_frame_curvature * tangent_ground_speed
        speed_ratio = 1.0 + wind_dot_upt / _max(
            self.project_airsp_on_bearing(airspeed, wind_cross_upt), NPFG_EPSILON
        )
        return airspeed * speed_ratio * path_frame_rate

    def lateral_accel_of(self, air_vel: Vec2, air_vel_ref: Vec2, airspeed: float) -> float:
        """``NPFG::lateralAccel``: from the heading error alone (> 0 right)."""
        dot_air_vel_err = dot(air_vel, air_vel_ref)
        cross_air_vel_err = cross(air_vel, air_vel_ref)
        if dot_air_vel_err < 0.0:
            return self.p_gain * (-airspeed if cross_air_vel_err < 0.0 else airspeed)
        return self.p_gain * _div(cross_air_vel_err, self.airspeed_ref)

    def switch_distance(self, wp_radius: float) -> float:
        return _min(wp_radius, self.track_error_bound * self.switch_distance_multiplier)

    def update_roll_setpoint(self) -> None:
        """``NPFG::updateRollSetpoint``: atan(a / g), clipped; a NaN keeps the last setpoint."""
        roll_new = math.atan(self.lateral_accel / G_M_S2)
        roll_new = _constrain(roll_new, -self.roll_lim_rad, self.roll_lim_rad)
        if math.isfinite(roll_new):
            self.roll_setpoint = roll_new
