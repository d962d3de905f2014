"""CompanionCore: the sans-I/O daemon core (issue 6 "The loop", paper §4.2 STEP 0-4).

The link layer hands in decoded samples (``on_*``) and calls :meth:`CompanionCore.step` at the
configured rate with the current vehicle time; the core answers with a :class:`CoreOutput`. It
never reads a clock, a socket or a file: every method takes the time handed to it.

Per step: the envelope monitor (``envelope.py``) judges the engaged vehicle, then supervision
(``supervisor.TABLE``) decides the action; TRACK / PREDICT run the §4.2
loop (``tracking.Tracker``) on the estimator's prediction, HOLD loiters at the last good
estimate, NONE sends nothing. Status texts come from the table; NAMED_VALUE_FLOATs
("radial_err", "t_star") at ``log.named_value_rate_hz``; ``log_row`` is one steps.csv row
(docs/architecture.md "Log directory").
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TypeVar

from companion.config import Config
from companion.core_types import (
    AttitudeTargetEcho,
    AutopilotStatus,
    CoreOutput,
    LoiterSetpoint,
    Setpoint,
    StatusText,
    SupervisionState,
    TargetSample,
    Vec3,
    VehicleSample,
)
from companion.envelope import EnvelopeMonitor, Trip
from companion.estimation import TargetEstimator, TargetPrediction
from companion.radius import RadiusPolicy
from companion.supervisor import Action, Supervisor, SupervisorInputs
from companion.tracking import Tracker, TrackResult
from companion.validation import finite

STEPS_CSV_COLUMNS = (
    "t_s",
    "state",
    "veh_e_m",
    "veh_n_m",
    "veh_u_m",
    "veh_heading_rad",
    "veh_speed_m_s",
    "tgt_e_m",
    "tgt_n_m",
    "tgt_u_m",
    "tgt_vel_e_m_s",
    "tgt_vel_n_m_s",
    "tgt_cov_ee_m2",
    "tgt_cov_nn_m2",
    "tgt_cov_en_m2",
    "t_star_s",
    "centre_e_m",
    "centre_n_m",
    "centre_u_m",
    "circle_radius_m",
    "cmd_turn_rate_rad_s",
    "cmd_kind",
    "radial_error_m",
    "veh_airspeed_m_s",
    "envelope",
)
ENGAGED = (SupervisionState.TRACKING, SupervisionState.PREDICTING, SupervisionState.HOLDING)


_T = TypeVar("_T")


def _remembered(
    now: dict[float, _T], before: dict[float, _T], t_s: float, compute: Callable[[float], _T]
) -> _T:
    """``compute(t_s)`` remembered by time: this step's, else the last step's (the tracker's
    countdown asks for the same absolute time again), else computed."""
    value = now.get(t_s)
    if value is None:
        value = before.get(t_s)
        if value is None:
            value = compute(t_s)
        now[t_s] = value
    return value


class CompanionCore:
    """Estimator + supervisor + tracker; pure, one instance per daemon run."""

    def __init__(self, config: Config) -> None:
        self.config = config
        self.estimator = TargetEstimator(
            pos_std_m=config.target.pos_std_m, model=config.target.model
        )
        self.supervisor = Supervisor()
        self.tracker = Tracker(config)
        self.radius_policy = RadiusPolicy(config.guidance, config.vehicle)
        self.envelope = EnvelopeMonitor(
            config.envelope, config.vehicle, config.output.style, config.guidance.law
        )
        self.last_trip: Trip | None = None
        self._heartbeats_since_sample = 0
        self._prev_state = SupervisionState.DISENGAGED
        self._vehicle: VehicleSample | None = None
        self._status: AutopilotStatus | None = None
        self._attitude_target: AttitudeTargetEcho | None = None
        self._link_up = True
        self._altitude_m: float | None = None  # 2D circle altitude latched at engagement
        self._hold_centre: Vec3 | None = None
        self._hold_radius_m: float | None = None
        self._last_named_t_s: float | None = None
        # Forecasts of the unchanged filter, by time: the tracker's countdown between t*
        # re-solves asks for the same absolute time every step. This step's and the last's.
        self._preds: dict[float, TargetPrediction] = {}
        self._preds_prev: dict[float, TargetPrediction] = {}
        # ... and of their means alone, which is all the tracker reads ahead
        self._means: dict[float, tuple[Vec3, Vec3]] = {}
        self._means_prev: dict[float, tuple[Vec3, Vec3]] = {}

    # -- inputs ------------------------------------------------------------------------------

    def on_vehicle(self, s: VehicleSample) -> None:
        self._vehicle = s
        self._heartbeats_since_sample = 0

    def on_target(self, s: TargetSample) -> None:
        """Estimator update (§4.2 STEP 0); refused samples are counted in estimator.rejections."""
        self._preds, self._preds_prev = {}, {}
        self._means, self._means_prev = {}, {}
        self.estimator.update(s.t_s, s.pos_enu_m, s.vel_enu_m_s)

    def _predict(self, t_s: float) -> TargetPrediction:
        """``estimator.predict``, remembered while the filter is unchanged (callers copy)."""
        return _remembered(self._preds, self._preds_prev, t_s, self.estimator.predict)

    def _predict_mean(self, t_s: float) -> tuple[Vec3, Vec3]:
        """``_predict(t_s)``'s position and velocity (``estimator.predict_mean``: bit-equal,
        without the covariance), remembered the same way (callers copy)."""
        return _remembered(self._means, self._means_prev, t_s, self.estimator.predict_mean)

    def on_attitude_target(self, s: AttitudeTargetEcho) -> None:
        """The autopilot's report of its own attitude setpoint (the envelope's setpoint check)."""
        self._attitude_target = s

    def on_autopilot_status(self, s: AutopilotStatus) -> None:
        self._status = s
        self._heartbeats_since_sample += 1

    def on_link(self, connected: bool, t_s: float) -> None:
        """Heartbeat lost / regained. After a loss the old mode and arming state are not believed:
        a HEARTBEAT received after the regain must say the engage conditions hold again."""
        finite("t_s", t_s)
        self._link_up = bool(connected)
        if not connected:
            self._status = None

    def set_control_period(self, period_s: float) -> None:
        """The daemon steps every ``period_s`` of vehicle time: 1 / output.rate_hz (the
        default), or the period of a stream rate lowered after a refusal (link/stream_rate.py)."""
        self.tracker.set_control_period(period_s)

    # -- step --------------------------------------------------------------------------------

    def _inputs(
        self, t_s: float, fresh: bool, pred: TargetPrediction | None, trip: Trip | None
    ) -> SupervisorInputs:
        """``pred``: the target's full prediction, None where no condition reads it (a fresh
        target: ``condition_of`` judges ``prediction_ok`` only for a stale one)."""
        cfg = self.config
        st = self._status
        veh = self._vehicle
        prediction_ok = False
        if pred is not None:
            # largest eigenvalue of the symmetric horizontal block, in closed form
            c = pred.pos_cov_m2
            a, b, d = float(c[0, 0]), float(c[1, 0]), float(c[1, 1])
            lam = 0.5 * (a + d) + math.hypot(0.5 * (a - d), b)
            prediction_ok = math.sqrt(max(lam, 0.0)) < cfg.target.max_predict_std_m
        return SupervisorInputs(
            link_up=self._link_up,
            armed=st is not None and st.armed,
            in_engage_mode=st is not None and st.in_engage_mode,
            vehicle_fresh=veh is not None and t_s - veh.t_s <= cfg.link.heartbeat_timeout_s,
            target_known=self.estimator.initialised,
            target_fresh=fresh,
            prediction_ok=prediction_ok,
            envelope_trip=trip.text if trip is not None else None,
        )

    def step(self, t_s: float, *, log_row: bool = True) -> CoreOutput:
        """One control step at vehicle time ``t_s`` (§4.2 STEP 1-3 under supervision);
        ``log_row=False``: no steps.csv row (the daemon without a log directory)."""
        t = finite("t_s", t_s)
        self._preds_prev, self._preds = self._preds, {}
        self._means_prev, self._means = self._means, {}
        known = self.estimator.initialised
        last = self.estimator.last_update_t_s
        fresh = last is not None and t - last <= self.config.target.lost_after_s
        # The target now. Tracking reads its mean alone; the covariance is computed only where
        # it is read, a stale target's judgement and the log row (the young IMM track's mixture
        # of full covariances, 7 models, is most of a step's forecast).
        pred = self._predict(t) if known and (log_row or not fresh) else None
        now: tuple[Vec3, Vec3] | None = None
        if pred is not None:
            now = pred.pos_enu_m, pred.vel_enu_m_s
        elif known:
            now = self._predict_mean(t)
        veh = self._vehicle
        trip = None
        if self.supervisor.state in ENGAGED:
            trip = self.envelope.check(t, veh, self._heartbeats_since_sample, self._attitude_target)
        decision = self.supervisor.step(self._inputs(t, fresh, pred, trip))
        if decision.state is SupervisionState.TRIPPED and trip is not None:
            self.last_trip = trip
        else:
            trip = None
        setpoint: Setpoint | None = None
        result: TrackResult | None = None
        if decision.action is Action.NONE or veh is None or now is None:
            self._disengage()
        elif decision.action is Action.HOLD:
            setpoint = self._hold(t, now[1], veh)
            assert self._hold_centre is not None
            self.envelope.note_hold(float(veh.pos_enu_m[2]), float(self._hold_centre[2]))
        else:
            self._hold_centre = None
            result = self._track(t, now, veh)
            setpoint = result.setpoint
            self.envelope.note_track(
                t,
                vehicle_height_m=float(veh.pos_enu_m[2]),
                height_m=float(result.centre_enu_m[2]),
                turn_rate_rad_s=result.turn_rate_rad_s,
                t_star_s=result.t_star_s,
                radial_error_m=result.radial_error_m,
                radius_m=result.radius_m,
                replanned=decision.state is not self._prev_state,
            )
        self._prev_state = decision.state
        texts: tuple[StatusText, ...] = decision.status_texts
        named = self._named_values(t, result)
        row: dict[str, float | str] = {}
        if log_row:
            row = self._log_row(t, decision.state, veh, pred, result, setpoint)
            if trip is not None:
                row["envelope"] = trip.text
        return CoreOutput(
            state=decision.state,
            setpoint=setpoint,
            status_texts=texts,
            named_values=named,
            log_row=row,
        )

    def _disengage(self) -> None:
        self.tracker.reset()
        self.envelope.reset()
        self._altitude_m = None
        self._hold_centre = None

    def _circle_altitude(self, veh: VehicleSample) -> float:
        g = self.config.guidance
        if g.altitude_m is not None:
            return g.altitude_m
        if self._altitude_m is None:
            self._altitude_m = float(veh.pos_enu_m[2])
        return self._altitude_m

    def _radius(self, t: float, target_vel_enu_m_s: Vec3, veh: VehicleSample) -> float:
        return self.radius_policy.update(
            t, target_vel_enu_m_s, veh.vel_enu_m_s, veh.heading_rad, veh.airspeed_m_s
        )

    def _track(self, t: float, now: tuple[Vec3, Vec3], veh: VehicleSample) -> TrackResult:
        radius = self._radius(t, now[1], veh)
        alt = None if self.config.guidance.law == "lyapunov3d" else self._circle_altitude(veh)
        wind = self.radius_policy.wind_enu_m_s

        def predict(tt: float) -> tuple[Vec3, Vec3]:
            return now if tt == t else self._predict_mean(tt)

        return self.tracker.step(t, veh, predict, radius, altitude_m=alt, wind_enu_m_s=wind)

    def _hold(self, t: float, target_vel_enu_m_s: Vec3, veh: VehicleSample) -> LoiterSetpoint:
        """Loiter at the last good estimate: the filtered position at the last accepted sample."""
        if self._hold_centre is None:
            last = self.estimator.last_update_t_s
            c = self._predict(last if last is not None else t).pos_enu_m.copy()
            g = self.config.guidance
            if g.law == "lyapunov3d":
                c[2] += g.height_above_target_m
            else:
                c[2] = self._circle_altitude(veh)
            self._hold_centre = c
            self._hold_radius_m = self._radius(t, target_vel_enu_m_s, veh)
        assert self._hold_radius_m is not None
        return LoiterSetpoint(
            self._hold_centre.copy(), self._hold_radius_m, self.config.guidance.direction == "ccw"
        )

    # -- telemetry ---------------------------------------------------------------------------

    def _named_values(self, t: float, result: TrackResult | None) -> tuple[tuple[str, float], ...]:
        rate = self.config.log.named_value_rate_hz
        if result is None or rate <= 0.0:
            return ()
        if self._last_named_t_s is not None and t - self._last_named_t_s < 1.0 / rate - 1e-9:
            return ()
        self._last_named_t_s = t
        out: list[tuple[str, float]] = [("radial_err", result.radial_error_m)]
        if math.isfinite(result.t_star_s):
            out.append(("t_star", result.t_star_s))
        return tuple(out)

    def _log_row(
        self,
        t: float,
        state: SupervisionState,
        veh: VehicleSample | None,
        pred: TargetPrediction | None,
        result: TrackResult | None,
        setpoint: Setpoint | None,
    ) -> dict[str, float | str]:
        """One steps.csv row; unknown values are empty strings, never NaN."""
        row: dict[str, float | str] = dict.fromkeys(STEPS_CSV_COLUMNS, "")
        row["t_s"] = t
        row["state"] = state.value
        if veh is not None:
            row.update(
                veh_e_m=float(veh.pos_enu_m[0]),
                veh_n_m=float(veh.pos_enu_m[1]),
                veh_u_m=float(veh.pos_enu_m[2]),
                veh_heading_rad=float(veh.heading_rad),
                veh_speed_m_s=float(math.hypot(veh.vel_enu_m_s[0], veh.vel_enu_m_s[1])),
                veh_airspeed_m_s=float(veh.airspeed_m_s),
            )
        if pred is not None:
            row.update(
                tgt_e_m=float(pred.pos_enu_m[0]),
                tgt_n_m=float(pred.pos_enu_m[1]),
                tgt_u_m=float(pred.pos_enu_m[2]),
                tgt_vel_e_m_s=float(pred.vel_enu_m_s[0]),
                tgt_vel_n_m_s=float(pred.vel_enu_m_s[1]),
                tgt_cov_ee_m2=float(pred.pos_cov_m2[0, 0]),
                tgt_cov_nn_m2=float(pred.pos_cov_m2[1, 1]),
                tgt_cov_en_m2=float(pred.pos_cov_m2[0, 1]),
            )
        row["cmd_kind"] = "none"
        if result is not None:
            row.update(
                t_star_s=result.t_star_s if math.isfinite(result.t_star_s) else "inf",
                centre_e_m=float(result.centre_enu_m[0]),
                centre_n_m=float(result.centre_enu_m[1]),
                centre_u_m=float(result.centre_enu_m[2]),
                circle_radius_m=result.radius_m,
                cmd_turn_rate_rad_s=result.turn_rate_rad_s,
                cmd_kind=result.kind,
                radial_error_m=result.radial_error_m,
            )
        elif isinstance(setpoint, LoiterSetpoint) and veh is not None:
            c = setpoint.centre_enu_m
            row.update(
                centre_e_m=float(c[0]),
                centre_n_m=float(c[1]),
                centre_u_m=float(c[2]),
                circle_radius_m=setpoint.radius_m,
                cmd_kind="hold",
                radial_error_m=abs(
                    math.hypot(veh.pos_enu_m[0] - c[0], veh.pos_enu_m[1] - c[1]) - setpoint.radius_m
                ),
            )
        return row


__all__ = ["ENGAGED", "STEPS_CSV_COLUMNS", "CompanionCore"]
