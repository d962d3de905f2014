"""The envelope monitor (issue 13): each check's trip and no-trip sides, thresholds, latching."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest

from companion.config import ConfigError, config_warnings, parse_config
from companion.core import CompanionCore
from companion.core_types import (
    AttitudeTargetEcho,
    AutopilotStatus,
    RateSetpoint,
    SupervisionState,
    TargetSample,
    VehicleSample,
)
from companion.envelope import JUDGED_TURN_FRACTION, EnvelopeMonitor, Trip

V = 20.0
R_MIN = 80.0
U_MAX = V / R_MIN
DT = 0.1


def monitor(style: str = "rates", law: str = "time-optimal", **env: Any) -> EnvelopeMonitor:
    cfg = parse_config({"vehicle": {"airspeed_m_s": V, "r_min_m": R_MIN}, "envelope": env})
    return EnvelopeMonitor(cfg.envelope, cfg.vehicle, style, law)


def sample(
    t: float, *, h: float = 100.0, heading: float = 0.0, airspeed: float = V
) -> VehicleSample:
    return VehicleSample(t, np.array([0.0, 0.0, h]), np.array([V, 0.0, 0.0]), heading, airspeed)


def fly(
    m: EnvelopeMonitor,
    seconds: float,
    *,
    t0: float = 0.0,
    cmd: float = 0.0,
    turn: float | None = None,
    h: float | Any = 100.0,
    airspeed: float = V,
    t_star: float | Any = None,
    radial: float = 200.0,
    h_cmd: float = 100.0,
    heading0: float = 0.0,
) -> Trip | None:
    """Steps at 10 Hz: the aircraft turns at ``turn`` (default: as commanded), the core notes
    ``cmd``; ``h`` and ``t_star`` may be functions of the elapsed time (``t_star`` None: an
    arrival planned for t = 1000 s, kept). First trip or None."""
    turn = cmd if turn is None else turn
    n = round(seconds / DT)
    for k in range(n + 1):
        t = t0 + k * DT
        e = k * DT
        hh = h(e) if callable(h) else h
        trip = m.check(t, sample(t, h=hh, heading=heading0 + turn * e, airspeed=airspeed), 0)
        if trip is not None:
            return trip
        ts = 1000.0 - t if t_star is None else t_star(e) if callable(t_star) else t_star
        m.note_track(
            t, vehicle_height_m=hh, height_m=h_cmd, turn_rate_rad_s=cmd, t_star_s=ts,
            radial_error_m=radial, radius_m=R_MIN,
        )  # fmt: skip
    return None


def test_nominal_flight_never_trips() -> None:
    m = monitor()
    assert fly(m, 60.0, cmd=U_MAX, t_star=lambda e: max(0.0, 40.0 - e)) is None


# -- height -----------------------------------------------------------------------------------


def test_height_trips_outside_the_band_and_names_the_values() -> None:
    m = monitor(height_band_m=30.0)
    trip = fly(m, 30.0, h=lambda e: 100.0 - 2.0 * e)  # sinking 2 m/s from the engaged 100 m
    assert trip is not None and trip.check == "height"
    assert trip.text == "envelope: height 70 m outside 70..130 m"
    assert trip.t_s == pytest.approx(15.1, abs=0.11)  # the first step below 70 m
    assert len(trip.text) <= 50


def test_height_inside_the_band_does_not_trip() -> None:
    m = monitor(height_band_m=30.0)
    assert fly(m, 30.0, h=lambda e: 100.0 + 29.0 * math.sin(e)) is None


def test_height_band_spans_the_transit_to_the_commanded_height_then_narrows() -> None:
    m = monitor(height_band_m=30.0)
    # engaged at 100 m, told 200 m: climbing through 150 m is inside [70, 230]
    assert fly(m, 20.0, h=lambda e: 100.0 + 5.0 * e, h_cmd=200.0) is None
    # arrived at 200 m: the band is 170..230 now, so back down at 150 m trips
    trip = fly(m, 30.0, t0=20.1, h=lambda e: 200.0 - 2.0 * e, h_cmd=200.0)
    assert trip is not None and trip.text == "envelope: height 170 m outside 170..230 m"


# -- airspeed -----------------------------------------------------------------------------------


def test_airspeed_floor_default_is_0_8_v_and_needs_the_persistence_time() -> None:
    m = monitor(airspeed_time_s=2.0)
    assert m.floor_m_s == pytest.approx(0.8 * V) and m.ceiling_m_s == pytest.approx(1.5 * V)
    assert fly(m, 1.0) is None  # engaged at cruise
    assert fly(m, 1.9, t0=1.1, airspeed=15.0) is None  # below 16 m/s, but not for 2 s yet
    m = monitor(airspeed_time_s=2.0)
    assert fly(m, 1.0) is None
    trip = fly(m, 5.0, t0=1.1, airspeed=15.0)
    assert trip is not None and trip.check == "airspeed"
    assert trip.t_s == pytest.approx(3.1, abs=0.11)
    assert trip.text == "envelope: airspeed 15.0 m/s outside 16..30"


def test_an_engagement_that_starts_slow_is_judged_from_its_engaged_airspeed() -> None:
    """Real PX4 SIH engaged at 9.6 m/s for a 14 m/s cruise, still accelerating after its climb:
    until the airspeed is once inside (at most 60 s) the floor is 0.9 x the engaged airspeed."""
    accelerating = monitor(airspeed_time_s=2.0)
    for k in range(40):  # 14 -> 18 m/s over 40 s, below the 16 m/s floor for 20 s
        assert fly(accelerating, 0.9, t0=float(k), airspeed=14.0 + 0.1 * k) is None
    assert fly(accelerating, 3.0, t0=40.0, airspeed=15.0) is not None  # settled: 16 again
    decaying = monitor(airspeed_time_s=2.0)
    assert fly(decaying, 5.0, airspeed=14.0) is None
    trip = fly(decaying, 5.0, t0=5.1, airspeed=12.4)  # a thrust loss: under 0.9 x 14
    assert trip is not None and trip.text == "envelope: airspeed 12.4 m/s outside 13..30"
    # slow and sinking (real PX4 with fixed thrust: 3 m/s down) is no settling: 16 m/s at once
    sinking = monitor(airspeed_time_s=2.0)
    trip = None
    for k in range(40):
        t = 0.1 * k
        s = VehicleSample(
            t, np.array([0.0, 0.0, 100.0 - 3.0 * t]), np.array([V, 0.0, -3.0]), 0.0, 14.0
        )
        trip = trip or sinking.check(t, s, 0)
    assert trip is not None and trip.check == "airspeed" and trip.t_s == pytest.approx(2.0)
    stuck_slow = monitor(airspeed_time_s=2.0)
    assert fly(stuck_slow, 59.0, airspeed=14.0) is None
    trip = fly(stuck_slow, 10.0, t0=59.1, airspeed=14.0)  # 60 s of settling time, then 16
    assert trip is not None and trip.t_s == pytest.approx(62.0, abs=0.2)


def test_airspeed_inside_and_the_configured_limits() -> None:
    assert fly(monitor(), 10.0, airspeed=16.5) is None
    m = monitor(airspeed_min_m_s=17.0, airspeed_max_m_s=22.0, airspeed_time_s=0.0)
    assert fly(m, 0.5) is None
    assert fly(m, 1.0, t0=0.6, airspeed=16.5) is not None
    m = monitor(airspeed_min_m_s=17.0, airspeed_max_m_s=22.0, airspeed_time_s=0.0)
    trip = fly(m, 1.0, airspeed=23.0)
    assert trip is not None and trip.text.startswith("envelope: airspeed 23.0")


def test_airspeed_timer_restarts_when_back_inside() -> None:
    m = monitor(airspeed_time_s=2.0)
    assert fly(m, 1.0) is None  # engaged at cruise: the 16 m/s floor from the start
    for k in range(10):  # 1.5 s low, 0.5 s back inside, repeated: never 2 s in a row
        assert fly(m, 1.4, t0=1.1 + 2.0 * k, airspeed=15.0) is None
        assert fly(m, 0.5, t0=2.6 + 2.0 * k, airspeed=V) is None
    assert fly(m, 3.0, t0=30.0, airspeed=15.0) is not None  # and 2 s in a row trips


# -- response -----------------------------------------------------------------------------------


def test_response_trips_on_a_wrong_sign() -> None:
    m = monitor(response_time_s=5.0, response_lag_s=1.0)
    trip = fly(m, 20.0, cmd=U_MAX, turn=-U_MAX)
    assert trip is not None and trip.check == "response"
    assert trip.text == "envelope: turn -14 deg/s, expected 14"
    # judged once the expected rate passes 0.3 u_max (~0.4 s through the lag), then 5 s bad
    assert 5.0 <= trip.t_s <= 6.5


def test_response_trips_under_half_and_not_at_the_real_arduplane_efficiency() -> None:
    # the airframe turns at 0.4 of what the bank was computed for: under half
    trip = fly(monitor(), 20.0, cmd=U_MAX, turn=0.4 * U_MAX)
    assert trip is not None and trip.check == "response" and trip.t_s < 7.0
    # real ArduPlane SITL turns at 0.70 g tan(bank) / V: never a trip
    assert fly(monitor(), 120.0, cmd=U_MAX, turn=0.7 * U_MAX) is None
    # a fraction of 0.75 makes that a trip (the threshold is the key's)
    assert fly(monitor(response_fraction=0.75), 20.0, cmd=U_MAX, turn=0.7 * U_MAX) is not None


def test_response_ignores_small_commands_and_other_styles() -> None:
    small = 0.9 * JUDGED_TURN_FRACTION * U_MAX
    assert fly(monitor(), 60.0, cmd=small, turn=-small) is None
    for style in ("waypoints", "autopilot-loiter"):
        assert fly(monitor(style), 60.0, cmd=U_MAX, turn=-U_MAX) is None
    trip = fly(monitor("path"), 20.0, cmd=U_MAX, turn=-U_MAX)
    assert trip is not None and trip.check == "response"


def test_response_lag_absorbs_bang_bang_switches() -> None:
    """Full-rate reversals every 4 s, the airframe 0.8 s behind (roll lag): never a trip."""
    m = monitor()
    heading, t = 0.0, 0.0
    cmds: list[float] = []
    for k in range(1200):
        cmd = U_MAX if (k // 40) % 2 == 0 else -U_MAX
        cmds.append(cmd)
        flown = cmds[max(0, k - 8)]
        heading += flown * DT
        assert m.check(t, sample(t, heading=heading), 0) is None, t
        m.note_track(t, vehicle_height_m=100.0, height_m=100.0, turn_rate_rad_s=cmd,
                     t_star_s=math.inf, radial_error_m=1.0, radius_m=R_MIN)  # fmt: skip
        t += DT


def test_response_good_time_pays_back_bad_time() -> None:
    m = monitor(response_time_s=5.0)
    t = 0.0
    for _ in range(10):  # 3 s wrong, 4 s right, repeated: the net bad time stays under 5 s
        assert fly(m, 3.0, t0=t, cmd=U_MAX, turn=-U_MAX, heading0=0.0) is None
        t += 3.1
        assert fly(m, 4.0, t0=t, cmd=U_MAX, turn=U_MAX, heading0=-3.0 * U_MAX) is None
        t += 4.1
    # without the good spells the same bad time trips
    m = monitor(response_time_s=5.0)
    assert fly(m, 7.0, t0=t, cmd=U_MAX, turn=-U_MAX) is not None


# -- progress and orbit ----------------------------------------------------------------------


def test_progress_trips_when_the_arrival_slips_beyond_the_margin() -> None:
    m = monitor(progress_margin_s=20.0)
    # t* constant at 12 s: the arrival slips 1 s per s (the plane flies away banked)
    trip = fly(m, 60.0, t_star=12.0)
    assert trip is not None and trip.check == "progress"
    assert trip.t_s == pytest.approx(20.1, abs=0.11)
    assert trip.text == "envelope: no progress, t* 12 s, 20 s late"


def test_progress_counting_down_or_slipping_within_the_margin_is_fine() -> None:
    assert fly(monitor(), 40.0, t_star=lambda e: 45.0 - e) is None
    # a moving target adds 15 s to the plan, then the plan counts down again
    assert fly(monitor(), 60.0, t_star=lambda e: 60.0 - e + min(e, 15.0)) is None


def test_progress_is_judged_for_the_time_optimal_plan_only() -> None:
    # a Lyapunov law's t* is its closed loop flown forward to a moving centre: no plan
    assert fly(monitor(law="lyapunov2d"), 60.0, t_star=12.0) is None
    m = monitor(law="lyapunov2d", orbit_error_time_s=10.0)  # after capture the orbit is judged
    assert fly(m, 1.0, radial=5.0) is None
    assert fly(m, 20.0, t0=1.1, radial=60.0) is not None


def test_progress_infinite_t_star_trips_after_the_margin() -> None:
    trip = fly(monitor(progress_margin_s=10.0), 30.0, t_star=math.inf)
    assert trip is not None and trip.text == "envelope: no progress, t* inf for 10 s"


def test_orbit_after_capture_trips_only_when_the_error_stays_beyond_the_bound() -> None:
    """The laws without a plan (lyapunov2d here): the radial error beyond the bound."""
    m = monitor(law="lyapunov2d", orbit_error_fraction=0.5, orbit_error_time_s=30.0)
    assert fly(m, 5.0, radial=5.0, t_star=0.0) is None  # captured
    assert fly(m, 29.0, t0=5.1, radial=45.0, t_star=math.inf) is None  # 45 m > 40 m, < 30 s
    assert fly(m, 1.0, t0=34.2, radial=30.0) is None  # back inside: the timer restarts
    trip = fly(m, 40.0, t0=35.3, radial=45.0, t_star=12.0)
    assert trip is not None and trip.check == "orbit"
    assert trip.t_s == pytest.approx(65.3, abs=0.11)
    assert trip.text == "envelope: off circle 45 m for 30 s, R 80"


def test_a_loop_out_of_the_bound_that_keeps_its_promise_is_no_trip() -> None:
    """The 6 h soak: re-engaged 43 m off C, the time-optimal plan's loop passed inside 40 m
    (captured), flew out to 160 m with t* counting down, and the orbit check tripped "off
    circle 165 m for 30 s". The plan's way back is judged by progress alone."""
    m = monitor(orbit_error_fraction=0.5, orbit_error_time_s=30.0, progress_margin_s=20.0)
    assert fly(m, 2.0, radial=36.0, t_star=lambda e: 37.0 - e) is None  # inside: captured
    assert fly(m, 34.0, t0=2.1, radial=150.0, t_star=lambda e: 34.9 - e) is None  # the loop
    assert fly(m, 2.0, t0=36.2, radial=10.0, t_star=0.0) is None  # on C
    # a way back that stops progressing still trips, by progress
    trip = fly(m, 60.0, t0=38.3, radial=60.0, t_star=lambda e: max(1.0, 30.0 - e))
    assert trip is not None and trip.check == "progress"
    assert trip.t_s == pytest.approx(38.3 + 29.0 + 20.1, abs=0.11)


def test_leaving_the_orbit_is_judged_by_progress_from_the_bound() -> None:
    """A reversed roll after capture: the plan's command chatters and the aircraft flies out
    (the 6 h soak: 460 m in 25 s, tripped by nothing). Beyond the bound the way back is an
    approach like any other: the arrival may slip progress_margin_s, counted from leaving."""
    m = monitor(orbit_error_fraction=0.5, orbit_error_time_s=30.0, progress_margin_s=10.0)
    assert fly(m, 5.0, radial=5.0, t_star=0.0) is None  # captured
    # on C t* stays ~0 while t runs: no arrival is kept inside the bound, nothing slips
    assert fly(m, 60.0, t0=5.1, radial=20.0, t_star=3.0) is None
    # beyond it, t* grows 1 s per s: the arrival slips 2 s per s from 65.2 s
    trip = fly(m, 30.0, t0=65.2, radial=60.0, t_star=lambda e: 13.0 + e)
    assert trip is not None and trip.check == "progress"
    assert trip.t_s == pytest.approx(70.3, abs=0.11)
    # t* infinite beyond the bound: the margin too
    m = monitor(orbit_error_fraction=0.5, orbit_error_time_s=30.0, progress_margin_s=10.0)
    assert fly(m, 5.0, radial=5.0, t_star=0.0) is None
    trip = fly(m, 30.0, t0=5.1, radial=60.0, t_star=math.inf)
    assert trip is not None and trip.text == "envelope: no progress, t* inf for 10 s"


def test_a_replan_after_capture_is_judged_by_progress_not_by_the_orbit() -> None:
    """A teleported (or reacquired) target: the plan restarts far from the new C; the orbit check
    waits for the new capture (the 6 h soak tripped "off circle 66 m" during a 553 m teleport's
    recapture), and the progress check judges the approach."""
    m = monitor(orbit_error_fraction=0.1, orbit_error_time_s=30.0, progress_margin_s=20.0)
    assert fly(m, 5.0, radial=1.0, t_star=0.0) is None  # captured
    t = 5.1
    m.check(t, sample(t), 0)
    m.note_track(
        t, vehicle_height_m=100.0, height_m=100.0, turn_rate_rad_s=0.0, t_star_s=40.0,
        radial_error_m=470.0, radius_m=R_MIN, replanned=True,
    )  # fmt: skip
    # 40 s of approach, t* counting down as it should: no trip, although far off C for > 30 s
    assert fly(m, 39.0, t0=5.2, radial=400.0, t_star=lambda e: 39.9 - e) is None
    # an approach that stops progressing still trips
    trip = fly(m, 60.0, t0=44.3, radial=300.0, t_star=30.0)
    assert trip is not None and trip.check == "progress"


# -- stale telemetry --------------------------------------------------------------------------


def test_stale_telemetry_needs_heartbeats_after_the_last_sample() -> None:
    m = monitor(stale_telemetry_s=1.0)
    s = sample(0.0)
    assert m.check(0.0, s, 0) is None
    assert m.check(1.5, s, 1) is None  # one heartbeat could share the link drop's moment
    m = monitor(stale_telemetry_s=1.0)
    m.check(0.0, s, 0)
    assert m.check(0.9, s, 3) is None  # not stale yet
    trip = m.check(1.2, s, 2)
    assert trip is not None and trip.check == "telemetry"
    assert trip.text == "envelope: no vehicle state for 1.2 s"


def test_setpoint_trips_on_a_fresh_nonfinite_attitude_setpoint_only() -> None:
    m = monitor(stale_telemetry_s=1.0)
    s = sample(0.0)
    assert m.check(0.0, s, 0, AttitudeTargetEcho(0.0, True, 0.0)) is None
    assert m.check(0.1, s, 0, None) is None  # none reported (ArduPlane's plane does not send it)
    assert m.check(1.2, sample(1.2), 0, AttitudeTargetEcho(0.1, False, 0.1)) is None  # 1.1 s old
    # PX4 re-sends its last setpoint, frozen, while none is published (body-rate OFFBOARD): a
    # NaN one from a lock-up seconds ago is not this moment's
    assert m.check(1.3, sample(1.3), 0, AttitudeTargetEcho(1.25, False, -3.0)) is None
    trip = m.check(1.4, sample(1.4), 0, AttitudeTargetEcho(1.35, False, 1.33))
    assert trip is not None and trip.check == "setpoint"
    assert trip.text == "envelope: autopilot attitude setpoint NaN"
    # judged while the vehicle's own state is late too (the telemetry check waits for beats)
    trip = monitor().check(5.0, sample(3.9), 1, AttitudeTargetEcho(4.95, False, 4.95))
    assert trip is not None and trip.check == "setpoint"
    assert monitor(enabled=False).check(0.0, s, 0, AttitudeTargetEcho(0.0, False, 0.0)) is None


def test_disabled_never_trips_and_reset_forgets() -> None:
    assert fly(monitor(enabled=False), 30.0, cmd=U_MAX, turn=-U_MAX, airspeed=5.0) is None
    m = monitor(progress_margin_s=20.0)
    assert fly(m, 15.0, t_star=12.0) is None
    m.reset()
    assert fly(m, 15.0, t0=15.1, t_star=12.0) is None  # a new engagement: the slip restarts


# -- config -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "value", "needle"),
    [
        ("height_band_m", 2.0, "envelope.height_band_m = 2.0 is out of range"),
        ("response_fraction", 1.5, "envelope.response_fraction = 1.5 is out of range"),
        ("enabled", "yes", "envelope.enabled = 'yes' is not allowed: allowed true or false"),
        ("airspeed_min_m_s", 25.0, "must bracket vehicle.airspeed_m_s"),
        ("stale_telemetry_s", math.nan, "envelope.stale_telemetry_s = nan must be finite"),
        ("bogus", 1.0, "unknown key envelope.bogus"),
    ],
)
def test_config_refuses_bad_envelope_keys(key: str, value: object, needle: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_config({"vehicle": {"airspeed_m_s": V}, "envelope": {key: value}})
    assert needle in str(err.value)


def test_config_warns_when_stale_telemetry_is_not_below_the_heartbeat_timeout() -> None:
    cfg = parse_config({"link": {"heartbeat_timeout_s": 1.0}, "envelope": {}})
    assert any("envelope.stale_telemetry_s" in w for w in config_warnings(cfg))
    assert not config_warnings(parse_config({}))


# -- through the core: the trip stops the setpoint that step and latches --------------------


def _step(core: CompanionCore, t: float, *, mode: str = "GUIDED", h: float = 100.0) -> Any:
    core.on_autopilot_status(AutopilotStatus(t, True, mode, mode == "GUIDED"))
    core.on_vehicle(
        VehicleSample(t, np.array([300.0 + V * t, 200.0, h]), np.array([V, 0, 0]), 0.0, V)
    )
    core.on_target(TargetSample(t, np.zeros(3), np.zeros(3)))
    return core.step(t)


def test_core_trips_on_the_autopilots_nan_attitude_setpoint() -> None:
    core = CompanionCore(parse_config({"vehicle": {"airspeed_m_s": V, "r_min_m": R_MIN}}))
    core.on_attitude_target(AttitudeTargetEcho(0.0, True, 0.0))
    assert _step(core, 0.0).state is SupervisionState.TRACKING
    core.on_attitude_target(AttitudeTargetEcho(0.05, False, 0.04))
    out = _step(core, 0.1)
    assert out.state is SupervisionState.TRIPPED and out.setpoint is None
    assert [t.text for t in out.status_texts] == ["envelope: autopilot attitude setpoint NaN"]


def test_core_trip_stops_at_once_says_why_and_latches_until_reentry() -> None:
    core = CompanionCore(parse_config({"vehicle": {"airspeed_m_s": V, "r_min_m": R_MIN}}))
    out = _step(core, 0.0)
    assert out.state is SupervisionState.TRACKING and isinstance(out.setpoint, RateSetpoint)
    out = _step(core, 0.1, h=60.0)  # 40 m below the engaged height: outside +-30 m
    assert out.state is SupervisionState.TRIPPED and out.setpoint is None
    (text,) = out.status_texts
    assert (text.severity, text.text) == (2, "envelope: height 60 m outside 70..130 m")
    assert out.log_row["envelope"] == text.text and out.log_row["state"] == "TRIPPED"
    for k in range(2, 30):  # everything fine again, still GUIDED: latched, silent
        out = _step(core, 0.1 * k)
        assert out.state is SupervisionState.TRIPPED and out.setpoint is None
        assert out.status_texts == () and out.log_row["envelope"] == ""
    out = _step(core, 3.0, mode="LOITER")  # the pilot takes over ...
    assert out.state is SupervisionState.DISENGAGED and out.status_texts[0].severity == 6
    out = _step(core, 3.1)  # ... and enters GUIDED again: a new engagement, a new band
    assert out.state is SupervisionState.TRACKING and out.setpoint is not None


def test_measured_turn_rate_is_the_sum_of_wrapped_steps_over_the_window() -> None:
    """The window's turn is kept as an unwrapped heading (O(1) per step, issue 12 §4): it must
    equal the sum of the wrapped heading steps over the samples still in the window, through
    +-pi wraps, reversals, repeated stamps and a gap that empties the window."""
    from companion.envelope import RATE_MIN_SPAN_S, RATE_WINDOW_S, _wrap_pi

    m = monitor()
    rng = np.random.default_rng(3)
    t, th = 0.0, 3.0
    kept: list[tuple[float, float]] = []
    checked = 0
    for k in range(4000):
        t += 5.0 if k == 2000 else (0.0 if k % 97 == 0 else rng.uniform(0.01, 0.06))
        th = _wrap_pi(th + rng.uniform(-0.3, 0.35))
        m.check(t, sample(t, heading=th), 0)
        if not kept or t > kept[-1][0]:
            kept.append((t, th))
        kept = [(ts, h) for ts, h in kept if ts >= t - RATE_WINDOW_S]
        got = m.measured_turn_rate_rad_s()
        if len(kept) < 2 or kept[-1][0] - kept[0][0] < RATE_MIN_SPAN_S:
            assert got is None
            continue
        total = sum(_wrap_pi(b[1] - a[1]) for a, b in itertools.pairwise(kept))
        assert got == pytest.approx(total / (kept[-1][0] - kept[0][0]), rel=1e-9, abs=1e-12)
        checked += 1
    assert checked > 3500
