"""The envelope monitor (issue 13): does the aircraft do what it is told?

Pure: a function of the samples, the commands and the times handed to it. The core asks
:meth:`EnvelopeMonitor.check` once per engaged step, before supervision decides; a :class:`Trip`
makes the supervisor stop the setpoints that very step (``supervisor.TABLE``, state TRIPPED) and
latch until the pilot enters the engage mode again. The autopilot's own timeout then takes over,
as it does for any companion that falls silent: ArduPlane's GUIDED_TIMEOUT (the forced roll
lapses and the plane loiters at its guided point), PX4's COM_OF_LOSS_T offboard-loss failsafe.
The monitor mirrors what the autopilots check on their own side (ArduPlane's fence:
FENCE_ALT_MIN / FENCE_ALT_MAX, its ARSPD_FBW_MIN; PX4's offboard loss), for the one thing they
cannot know: whether the companion's commands make sense for this airframe.

Checks, first trip wins (keys: ``envelope.*``, docs/config.md; tuning: docs/operations.md):

- telemetry: no vehicle sample for ``stale_telemetry_s`` while :data:`STALE_HEARTBEATS`
  heartbeats arrived since the last one (samples stopped, the link did not);
- setpoint: the autopilot reports its own attitude setpoint non-finite (ATTITUDE_TARGET's q,
  received and stamped within ``stale_telemetry_s``: PX4 re-sends an old setpoint, frozen,
  while none is published): its attitude loop flies no command at all. PX4
  v1.16 locked q_d at NaN on entering OFFBOARD in one flight of four (a zero-velocity path
  normalised from its stale HOLD triplet poisons TECS's pitch integrator, TECS.cpp); the bank
  of HOLD was kept and the turn check needed 6.6 s;
- height: outside [min(h_engaged, h_cmd) - band, max(h_engaged, h_cmd) + band], h_cmd the
  circle's (or the hold's) height; h_engaged is forgotten once within the band of h_cmd;
- airspeed: outside [floor, ceiling] for ``airspeed_time_s``; until the airspeed has once been
  inside (at most :data:`ENGAGED_AIRSPEED_SETTLE_S`, and not while sinking), the floor is at
  most :data:`ENGAGED_AIRSPEED_FRACTION` of the engaged airspeed;
- response (rates and path styles only: the others hand the autopilot a point to navigate to):
  the measured turn rate (nose heading differentiated over ~0.5 s) against the expected one, the
  commanded turn rate through a first-order lag ``response_lag_s``; while the expected rate is
  at least :data:`JUDGED_TURN_FRACTION` of V / r_min, a step is bad when the measured rate along
  it is below ``response_fraction`` of it (wrong sign included). Bad time adds, good time
  subtracts (never below 0); ``response_time_s`` of net bad time trips;
- progress, before capture, time-optimal and smooth laws only (t* is the exact minimum time of a
  plan that the aircraft flies, so t + t* stays put while it does; smooth slips at most delta/4
  of the time flown; the Lyapunov laws' t* is the
  closed loop flown forward to a centre that moves, and grows ~2 s per s on a convoy while the
  law converges): arrival t + t* slips more than ``progress_margin_s`` behind the earliest
  arrival planned since the plan (re)started, or t* is infinite that long;
- orbit, after capture (radial error within ``orbit_error_fraction`` R once): beyond that
  bound, the time-optimal law's way back is judged by progress as above (the earliest arrival
  counted from leaving the bound); the other laws' radial error may stay beyond it for
  ``orbit_error_time_s`` without a break.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from companion.config import SYNTHESIS_LAWS, EnvelopeConfig, VehicleConfig
from companion.core_types import AttitudeTargetEcho, VehicleSample

# Heartbeats counted since the last vehicle sample before stale telemetry is believed: one can
# be in flight with the last sample when a link drops; two span a heartbeat period (1 Hz).
STALE_HEARTBEATS = 2
ENGAGED_AIRSPEED_FRACTION = 0.9  # of the engaged airspeed: the floor while it has not settled
ENGAGED_AIRSPEED_SETTLE_S = 60.0  # ... for at most this long (the SIH airplane: ~60 s)
SETTLING_SINK_MAX_M_S = 1.5  # ... and never while sinking faster than this
# The response is judged only while the expected turn is at least this fraction of V / r_min.
JUDGED_TURN_FRACTION = 0.3
# Measured turn rate: the heading change over the samples of the last RATE_WINDOW_S (at least
# RATE_MIN_SPAN_S of them, so 10-50 Hz attitude noise averages out).
RATE_WINDOW_S = 0.6
RATE_MIN_SPAN_S = 0.3
RESPONSE_STYLES = ("rates", "path")
PREFIX = "envelope: "


@dataclass(frozen=True)
class Trip:
    """Why the monitor tripped: the check's name, the STATUSTEXT (<= 50 chars), the time."""

    check: str  # telemetry / setpoint / height / airspeed / response / progress / orbit
    text: str
    t_s: float


def _wrap_pi(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


class EnvelopeMonitor:
    """One engagement's monitor: :meth:`reset` when disengaged, :meth:`check` each engaged step,
    :meth:`note_track` / :meth:`note_hold` with what that step commanded."""

    def __init__(
        self, cfg: EnvelopeConfig, vehicle: VehicleConfig, style: str, law: str = "time-optimal"
    ) -> None:
        self.cfg = cfg
        # smooth: its T falls at >= 1 - delta/4 of real time (smoothed_synthesis)
        self.judges_progress = law in SYNTHESIS_LAWS
        self.floor_m_s, self.ceiling_m_s = cfg.airspeed_limits_m_s(vehicle.airspeed_m_s)
        self.judged_turn_rad_s = JUDGED_TURN_FRACTION * vehicle.turn_rate_max_rad_s
        self.judges_response = style in RESPONSE_STYLES
        self.reset()

    def reset(self) -> None:
        """Forget the engagement (the next :meth:`check` starts a new one)."""
        self._last_t_s: float | None = None
        self._engaged_height_m: float | None = None
        self._cmd_height_m: float | None = None
        self._airspeed_bad_since_s: float | None = None
        self._engaged_airspeed_m_s: float | None = None  # forgotten once inside the band
        self._engaged_airspeed_t_s = 0.0
        # (t_s, heading, heading unwrapped): the unwrapped one is the running sum of the
        # wrapped steps, so the window's turn is its last minus its first (O(1) per step)
        self._headings: deque[tuple[float, float, float]] = deque()
        self._last_sample_t_s: float | None = None
        self._cmd_turn_rad_s: float | None = None  # in force since the last step
        self._expected_rad_s: float | None = None
        self._response_bad_s = 0.0
        self._best_arrival_s: float | None = None
        self._inf_since_s: float | None = None
        self._arrival_s = 0.0
        self._t_star_s = 0.0
        self._captured = False
        self._orbit_bad_since_s: float | None = None
        self._orbit_error_m = 0.0
        self._radius_m = 0.0
        self._plan_fresh = True

    # -- what was commanded ----------------------------------------------------------------------

    def note_track(
        self,
        t_s: float,
        *,
        vehicle_height_m: float,
        height_m: float,
        turn_rate_rad_s: float,
        t_star_s: float,
        radial_error_m: float,
        radius_m: float,
        replanned: bool = False,
    ) -> None:
        """A §4.2 step's command (``replanned``: the plan restarted, e.g. the target was
        reacquired, so earlier arrivals are no promise any more). The first note of an
        engagement fixes the engaged height (``vehicle_height_m``)."""
        if self._engaged_height_m is None:
            self._engaged_height_m = vehicle_height_m
        self._cmd_height_m = height_m
        self._cmd_turn_rad_s = turn_rate_rad_s if self.judges_response else None
        if replanned or self._plan_fresh:
            self._best_arrival_s = None
            self._inf_since_s = None
            self._plan_fresh = False
            # a new approach (a teleported or reacquired target): judged by progress until on C
            # again (the 6 h soak tripped "off circle" during a 553 m teleport's recapture)
            self._captured = False
            self._orbit_bad_since_s = None
        if radial_error_m <= self.cfg.orbit_error_fraction * radius_m:
            self._captured = True
        if self._captured:
            beyond = radial_error_m > self.cfg.orbit_error_fraction * radius_m
            self._orbit_error_m, self._radius_m = radial_error_m, radius_m
            if not beyond:
                self._orbit_bad_since_s = None
                self._best_arrival_s = None
                self._inf_since_s = None
                return
            if self._orbit_bad_since_s is None:
                self._orbit_bad_since_s = t_s
            # beyond the bound, the way back is a plan like any approach: judged by progress
            # too (a reversed roll after capture makes the plan's command chatter, which the
            # response check hardly judges; the 6 h soak flew 460 m out in 25 s untripped)
        if not self.judges_progress:
            return
        if math.isfinite(t_star_s):
            self._inf_since_s = None
            arrival = t_s + t_star_s
            if self._best_arrival_s is None or arrival < self._best_arrival_s:
                self._best_arrival_s = arrival
            self._arrival_s, self._t_star_s = arrival, t_star_s
        elif self._inf_since_s is None:
            self._inf_since_s = t_s

    def note_hold(self, vehicle_height_m: float, height_m: float) -> None:
        """A hold (loiter at the last estimate): the autopilot navigates, only height and
        airspeed are judged; the plan restarts when tracking resumes."""
        if self._engaged_height_m is None:
            self._engaged_height_m = vehicle_height_m
        self._cmd_height_m = height_m
        self._cmd_turn_rad_s = None
        self._expected_rad_s = None
        self._plan_fresh = True
        self._orbit_bad_since_s = None

    # -- the checks ------------------------------------------------------------------------------

    def check(
        self,
        t_s: float,
        vehicle: VehicleSample | None,
        heartbeats_since_sample: int,
        attitude_target: AttitudeTargetEcho | None = None,
    ) -> Trip | None:
        """Judge the step at ``t_s``; a :class:`Trip` or None. Disabled: always None.
        ``attitude_target``: the autopilot's latest report of its own attitude setpoint."""
        if not self.cfg.enabled or vehicle is None:
            return None
        dt = 0.0 if self._last_t_s is None else max(0.0, t_s - self._last_t_s)
        self._last_t_s = t_s
        if (
            attitude_target is not None
            and not attitude_target.q_finite
            and t_s - attitude_target.t_s <= self.cfg.stale_telemetry_s
            and abs(t_s - attitude_target.setpoint_t_s) <= self.cfg.stale_telemetry_s
        ):
            return self._trip("setpoint", "autopilot attitude setpoint NaN", t_s)
        age = t_s - vehicle.t_s
        if age > self.cfg.stale_telemetry_s:
            if heartbeats_since_sample >= STALE_HEARTBEATS:
                return self._trip("telemetry", f"no vehicle state for {age:.1f} s", t_s)
            return None
        new_sample = self._last_sample_t_s is None or vehicle.t_s > self._last_sample_t_s
        if new_sample:
            self._last_sample_t_s = vehicle.t_s
            th = vehicle.heading_rad
            last = self._headings[-1] if self._headings else None
            unwrapped = th if last is None else last[2] + _wrap_pi(th - last[1])
            self._headings.append((vehicle.t_s, th, unwrapped))
            while self._headings and self._headings[0][0] < vehicle.t_s - RATE_WINDOW_S:
                self._headings.popleft()
        for trip in (
            self._height(t_s, vehicle),
            self._airspeed(t_s, vehicle),
            self._response(t_s, dt),
            self._progress(t_s),
        ):
            if trip is not None:
                return trip
        return None

    def _trip(self, check: str, what: str, t_s: float) -> Trip:
        return Trip(check, (PREFIX + what)[:50], t_s)

    def _height(self, t_s: float, v: VehicleSample) -> Trip | None:
        h = float(v.pos_enu_m[2])
        if self._engaged_height_m is None:
            self._engaged_height_m = h
        ref = self._cmd_height_m if self._cmd_height_m is not None else self._engaged_height_m
        band = self.cfg.height_band_m
        if abs(h - ref) <= band:
            self._engaged_height_m = ref  # the transit is over: the band is around h_cmd
        lo = min(self._engaged_height_m, ref) - band
        hi = max(self._engaged_height_m, ref) + band
        if lo <= h <= hi:
            return None
        return self._trip("height", f"height {h:.0f} m outside {lo:.0f}..{hi:.0f} m", t_s)

    def _airspeed(self, t_s: float, v: VehicleSample) -> Trip | None:
        """Outside [floor, ceiling] for ``airspeed_time_s``. An engagement that starts slow (PX4
        SIH still accelerating after its climb: 9.6 m/s for a 14 m/s cruise) is judged from
        ENGAGED_AIRSPEED_FRACTION of its engaged airspeed until it has once been inside the
        band (at most ENGAGED_AIRSPEED_SETTLE_S, never while sinking faster than
        SETTLING_SINK_MAX_M_S), as the height check forgets its engaged height: a thrust loss
        still shows."""
        a = v.airspeed_m_s
        if self._engaged_airspeed_m_s is None:
            self._engaged_airspeed_m_s, self._engaged_airspeed_t_s = a, t_s
        floor = self.floor_m_s
        settling = t_s - self._engaged_airspeed_t_s < ENGAGED_AIRSPEED_SETTLE_S
        # slow and sinking is no settling: PX4 with fixed thrust trades height for airspeed
        sinking = float(v.vel_enu_m_s[2]) < -SETTLING_SINK_MAX_M_S
        if self.floor_m_s <= a <= self.ceiling_m_s or not settling or sinking:
            self._engaged_airspeed_m_s = math.inf  # settled: the configured floor from now on
        elif math.isfinite(self._engaged_airspeed_m_s):
            floor = min(floor, ENGAGED_AIRSPEED_FRACTION * self._engaged_airspeed_m_s)
        if floor <= a <= self.ceiling_m_s:
            self._airspeed_bad_since_s = None
            return None
        if self._airspeed_bad_since_s is None:
            self._airspeed_bad_since_s = t_s
        if t_s - self._airspeed_bad_since_s < self.cfg.airspeed_time_s:
            return None
        lo, hi = floor, self.ceiling_m_s
        return self._trip("airspeed", f"airspeed {a:.1f} m/s outside {lo:.0f}..{hi:.0f}", t_s)

    def measured_turn_rate_rad_s(self) -> float | None:
        """d(heading)/dt over the last samples (> 0 left), None without enough of them."""
        if len(self._headings) < 2:
            return None
        (t0, _, u0), (t1, _, u1) = self._headings[0], self._headings[-1]
        if t1 - t0 < RATE_MIN_SPAN_S:
            return None
        return (u1 - u0) / (t1 - t0)  # the sum of the wrapped heading steps over the window

    def _response(self, t_s: float, dt: float) -> Trip | None:
        meas = self.measured_turn_rate_rad_s()
        cmd = self._cmd_turn_rad_s
        if cmd is None or meas is None:
            return None
        if self._expected_rad_s is None:
            self._expected_rad_s = meas  # start from the aircraft's own state
        else:
            tau = self.cfg.response_lag_s
            k = 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)
            self._expected_rad_s += (cmd - self._expected_rad_s) * k
        exp = self._expected_rad_s
        if abs(exp) < self.judged_turn_rad_s:
            return None
        along = meas * math.copysign(1.0, exp)
        if along < self.cfg.response_fraction * abs(exp):
            self._response_bad_s += dt
        else:
            self._response_bad_s = max(0.0, self._response_bad_s - dt)
        if self._response_bad_s < self.cfg.response_time_s:
            return None
        m_deg, e_deg = math.degrees(meas), math.degrees(exp)
        return self._trip("response", f"turn {m_deg:.0f} deg/s, expected {e_deg:.0f}", t_s)

    def _progress(self, t_s: float) -> Trip | None:
        c = self.cfg
        if self._captured:
            since = self._orbit_bad_since_s
            if since is None:
                return None
            # the time-optimal plan's way back is judged by progress alone: a loop that leaves
            # the bound for longer than orbit_error_time_s keeps its promise (the 6 h soak:
            # re-engaged 43 m off C, inside 40 m on the plan's loop, "off circle 165 m for
            # 30 s" with t* counting down); the other laws promise nothing
            if not self.judges_progress and t_s - since >= c.orbit_error_time_s:
                e, r, dt = self._orbit_error_m, self._radius_m, t_s - since
                what = f"off circle {e:.0f} m for {dt:.0f} s, R {r:.0f}"
                return self._trip("orbit", what, t_s)
        if self._inf_since_s is not None and t_s - self._inf_since_s > c.progress_margin_s:
            dt = t_s - self._inf_since_s
            return self._trip("progress", f"no progress, t* inf for {dt:.0f} s", t_s)
        if self._best_arrival_s is None or self._inf_since_s is not None:
            return None
        slip = self._arrival_s - self._best_arrival_s
        if slip <= c.progress_margin_s:
            return None
        what = f"no progress, t* {self._t_star_s:.0f} s, {slip:.0f} s late"
        return self._trip("progress", what, t_s)


__all__ = [
    "ENGAGED_AIRSPEED_FRACTION",
    "JUDGED_TURN_FRACTION",
    "STALE_HEARTBEATS",
    "EnvelopeMonitor",
    "Trip",
]
