"""Paper §4.2 STEP 1-3: t*, the prediction z(t + t*), and the command toward C_{t+t*}.

Each call is one control step at time ``t_s`` (STEP 4 is the caller repeating it):

- STEP 1: the vehicle relative to a candidate centre c; t* = the time-optimal plan's exact time
  (§3, ``plan_to_circle``; also for ``smooth``, which reaches C within T / (1 - delta/4)) or,
  for the Lyapunov laws, the first time the closed loop enters the eps-band of the circle
  (``time_to_band_2d`` / ``_3d``).
- STEP 2: c = z(t + t*) from the estimator. t* and c depend on each other, so they are solved
  together by fixed-point iteration t*_{k+1} = T(z(t + t*_k)), warm-started from the previous
  step's t* (a contraction while the target is slower than the vehicle); at most
  ``guidance.tstar_iterations`` rounds, stopping early within ``guidance.tstar_tol_s``; if it does
  not settle, the last iterate is used and ``converged`` is False.
- Wind: the laws are written for a vehicle moving at V through still air. In a known wind W the
  vehicle's air-mass frame is drifted by W t*, so the centre to plan for is z(t + t*) - W t*
  (which is z(t + t*) in still air).
- STEP 3 (``law_commands.LawCommands``): time-optimal -> ``feedback_turn_rate`` toward C_{t+t*}
  (with the previous command, for its hysteresis); smooth -> ``smoothed_synthesis.turn_rate``
  (then the same circle hold); lyapunov2d -> ``turn_rate``; lyapunov3d -> ``body_rates`` with
  the circle at ``height_above_target_m`` above the target. Once on the circle t* is ~0 and the
  centre is the moving target itself: the paper's quasi-static approach, re-planned every step.

Output styles: rates -> RateSetpoint; path -> PathSetpoint (the commanded turn as a path through
the vehicle's position, its tangent and curvature); waypoints -> a carrot ``lookahead`` ahead on
the planned path (the plan's segments, or the Lyapunov law flown forward), or ahead on the
circle once on it;
autopilot-loiter -> LoiterSetpoint(C_{t+t*}, R, direction).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from companion.config import GRAVITY_M_S2, SYNTHESIS_LAWS, Config
from companion.core_types import (
    LoiterSetpoint,
    PathSetpoint,
    RateSetpoint,
    Setpoint,
    VehicleSample,
    WaypointSetpoint,
)
from companion.geometry.frames import (
    euler_ned_to_quat,
    heading_to_yaw_ned,
    quat_ned_frd_to_body_to_enu,
)
from companion.guidance import plan_commit
from companion.guidance.lyapunov_tstar import time_to_band_2d, time_to_band_3d
from companion.guidance.time_optimal import Segment, fly_segments, plan_to_circle
from companion.law_commands import LawCommands
from companion.validation import direction_sign, finite, positive
from companion.vehicle_forecast import (
    MAX_DEAD_RECKON_S,
    course_from_velocity,
    dead_reckon,
    reckon_ahead,
    reckon_now,
    turn_rate_from_bank,
)

Vec3 = NDArray[np.float64]
# t_s -> the target's predicted (pos_enu_m, vel_enu_m_s) at that time (estimator.predict).
Predictor = Callable[[float], tuple[Vec3, Vec3]]
# Inside a step, points and vectors are floats: each numpy operation on a 3-vector costs a few
# microseconds after the daemon's wake between steps, where arithmetic on floats costs a tenth
# of that (docs/benchmarks.md, bench_cold.py --variants); arrays only for what a step returns.
P2 = tuple[float, float]
P3 = tuple[float, float, float]

# Circle hold (time-optimal law, once on C): enter within this fraction of R and heading
# error, leave beyond the wider pair (hysteresis, so the discontinuous minimum-time function of
# Remark 3.12 cannot make the command chatter right on C).
HOLD_ENTER_FRACTION = 0.02
HOLD_ENTER_HEADING_RAD = math.radians(10.0)
HOLD_EXIT_FRACTION = 0.10
HOLD_EXIT_HEADING_RAD = math.radians(60.0)
# The vector field (R > r_min or a moving centre) pulls back from further out than re-planning
# to a moving circle would; leave it only beyond this.
HOLD_EXIT_FRACTION_FIELD = 0.25
# ... and it takes over from the plan within this band: the plan's last bang-bang metres into
# C's 2 % band limit-cycled against ArduPlane's roll response (28 m overshoot, real SITL).
HOLD_ENTER_FRACTION_FIELD = 0.10
HOLD_ENTER_HEADING_RAD_FIELD = math.radians(30.0)
ACCEL_FF_DT_S = 0.5  # the centre's acceleration from the forecast this far ahead
# Inward course angle atan(e / L) for a radial error e, L = this fraction of R, but no shorter
# than V times HOLD_APPROACH_MIN_S (the radial loop stays slower than the roll's lag). From
# 0.3 R and 1 /s, halving L and raising the gain halved the error of a 6 m/s target's U-turn
# (stub with ArduPlane's roll lag: max 6.2 -> 3.4 m at R 200 m).
HOLD_APPROACH_FRACTION = 0.15
HOLD_APPROACH_MIN_S = 1.25
HOLD_HEADING_GAIN_1_S = 2.0  # turn rate per rad of course error
# Integral of the radial error (its time constant and bound): an airframe that turns a little
# tighter or wider than eta says flew 0.3-0.8 m inside C on real ArduPlane SITL.
HOLD_INTEGRAL_S = 20.0
HOLD_INTEGRAL_MAX_FRACTION = 0.03
SLIDE_MAX_SPEED = 0.02  # centre slower than this fraction of V: the R = r_min slide law
SLIDE_DEADBAND_M = 0.05  # turning-centre offsets below this are left alone (estimate noise)
# Path style near C: the autopilot's own path follower (PX4 NPFG) is handed C itself, its point
# nearest the vehicle with the moving circle's ground tangent and curvature, from within these
# bands (its own cross-track loop then lands on C; the bang-bang plan into C's 2 % band
# limit-cycles against the real roll response, +-10 m measured on PX4 SITL).
PATH_HOLD_ENTER_FRACTION = 0.10
PATH_HOLD_ENTER_HEADING_RAD = math.radians(45.0)
PATH_HOLD_EXIT_FRACTION = 0.5
PATH_HOLD_EXIT_HEADING_RAD = math.radians(90.0)
# Waypoints: the chord correction of a carrot on C stops at this half angle (a carrot more than
# a third of a lap ahead is no pursuit of C any more).
CARROT_MAX_HALF_ANGLE_RAD = math.pi / 3.0
TSTAR_PERIOD_S = 0.2  # STEP 1-2 re-solved at 5 Hz; in between t* counts down (STEP 3 every step)
ARRIVAL_S = 1.0  # t* below this counts as arriving ...
ARRIVAL_JUMP_S = 3.0  # ... and a jump of t* by more than this then means "on C, hold it"


@dataclass(frozen=True)
class TrackResult:
    """What one §4.2 step decided, with the figures the log and the GCS need."""

    setpoint: Setpoint
    t_star_s: float  # inf when a Lyapunov law does not reach the band within the horizon
    converged: bool  # the t* / z(t + t*) fixed point settled within the tolerance
    iterations: int
    centre_enu_m: Vec3  # C_{t+t*}, wind-corrected, at the circle's altitude
    radius_m: float
    radial_error_m: float  # | |vehicle - z(t)| - R |, horizontal
    turn_rate_rad_s: float  # the law's turn rate (ENU yaw rate for lyapunov3d)
    kind: str  # "rates" / "waypoints" / "loiter" plus the plan kind, for the log


def coordinated_body_rates(
    turn_rate_rad_s: float, airspeed_m_s: float, turn_efficiency: float = 1.0
) -> Vec3:
    """FLU body rates of the steady coordinated turn at ``turn_rate_rad_s`` (> 0 left):
    Rx(phi)^T (0, 0, w) with the bank phi = -atan(V w / (eta g)) (a left turn banks left; an
    airframe that turns at eta g tan(phi) / V needs the larger bank, as the ArduPlane roll
    encoding assumes). These, not R^T (0, 0, w) at the current bank, are what a rate
    controller must hold for that turn: at any other bank they yield another world turn rate."""
    phi = -math.atan(airspeed_m_s * turn_rate_rad_s / (turn_efficiency * GRAVITY_M_S2))
    return np.array([0.0, math.sin(phi) * turn_rate_rad_s, math.cos(phi) * turn_rate_rad_s])


def level_attitude(heading_rad: float) -> NDArray[np.float64]:
    """FLU -> ENU rotation of a level vehicle with heading theta (from East, CCW)."""
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class Tracker:
    """§4.2 STEP 1-3 for one configured law and output style; remembers t* and the last command."""

    def __init__(self, config: Config) -> None:
        self._cfg = config
        v = config.vehicle
        self._speed = v.airspeed_m_s
        self._r_min = v.r_min_m
        self._dir = config.guidance.direction
        self._sign = direction_sign(self._dir)
        # Lyapunov t* forward simulation: a tenth of the time scale r_min / V per step.
        self._sim_dt_s = 0.1 * self._r_min / self._speed
        self._prev_t_s: float | None = None
        self._prev_t_star_s: float | None = None
        self._prev_turn_rate: float | None = None
        self._holding = False
        self._radial_int_m = 0.0  # the hold's integral of the radial error (m)
        self._int_t_s: float | None = None
        self._accel: P2 = (0.0, 0.0)  # the centre's forecast acceleration, and when made
        self._accel_t_s: float | None = None
        self._solved_t_s: float | None = None
        self._solved_at_s = 0.0  # t + t* of the last re-solve: C's time, fixed while t* counts down
        self._solved_kind = ""
        self._last_plan: tuple[Segment, ...] = ()  # the last time-optimal plan computed
        self._commit: plan_commit.Commitment | None = None  # the plan kept across a jump of T
        self._committed = False  # the last re-solve kept it: fly its pieces, not the feedback
        self._commands: list[tuple[float, float]] = []  # (time issued, turn rate), recent
        # lyapunov3d on a path: the law's own roll about the real nose (see _law_attitude)
        self._law_roll_rad: float | None = None
        self._law_roll_rate = 0.0
        self._law_t_s: float | None = None
        self._laws = LawCommands(config)
        g = config.guidance
        self._damped_3d = g.law == "lyapunov3d" and g.vertical == "damped"

    def _law_attitude(self, t: float, attitude: NDArray[np.float64]) -> NDArray[np.float64]:
        """The attitude the 3D law steers on a path: the real nose direction, rolled by the
        law's own roll (its roll rate u1 integrated, from the real roll at engagement).

        On a path the autopilot banks for the curvature itself, so the real roll is not the
        law's; eq. 2.9-2.11 turn the nose by rolling, then pitching in the bank, and read back
        on the real roll they would not. The nose (velocity direction) is the real one."""
        x = attitude[:, 0]
        heading = math.atan2(x[1], x[0])
        pitch = math.asin(max(-1.0, min(1.0, float(x[2]))))
        if self._law_roll_rad is None or self._law_t_s is None:
            self._law_roll_rad = math.atan2(float(attitude[2, 1]), float(attitude[2, 2]))
        else:
            dt = max(0.0, min(t - self._law_t_s, MAX_DEAD_RECKON_S))
            limit = math.radians(self._cfg.vehicle.roll_limit_deg)
            roll = self._law_roll_rad + self._law_roll_rate * dt
            self._law_roll_rad = max(-limit, min(limit, roll))
        self._law_t_s = t
        q = euler_ned_to_quat(self._law_roll_rad, pitch, heading_to_yaw_ned(heading))
        return quat_ned_frd_to_body_to_enu(q)

    def set_control_period(self, period_s: float) -> None:
        """The time each command is flown for, the daemon's step period: a committed plan is
        flown as its mean turn rate over it (plan_commit.turn_rate), the slide splits it, the
        time-optimal feedback's mean over it and sliver threshold and the smooth law's slew
        step read it (LawCommands.control_period_s)."""
        self._laws.control_period_s = positive("period_s", period_s)

    def reset(self) -> None:
        """Forget the warm start and the previous command (call on (re)engagement)."""
        self._prev_t_s = None
        self._prev_t_star_s = None
        self._prev_turn_rate = None
        self._holding = False
        self._radial_int_m = 0.0
        self._int_t_s = None
        self._accel_t_s = None
        self._solved_t_s = None
        self._solved_kind = ""
        self._last_plan = ()
        self._commit = None
        self._committed = False
        self._commands = []
        self._law_roll_rad = None
        self._law_roll_rate = 0.0
        self._law_t_s = None

    # -- STEP 1 ------------------------------------------------------------------------------

    def _a_rad_s(self, radius_m: float) -> float:
        return self._laws.a_rad_s(radius_m)

    def _time_to_circle(
        self, rel: P3, heading: float, attitude: NDArray[np.float64] | None, radius_m: float
    ) -> tuple[float, str]:
        g = self._cfg.guidance
        law = g.law
        if law in SYNTHESIS_LAWS or self._damped_3d:
            # damped lyapunov3d: its turn is the smooth synthesis's, so it reaches C
            # horizontally in about the plan's time; the height converges near C, so the 3D
            # band comes later (1.4-2.1 T, bench/bench_lyapunov3d.py): t* is C's arrival.
            plan = plan_to_circle(
                float(rel[0]), float(rel[1]), heading, self._r_min, self._speed, self._dir, radius_m
            )
            self._last_plan = plan.segments
            return plan.time_s, plan.kind
        if law == "lyapunov2d":
            t = time_to_band_2d(
                float(rel[0]),
                float(rel[1]),
                heading,
                radius_m=self._r_min,
                speed_m_s=self._speed,
                a_rad_s=self._a_rad_s(radius_m),
                eps_m=g.eps_m,
                direction=self._dir,
                circle_radius_m=radius_m,
                dt_s=self._sim_dt_s,
                horizon_s=g.tstar_horizon_s,
            )
            return t, "lyapunov2d"
        assert attitude is not None  # lyapunov3d's
        t = time_to_band_3d(
            rel,
            attitude,
            **self._laws.law_3d_kwargs(radius_m),
            dt_s=self._sim_dt_s,
            horizon_s=g.tstar_horizon_s,
        )
        return t, "lyapunov3d"

    # -- STEP 1 + 2 --------------------------------------------------------------------------

    def _centre(
        self,
        t_s: float,
        t_star: float,
        predict: Predictor,
        wind: P2,
        alt_m: float | None,
        at_s: float | None = None,
    ) -> P3:
        """C_{t+t*}: z(t + t*) - W t*, at the circle's altitude (3D: present target altitude
        plus ``height_above_target_m``; 2D: ``alt_m``). ``at_s``: t + t* when already known."""
        ze, zn, zu = _floats3(predict(t_s + t_star if at_s is None else at_s)[0])
        ce, cn = ze - wind[0] * t_star, zn - wind[1] * t_star
        if self._cfg.guidance.law == "lyapunov3d":
            # The target's present altitude: a climb-rate estimate extrapolated over t* would
            # move the circle's altitude by tens of metres for a ground target.
            return ce, cn, float(predict(t_s)[0][2]) + self._cfg.guidance.height_above_target_m
        return ce, cn, zu if alt_m is None else float(alt_m)

    def step(
        self,
        t_s: float,
        vehicle: VehicleSample,
        predict: Predictor,
        radius_m: float,
        *,
        altitude_m: float | None = None,
        wind_enu_m_s: Sequence[float] | NDArray[np.float64] | None = None,
    ) -> TrackResult:
        """One §4.2 step. ``predict(t)`` gives the target's ENU position at time t;
        ``altitude_m`` is the 2D laws' circle altitude (None: the target's own altitude);
        ``wind_enu_m_s``: (east, north[, up]), of which the horizontal is used."""
        t = finite("t_s", t_s)
        r = positive("radius_m", radius_m)
        if r < self._r_min * (1.0 - 1e-9):
            raise ValueError(
                f"radius_m must be >= vehicle.r_min_m ({self._r_min!r}), got {radius_m!r}"
            )
        g = self._cfg.guidance
        wind: P2 = (0.0, 0.0)
        if wind_enu_m_s is not None:
            wind = (float(wind_enu_m_s[0]), float(wind_enu_m_s[1]))
        if g.law != "lyapunov3d":
            vehicle = course_from_velocity(vehicle, wind[0], wind[1])
        sample = vehicle
        attitude: NDArray[np.float64] | None = None  # lyapunov3d's alone
        if g.law == "lyapunov3d":
            vehicle = dead_reckon(vehicle, t, self._commands)  # its attitude turned too
            now, heading_now = _floats3(vehicle.pos_enu_m), vehicle.heading_rad
        else:
            pe, pn, pu, heading_now = reckon_now(vehicle, t, self._commands)
            now = (pe, pn, pu)
        pos = now
        heading = finite("vehicle.heading_rad", heading_now)
        if g.law == "lyapunov3d":
            attitude = vehicle.body_to_enu
            if attitude is None:
                attitude = level_attitude(heading)
            # the horizontal laws' heading and the 3D law's attitude must agree
            heading = math.atan2(attitude[1, 0], attitude[0, 0])
            if self._cfg.output.style == "path":
                attitude = self._law_attitude(t, attitude)

        hold_turn: float | None = None
        circle_path: PathSetpoint | None = None
        kind = ""
        # The centre's velocity through the air mass (the laws' frame), and its acceleration.
        target_vel = _floats3(predict(t)[1])
        v_c = (target_vel[0] - wind[0], target_vel[1] - wind[1])
        a_c = (0.0, 0.0)
        # Rates: the turn lags the command by vehicle.turn_lag_s, so the decisions are made from
        # the state then: switches and arrivals come that much early. The plan's forecast holds
        # the measured turn rate (``turning_ahead``: from the commands the plan fed back on
        # itself and flipped +-u_max every period on its straight arcs). The slide law and the
        # field hold decide on a forecast from the commands (``delayed_ahead``: held from the
        # measured rate the slide law missed its own straight pieces and oscillated +-4 m on
        # real ArduPlane SITL, from the commands 0.5-0.9 m; without it the field hold's roll
        # limit-cycled 14-18 deg there). Before the first remembered command takes effect that
        # forecast turns at the measured rate: after a re-engagement the empty history had it
        # fly straight, at R = r_min 10 m off its turning circle, and replan a 13 s swing out
        # of an orbit it was holding (e2e gauntlet, link lost 1 s).
        # (Both as floats, ``reckon_ahead``: their positions and headings are all a step reads.)
        lead = self._plan_lead_s()
        ae, an, au = se, sn, su = _floats3(sample.pos_enu_m)
        heading_ahead = heading_slid = sample.heading_rad
        if lead > 0.0:
            w_now = turn_rate_from_bank(sample, self._cfg.vehicle.turn_efficiency)
            if w_now is None:  # no attitude: the rate last commanded
                w_now = self._prev_turn_rate if self._prev_turn_rate is not None else 0.0
            ae, an, au, heading_ahead = reckon_ahead(sample, t + lead, (), rate_before_rad_s=w_now)
            se, sn, su, heading_slid = reckon_ahead(
                sample, t + lead, self._commands, lead, rate_before_rad_s=w_now
            )
        centre_now = self._centre(t, 0.0, predict, wind, altitude_m)
        # The state a turn lag ahead is held against the centre then (it moves meanwhile).
        centre_lead = (
            self._centre(t + lead, 0.0, predict, wind, altitude_m) if lead > 0.0 else centre_now
        )
        slide_state = (_minus(se, sn, su, centre_lead), heading_slid)
        # The autopilot flies its own orbit in the loiter style: the law is not flown, only
        # STEP 1-2's predicted centre C_{t+t*} is used, so there is no hold to latch.
        flies_law = self._cfg.output.style != "autopilot-loiter"
        if self._cfg.output.style == "path":
            held = self._path_hold(pos, heading, centre_now, r, v_c, wind)
            if held is not None:
                circle_path, hold_turn = held
        elif g.law in SYNTHESIS_LAWS and flies_law:
            a_c = self._centre_acceleration(t, v_c, predict, wind)
            hold_turn = self._circle_hold(
                t, _minus(*pos, centre_now), heading, r, v_c, a_c, slide_state
            )
        elif flies_law and self._in_band(_minus(*pos, centre_now), r):
            # Lyapunov laws in C's band: t* = 0, the law itself keeps the circle (§4.2).
            t_star, centre, converged, iterations, kind = 0.0, centre_now, True, 0, "in-band"
        if hold_turn is not None:
            # On C: t* = 0, C_{t+t*} is the moving centre itself (§4.2 once on the circle).
            t_star, centre, converged, iterations, kind = 0.0, centre_now, True, 0, "circle-hold"
            if circle_path is not None:
                kind = "circle-path"
        elif kind != "in-band":
            tp = t + lead
            if lead > 0.0:
                pos, heading = (ae, an, au), heading_ahead
            prev_t_star = self._warm_t_star(t)
            if (
                self._solved_t_s is not None
                and 0.0 <= t - self._solved_t_s < TSTAR_PERIOD_S
                and self._prev_t_star_s is not None
                and math.isfinite(self._prev_t_star_s)
                and self._prev_t_star_s > 0.0
            ):
                # Between re-solves the plan's own clock runs: t* decreases with time.
                t_star, converged, iterations, kind = prev_t_star, True, 0, self._solved_kind
                # The same instant as at the re-solve (t + t* is constant while t* counts down):
                # passed as it is, the forecast there is the one already made.
                at = self._solved_at_s if t_star > 0.0 else None
                centre = self._centre(tp, t_star, predict, wind, altitude_m, at_s=at)
            else:
                t_star, centre, converged, iterations, kind = self._solve_t_star(
                    tp, pos, heading, attitude, r, predict, wind, altitude_m
                )
                if g.law == "time-optimal" and flies_law:
                    kept = self._keep_commitment(
                        tp, t_star, kind, pos, heading, r, predict, wind, altitude_m
                    )
                    if kept is not None:
                        t_star, centre, kind = kept
                self._solved_t_s, self._solved_kind = t, kind
                self._solved_at_s = tp + t_star
            if (
                g.law in SYNTHESIS_LAWS
                and flies_law
                and prev_t_star < ARRIVAL_S
                and t_star > prev_t_star + ARRIVAL_JUMP_S
            ):
                # Arriving, and the plan jumps to another lap: the discontinuity of the
                # minimum-time function on gamma^- (Remark 3.12). We are on C: hold it.
                self._holding = True
                hold_turn = self._circle_hold(
                    t,
                    _minus(*now, centre_now),
                    heading_now,
                    r,
                    v_c,
                    a_c,
                    slide_state,
                )
                if hold_turn is not None:
                    pos, heading = now, heading_now
                    t_star, centre, converged, iterations = 0.0, centre_now, True, 0
                    kind = "circle-hold"
        self._prev_t_s = t
        self._prev_t_star_s = t_star

        rel = _minus(*pos, centre)
        if hold_turn is not None:
            self._commit, self._committed = None, False
            turn, body = hold_turn, None
        elif self._committed and self._commit is not None:
            turn, body = (
                plan_commit.turn_rate(self._commit, t + lead, self._laws.control_period_s),
                None,
            )
        else:
            turn, body, law_roll_rate = self._laws.command(
                rel, heading, attitude, r, v_c, self._prev_turn_rate
            )
            if law_roll_rate is not None:
                self._law_roll_rate = law_roll_rate
        self._prev_turn_rate = turn
        # Rate and path setpoints are flown as commanded; otherwise dead-reckon straight.
        if self._cfg.output.style in ("rates", "path"):
            self._commands.append((t, turn))
        keep_s = 2.0 * MAX_DEAD_RECKON_S + self._plan_lead_s()
        while self._commands and self._commands[0][0] < t - keep_s:
            self._commands.pop(0)
        target_now = _floats3(predict(t)[0])
        radial = abs(math.hypot(now[0] - target_now[0], now[1] - target_now[1]) - r)
        setpoint: Setpoint
        if circle_path is not None:
            setpoint, style_kind = circle_path, "path"
        elif self._cfg.output.style == "path":
            setpoint, style_kind = self._path(pos, heading, attitude, centre, turn, wind), "path"
        else:
            setpoint, style_kind = self._setpoint(
                rel, heading, centre, r, turn, body, radial, target_vel, v_c
            )
        return TrackResult(
            setpoint=setpoint,
            t_star_s=t_star,
            converged=converged,
            iterations=iterations,
            centre_enu_m=np.array(centre),
            radius_m=r,
            radial_error_m=radial,
            turn_rate_rad_s=turn,
            kind=f"{style_kind}:{kind}",
        )

    def _centre_acceleration(self, t: float, v_c: P2, predict: Predictor, wind: P2) -> P2:
        """The centre's acceleration from the forecast ACCEL_FF_DT_S ahead, re-made at the
        t* re-solve rate (a forecast per step doubled the estimator's share of the step)."""
        if self._accel_t_s is None or not 0.0 <= t - self._accel_t_s < TSTAR_PERIOD_S:
            ve, vn, _ = _floats3(predict(t + ACCEL_FF_DT_S)[1])
            dt = ACCEL_FF_DT_S
            self._accel = ((ve - wind[0] - v_c[0]) / dt, (vn - wind[1] - v_c[1]) / dt)
            self._accel_t_s = t
        return self._accel

    def _plan_lead_s(self) -> float:
        """vehicle.turn_lag_s for the synthesis laws (time-optimal, smooth) flown as rates, else
        0."""
        cfg = self._cfg
        if cfg.guidance.law in SYNTHESIS_LAWS and cfg.output.style == "rates":
            return cfg.vehicle.turn_lag_s
        return 0.0

    def _warm_t_star(self, t: float) -> float:
        """The previous step's t* less the time elapsed since (0 without one)."""
        if self._prev_t_star_s is None or self._prev_t_s is None:
            return 0.0
        if not math.isfinite(self._prev_t_star_s):
            return 0.0
        return max(self._prev_t_star_s - (t - self._prev_t_s), 0.0)

    def _keep_commitment(
        self,
        tp: float,
        t_star: float,
        kind: str,
        pos: P3,
        heading: float,
        r: float,
        predict: Predictor,
        wind: P2,
        altitude_m: float | None,
    ) -> tuple[float, P3, str] | None:
        """After a re-solve at plan time ``tp``: keep the last plan if T jumped past what it had
        left and it still ends on C from here (``plan_commit``); else adopt the new plan.
        Returns the kept plan's (t*, centre, kind), or None."""
        commit = self._commit
        if commit is not None and math.isfinite(t_star):
            left_s = commit.remaining_time_s(tp)
            if t_star > left_s + plan_commit.JUMP_S:
                centre = self._centre(tp, left_s, predict, wind, altitude_m)
                x, y = pos[0] - centre[0], pos[1] - centre[1]
                if plan_commit.keeps(commit, tp, x, y, heading, self._speed, r, self._sign):
                    self._committed = True
                    return left_s, centre, commit.kind
        self._committed = False
        self._commit = (
            plan_commit.Commitment(tp, self._last_plan, kind)
            if math.isfinite(t_star) and self._last_plan
            else None
        )
        return None

    def _solve_t_star(
        self,
        t: float,
        pos: P3,
        heading: float,
        attitude: NDArray[np.float64] | None,
        r: float,
        predict: Predictor,
        wind: P2,
        altitude_m: float | None,
    ) -> tuple[float, P3, bool, int, str]:
        """STEP 1-2: the fixed point t* = T(C_{t+t*}), warm-started from the previous step."""
        g = self._cfg.guidance
        t_star = self._warm_t_star(t)
        centre = self._centre(t, t_star, predict, wind, altitude_m)
        kind = ""
        for iterations in range(1, g.tstar_iterations + 1):
            new_t, kind = self._time_to_circle(_minus(*pos, centre), heading, attitude, r)
            if not math.isfinite(new_t):
                # Not within the horizon: aim at the target's present position.
                return (
                    math.inf,
                    self._centre(t, 0.0, predict, wind, altitude_m),
                    False,
                    iterations,
                    kind,
                )
            done = abs(new_t - t_star) <= g.tstar_tol_s
            t_star = new_t
            centre = self._centre(t, t_star, predict, wind, altitude_m)
            if done:
                return t_star, centre, True, iterations, kind
        return t_star, centre, False, g.tstar_iterations, kind

    def _hold_course(
        self, phi: float, d: float, r: float, v_c: P2, bias_m: float = 0.0
    ) -> tuple[float, float]:
        """Heading that makes the velocity relative to the moving centre follow the circle's
        vector field at polar (phi, d): tangent, turned inward by atan((e + bias) / L); and the
        rate at which the relative motion sweeps phi."""
        sg = self._sign
        n0, n1 = math.cos(phi), math.sin(phi)
        tau0, tau1 = sg * -n1, sg * n0
        length = max(HOLD_APPROACH_FRACTION * r, HOLD_APPROACH_MIN_S * self._speed)
        alpha = math.atan((d - r + bias_m) / length)
        ca, sa = math.cos(alpha), math.sin(alpha)
        u0, u1 = ca * tau0 - sa * n0, ca * tau1 - sa * n1  # the field's unit direction
        vc0, vc1 = v_c
        b = u0 * vc0 + u1 * vc1
        disc = b * b - (vc0 * vc0 + vc1 * vc1) + self._speed**2
        speed_rel = -b + math.sqrt(disc) if disc > 0.0 else 0.0
        if speed_rel > 0.0:
            course = math.atan2(speed_rel * u1 + vc1, speed_rel * u0 + vc0)
        else:
            course = math.atan2(u1, u0)
        phi_rate = speed_rel * (u0 * tau0 + u1 * tau1) * sg / max(d, 1e-6)
        return course, phi_rate

    def _circle_hold(
        self,
        t: float,
        rel: P3,
        heading: float,
        r: float,
        v_c: P2,
        a_c: P2 | None = None,
        lagged: tuple[P3, float] | None = None,
    ) -> float | None:
        """Turn rate that holds C around a centre moving at ``v_c`` with acceleration ``a_c``
        (air-mass frame), or None while off C (hysteresis between the enter and exit bands).

        R = r_min around a still centre: "on C" means the vehicle's own turning circle is C, so
        the measure is the offset |c - c'| of its turning centre (slide law, decided on
        ``lagged``: (rel, heading) a turn lag later, when given). Otherwise the
        vector field's course (with the radial error's integral), fed forward along C and along
        the centre's acceleration, plus a proportional course correction; entered within the
        field band (wider than the slide law's: the plan's last bang-bang metres limit-cycle
        against a real roll response)."""
        u_max = self._speed / self._r_min
        if (
            r <= self._r_min * (1.0 + 1e-6)
            and v_c[0] * v_c[0] + v_c[1] * v_c[1] < (SLIDE_MAX_SPEED * self._speed) ** 2
        ):
            rel_s, heading_s = (rel, heading) if lagged is None else lagged
            off = self._turning_centre_offset(rel_s, heading_s, r)
            dist = math.hypot(off[0], off[1])
            band = HOLD_EXIT_FRACTION if self._holding else HOLD_ENTER_FRACTION
            self._holding = dist <= band * r
            return self._slide_turn_rate(off, heading_s) if self._holding else None
        if lagged is not None and self._plan_lead_s() > 0.0:
            rel, heading = lagged
        d = math.hypot(rel[0], rel[1])
        phi = math.atan2(rel[1], rel[0])
        course, phi_rate = self._hold_course(phi, d, r, v_c)
        err = _wrap(course - heading)
        e = abs(d - r)
        was_holding = self._holding
        if self._holding:
            self._holding = e <= HOLD_EXIT_FRACTION_FIELD * r and abs(err) <= HOLD_EXIT_HEADING_RAD
        else:
            self._holding = (
                e <= HOLD_ENTER_FRACTION_FIELD * r and abs(err) <= HOLD_ENTER_HEADING_RAD_FIELD
            )
        if not self._holding:
            return None
        if not was_holding or self._int_t_s is None:
            self._radial_int_m, self._int_t_s = 0.0, t
        dt_int = min(max(t - self._int_t_s, 0.0), MAX_DEAD_RECKON_S)
        self._int_t_s = t
        bound = HOLD_INTEGRAL_MAX_FRACTION * r
        integral = self._radial_int_m + (d - r) * dt_int / HOLD_INTEGRAL_S
        self._radial_int_m = min(max(integral, -bound), bound)
        bias = self._radial_int_m
        course, phi_rate = self._hold_course(phi, d, r, v_c, bias)
        err = _wrap(course - heading)
        dphi = 1e-3
        ahead, _ = self._hold_course(phi + dphi, d, r, v_c, bias)
        feedforward = _wrap(ahead - course) / dphi * phi_rate
        if a_c is not None and a_c[0] * a_c[0] + a_c[1] * a_c[1] > 0.0:
            dt = 0.1
            v_later = (v_c[0] + a_c[0] * dt, v_c[1] + a_c[1] * dt)
            later, _ = self._hold_course(phi, d, r, v_later, bias)
            feedforward += _wrap(later - course) / dt
        lead = self._plan_lead_s()
        gain = HOLD_HEADING_GAIN_1_S if lead <= 0.0 else min(HOLD_HEADING_GAIN_1_S, 0.5 / lead)
        u = feedforward + gain * err
        return min(max(u, -u_max), u_max)

    def _path_hold(
        self,
        pos: P3,
        heading: float,
        centre: P3,
        r: float,
        v_c: P2,
        wind: P2,
    ) -> tuple[PathSetpoint, float] | None:
        """Path style near C (bands above, with hysteresis): C itself as the path, or None.

        The point is C's nearest to the vehicle; the velocity is the ground velocity that
        keeps the vehicle on C as C moves (the circle's vector field at zero radial error,
        V e(course) + W); the acceleration V u_ff along the left normal, u_ff the heading rate
        of that field along C. The returned rate is u_ff (dead reckoning, the log)."""
        rel_e, rel_n = pos[0] - centre[0], pos[1] - centre[1]
        d = math.hypot(rel_e, rel_n)
        phi = math.atan2(rel_n, rel_e)
        course_here, _ = self._hold_course(phi, d, r, v_c)
        err = abs(_wrap(course_here - heading))
        e = abs(d - r)
        if self._holding:
            self._holding = e <= PATH_HOLD_EXIT_FRACTION * r and err <= PATH_HOLD_EXIT_HEADING_RAD
        else:
            self._holding = e <= PATH_HOLD_ENTER_FRACTION * r and err <= PATH_HOLD_ENTER_HEADING_RAD
        if not self._holding:
            return None
        course, phi_rate = self._hold_course(phi, r, r, v_c)
        dphi = 1e-3
        ahead, _ = self._hold_course(phi + dphi, r, r, v_c)
        u_ff = _wrap(ahead - course) / dphi * phi_rate
        v = self._speed
        e_c = np.array([math.cos(course), math.sin(course), 0.0])
        left = np.array([-math.sin(course), math.cos(course), 0.0])
        point = np.array([centre[0] + r * math.cos(phi), centre[1] + r * math.sin(phi), centre[2]])
        vel = v * e_c + np.array([wind[0], wind[1], 0.0])
        return PathSetpoint(point, vel, v * u_ff * left), u_ff

    def _in_band(self, rel: P3, r: float) -> bool:
        """Lyapunov laws: within eps of C (3D: and of its altitude), with hysteresis out to
        ``HOLD_EXIT_FRACTION`` R (or 3 eps if wider)."""
        e = abs(math.hypot(rel[0], rel[1]) - r)
        if self._cfg.guidance.law == "lyapunov3d":
            e = max(e, abs(rel[2]))
        eps = self._cfg.guidance.eps_m
        band = max(3.0 * eps, HOLD_EXIT_FRACTION * r) if self._holding else eps
        self._holding = e < band
        return self._holding

    def _turning_centre_offset(self, rel: P3, heading: float, r: float) -> P2:
        """c - c': from the vehicle's turning centre (turning at u_max the orbit's way) to C's."""
        sr = self._sign * r
        return -(rel[0] + sr * -math.sin(heading)), -(rel[1] + sr * math.cos(heading))

    def _slide_turn_rate(self, offset: P2, heading: float) -> float:
        """Hold C when R = r_min (no tighter turn left to correct with): keep turning at u_max,
        and when the heading points from the vehicle's own turning centre c' toward C's
        centre, fly straight for |c - c'|: a straight piece slides c' along the heading.
        Flown as the mean turn rate over the control period (turn, then straight)."""
        sg = self._sign
        u_max = self._speed / self._r_min
        dt = self._laws.control_period_s
        dist = math.hypot(offset[0], offset[1])
        if dist < SLIDE_DEADBAND_M:
            return sg * u_max
        # heading still to turn (in the orbit's sense) until it points along c - c'
        psi = (sg * (math.atan2(offset[1], offset[0]) - heading)) % (2.0 * math.pi)
        if psi > 2.0 * math.pi - 1e-3:
            psi = 0.0
        t_turn = psi / u_max
        if t_turn >= dt:
            return sg * u_max
        t_straight = min(dist / self._speed, dt - t_turn)
        return sg * u_max * (dt - t_straight) / dt

    # -- output styles -----------------------------------------------------------------------

    def _path(
        self,
        pos: P3,
        heading: float,
        attitude: NDArray[np.float64] | None,
        centre: P3,
        turn_rate_rad_s: float,
        wind: P2,
    ) -> PathSetpoint:
        """The path the law flies from here: through the vehicle's position, along its ground
        velocity V e(theta) + W, curving with the air-mass turn's acceleration V w (left normal).

        Whatever the law (§3 plan, eq. 2.4, eq. 2.9-2.11's yaw rate, the circle hold), the
        autopilot's path follower then turns at the commanded rate: a lateral-acceleration
        interface that keeps the autopilot's own height and airspeed control (PX4: TECS).
        The altitude is C's; lyapunov3d's climb enters through the velocity's up component.
        """
        v = self._speed
        e = np.array([math.cos(heading), math.sin(heading), 0.0])
        left = np.array([-math.sin(heading), math.cos(heading), 0.0])
        vel = v * e + np.array([wind[0], wind[1], 0.0])
        if self._cfg.guidance.law == "lyapunov3d":
            assert attitude is not None
            vel[2] = v * float(attitude[2, 0])
        point = np.array([pos[0], pos[1], centre[2]])
        return PathSetpoint(point, vel, v * turn_rate_rad_s * left)

    def _lookahead_m(self) -> float:
        o = self._cfg.output
        return o.lookahead_m if o.lookahead_m is not None else o.lookahead_s * self._speed

    def _setpoint(
        self,
        rel: P3,
        heading: float,
        centre: P3,
        radius_m: float,
        turn: float,
        body: Vec3 | None,
        radial_m: float,
        centre_vel: P3,
        v_c: P2,
    ) -> tuple[Setpoint, str]:
        style = self._cfg.output.style
        if style == "rates":
            if body is None:
                body = coordinated_body_rates(turn, self._speed, self._cfg.vehicle.turn_efficiency)
            return RateSetpoint(turn, body, self._speed), "rates"
        if style == "autopilot-loiter":
            return LoiterSetpoint(np.array(centre), radius_m, self._sign > 0), "loiter"
        ahead = self._lookahead_m()
        tau = ahead / self._speed  # the lookahead as a time
        on_circle = abs(math.hypot(rel[0], rel[1]) - radius_m) < max(
            self._cfg.guidance.eps_m, 0.02 * radius_m
        )
        if on_circle:
            # As far round C as the aircraft gets in the lookahead time, relative to the moving
            # centre (slower when flying with it, faster against it).
            phi = math.atan2(rel[1], rel[0])
            _, phi_rate = self._hold_course(phi, radius_m, radius_m, v_c)
            arc_m = abs(phi_rate) * radius_m * tau
            x, y = self._ahead_on_circle(rel[0], rel[1], radius_m, arc_m)
            ahead = arc_m
        elif self._cfg.guidance.law in SYNTHESIS_LAWS or self._damped_3d:
            # (damped lyapunov3d turns as the smooth synthesis does: its carrot is on the plan)
            x, y = self._ahead_on_plan(rel[0], rel[1], heading, radius_m, ahead)
        else:
            x, y = self._ahead_on_law(rel[0], rel[1], heading, radius_m, ahead)
        d = math.hypot(x, y)
        if d > 0.0 and abs(d - radius_m) <= 0.01 * radius_m:
            # A carrot on C, an arc L ahead: homing on it, the aircraft flies the chords, whose
            # midpoints lie at R cos(L / 2R) (measured on ArduPlane SITL: R 200 m, L 188 m ->
            # 180.8 m flown). On R / cos(L / 2R) the chords' midpoints lie on C.
            scale = 1.0 / math.cos(min(ahead / (2.0 * radius_m), CARROT_MAX_HALF_ANGLE_RAD))
            # and where C will be by the time the aircraft gets there (L / V later)
            x = x * scale + centre_vel[0] * tau
            y = y * scale + centre_vel[1] * tau
        return WaypointSetpoint(np.array([centre[0] + x, centre[1] + y, centre[2]])), "waypoints"

    def _ahead_on_circle(
        self, x: float, y: float, radius_m: float, ahead_m: float
    ) -> tuple[float, float]:
        phi = math.atan2(y, x) + self._sign * ahead_m / radius_m
        return radius_m * math.cos(phi), radius_m * math.sin(phi)

    def _ahead_on_plan(
        self, x: float, y: float, heading: float, radius_m: float, ahead_m: float
    ) -> tuple[float, float]:
        plan = plan_to_circle(x, y, heading, self._r_min, self._speed, self._dir, radius_m)
        t_ahead = ahead_m / self._speed
        if t_ahead <= plan.time_s:
            px, py, _ = fly_segments(x, y, heading, plan.segments, self._speed, t_ahead)
            return px, py
        ex, ey, _ = fly_segments(x, y, heading, plan.segments, self._speed)
        return self._ahead_on_circle(ex, ey, radius_m, (t_ahead - plan.time_s) * self._speed)

    def _ahead_on_law(
        self, x: float, y: float, heading: float, radius_m: float, ahead_m: float
    ) -> tuple[float, float]:
        """The 2D Lyapunov law flown forward (exact arcs) for the lookahead time."""
        t_left = ahead_m / self._speed
        dt = min(self._sim_dt_s, t_left)
        th = heading
        while t_left > 1e-9:
            h = min(dt, t_left)
            w = self._laws.turn_rate_2d(x, y, th, radius_m, None)
            if abs(w * h) < 1e-9:
                x += self._speed * h * math.cos(th)
                y += self._speed * h * math.sin(th)
            else:
                th1 = th + w * h
                x += self._speed / w * (math.sin(th1) - math.sin(th))
                y -= self._speed / w * (math.cos(th1) - math.cos(th))
                th = th1
            t_left -= h
        return x, y


def _floats3(v: Sequence[float] | NDArray[np.float64]) -> P3:
    """(x, y, z) of a 3-vector as floats (an array's through one ``tolist``)."""
    if isinstance(v, np.ndarray):
        x, y, z = v.tolist()
        return float(x), float(y), float(z)
    return float(v[0]), float(v[1]), float(v[2])


def _minus(x: float, y: float, z: float, c: P3) -> P3:
    """(x, y, z) - c."""
    return x - c[0], y - c[1], z - c[2]


def _wrap(angle_rad: float) -> float:
    """Wrap to (-pi, pi]."""
    return math.pi - (math.pi - angle_rad) % (2.0 * math.pi)
