"""§4.2 tracking loop, closed in-process around an ideal vehicle (tests/core/closed_loop.py).

Ground truth, not the core's own figures, scores each run. Figures are printed (pytest -s).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import pytest

from companion.config import Config, load_config, parse_config
from companion.core import CompanionCore
from companion.core_types import AutopilotStatus, RateSetpoint
from companion.estimation import TargetEstimator
from companion.guidance.time_optimal import plan_to_circle
from companion.radius import flyable_radius_m
from tests.real_sitl.flight import bank_reversals

from .closed_loop import ROOT_CONFIGS, fly

V = 20.0
R_MIN = 80.0


def _cfg(law: str, radius: str | float = "min", **guidance: object) -> Config:
    return parse_config(
        {
            # closed_loop.fly's vehicle turns at once unless a test gives it a lag
            "vehicle": {"airspeed_m_s": V, "r_min_m": R_MIN, "turn_lag_s": 0.0},
            "guidance": {"law": law, "radius": radius, **guidance},
            "output": {"rate_hz": 20},
        }
    )


def _convoy(t: float) -> tuple[np.ndarray, np.ndarray]:
    v = np.array([0.2 * V * np.cos(0.5), 0.2 * V * np.sin(0.5), 0.0])  # 20 % of airspeed
    return v * t, v


@pytest.mark.parametrize(
    ("start", "direction"),
    [((600.0, 300.0, 0.0), "ccw"), ((600.0, -300.0, 0.0), "cw"), ((-500.0, -200.0, 1.0), "ccw")],
)
def test_time_optimal_capture_within_5pct_of_minimum_then_circle_within_2pct(
    start: tuple[float, float, float], direction: str
) -> None:
    cfg = _cfg("time-optimal", direction=direction)
    t_min = plan_to_circle(*start, R_MIN, V, direction).time_s
    log = fly(cfg, duration_s=t_min + 60.0, start=start)
    t = np.array(log.t_s)
    err = log.radial_error_m(R_MIN)
    captured = np.flatnonzero(err < 0.02 * R_MIN)
    assert captured.size, "never within 2 % of r"
    i = int(captured[0])
    print(
        f"\n{direction} start={start}: capture {t[i]:.2f} s vs minimum {t_min:.2f} s; "
        f"max radial error after capture {err[i:].max():.2f} m (2 % r = {0.02 * R_MIN} m)"
    )
    assert abs(t[i] - t_min) <= 0.05 * t_min
    assert err[i:].max() <= 0.02 * R_MIN
    # the core's reported radial error is the truth's, up to the estimate's noise
    core = np.array([o.log_row["radial_error_m"] for o in log.outputs[i:]], dtype=float)
    assert np.max(np.abs(core - err[i:])) < 0.5


@pytest.mark.parametrize(
    ("start", "direction"), [((600.0, 300.0, 0.0), "ccw"), ((-500.0, -200.0, 1.0), "cw")]
)
def test_smooth_captures_within_its_bound_and_holds_c(
    start: tuple[float, float, float], direction: str
) -> None:
    """Issue 12 §2 through the core: within T / (1 - delta/4) (+ the slew) of the minimum time,
    then held by the circle hold; the command never steps by more than the slew allows."""
    cfg = _cfg("smooth", 120.0, direction=direction)
    t_min = plan_to_circle(*start, R_MIN, V, direction, 120.0).time_s
    log = fly(cfg, duration_s=t_min + 60.0, start=start)
    t = np.array(log.t_s)
    err = log.radial_error_m(120.0)
    i = int(np.flatnonzero(err < 0.05 * 120.0)[0])
    u = np.array([o.setpoint.turn_rate_rad_s for o in log.outputs])
    g = cfg.guidance
    print(
        f"\nsmooth {direction} start={start}: in the 5 % band at {t[i]:.2f} s vs minimum "
        f"{t_min:.2f} s; max radial error over the last 30 s {err[t > t[-1] - 30].max():.2f} m"
    )
    assert t[i] <= t_min / (1.0 - g.boundary_layer / 4.0) + 2.0 * g.turn_slew_s
    assert err[t > t[-1] - 30.0].max() <= 0.02 * 120.0
    u_max = V / R_MIN
    assert np.abs(np.diff(u[: i + 1])).max() <= u_max / 20.0 / g.turn_slew_s + 1e-9


def test_damped_lyapunov3d_holds_a_moving_circle_and_its_height() -> None:
    """The MALE config as body rates around a target at 20 % of V: near C the damped law
    takes the paper's k-bar on the relative motion (the smooth synthesis is for a still C)."""
    base = load_config(ROOT_CONFIGS / "px4_male_lyapunov3d.yaml")
    out = dataclasses.replace(base.output, rate_hz=20.0, style="rates")
    cfg = dataclasses.replace(base, output=out)
    log = fly(cfg, duration_s=260.0, start=(600.0, 300.0, 0.0), target=_convoy)
    t = np.array(log.t_s)
    radius = float(log.outputs[-1].log_row["circle_radius_m"])
    err = log.radial_error_m(radius)[t > 180.0]
    dz = np.abs(np.array(log.pos)[:, 2] - cfg.guidance.height_above_target_m)
    rms = float(np.sqrt(np.mean(err**2)))
    print(f"\ndamped lyapunov3d, convoy 20 % V, R {radius:.1f} m: last 80 s RMS {rms:.2f} m, "
          f"max {err.max():.2f} m; height error max {dz.max():.2f} m")  # fmt: skip
    assert rms <= 0.05 * radius and err.max() <= 0.08 * radius
    assert dz.max() <= 5.0


def test_cw_capture_time_mirrors_ccw() -> None:
    """Mirror symmetry (y -> -y, theta -> -theta): both minimum times are the same number."""
    assert plan_to_circle(600.0, 300.0, 0.0, R_MIN, V, "ccw").time_s == pytest.approx(
        plan_to_circle(600.0, -300.0, 0.0, R_MIN, V, "cw").time_s, rel=1e-9
    )


@pytest.mark.parametrize("law", ["time-optimal", "smooth", "lyapunov2d"])
def test_convoy_at_20pct_of_airspeed_steady_radial_error_bounded(law: str) -> None:
    cfg = _cfg(law, "auto")
    log = fly(cfg, duration_s=300.0, start=(600.0, 300.0, 0.0), target=_convoy)
    radius = float(log.outputs[-1].log_row["circle_radius_m"])
    expected = flyable_radius_m(R_MIN, V, 0.2 * V) + cfg.guidance.radius_margin_m
    assert abs(radius - expected) <= cfg.guidance.radius_hysteresis_m
    t = np.array(log.t_s)
    # The steady state from 160 s; for the paper's lyapunov2d from 200 s: it approaches
    # slowly, its error still 30 m at 118 s, and its last transient ends near 160 s, where a
    # change of 6e-16 in the forecast weights moved it across (11.6 m at 160.05 s, 4.1 m from
    # 180 s, 3.9 m from 200 s on).
    steady = t > (200.0 if law == "lyapunov2d" else 160.0)
    err = log.radial_error_m(radius)[steady]
    core = np.array([o.log_row["radial_error_m"] for o in log.outputs], dtype=float)[steady]
    rms = float(np.sqrt(np.mean(err**2)))
    print(
        f"\n{law} convoy 20 % V, R={radius:.1f} m: steady radial error RMS {rms:.2f} m, "
        f"max {err.max():.2f} m; core-reported RMS {np.sqrt(np.mean(core**2)):.2f} m"
    )
    assert err.max() <= 0.05 * radius
    assert abs(float(np.sqrt(np.mean(core**2))) - rms) < 0.5


def test_lyapunov2d_converges_to_the_circle() -> None:
    cfg = _cfg("lyapunov2d")
    log = fly(cfg, duration_s=300.0, start=(600.0, 300.0, 0.0))
    t = np.array(log.t_s)
    err = log.radial_error_m(R_MIN)
    first = t[np.argmax(err < 0.05 * R_MIN)]
    print(
        f"\nlyapunov2d stationary: first within 5 % r at {first:.1f} s; "
        f"max error over 250-300 s {err[t > 250].max():.2f} m"
    )
    # slow near C, as the paper's own example (docs/design.md): but it gets there and stays
    assert err[t > 250.0].max() < 0.06 * R_MIN
    assert err[t > 250.0].max() < err[t < 10.0].min()


def test_lyapunov3d_reaches_the_altitude_band_and_the_circle() -> None:
    cfg = load_config(ROOT_CONFIGS / "px4_male_lyapunov3d.yaml")
    # The law itself: its body rates flown as commanded (the shipped path style turns them
    # into a path for PX4's own controllers, which is flown against the simulator).
    out = dataclasses.replace(cfg.output, rate_hz=20.0, style="rates")
    # The paper's law (guidance.vertical: paper) climbs 116 m past the circle's height from
    # here, outside the envelope's +-30 m band, which would (rightly) stop it; the law is
    # tested here, so the envelope is off. The shipped (damped) law: issue 12 §3.
    env = dataclasses.replace(cfg.envelope, enabled=False)
    cfg = dataclasses.replace(cfg, output=out, envelope=env)
    log = fly(cfg, duration_s=200.0, start=(400.0, 200.0, 0.0), start_alt_m=50.0)
    t = np.array(log.t_s)
    p = np.array(log.pos)
    eps = cfg.guidance.eps_m
    dz = np.abs(p[:, 2] - cfg.guidance.height_above_target_m)  # target at altitude 0
    radius = float(log.outputs[-1].log_row["circle_radius_m"])
    err = log.radial_error_m(radius)
    in_alt = np.flatnonzero(dz < eps)
    assert in_alt.size
    print(
        f"\nlyapunov3d: altitude band at {t[in_alt[0]]:.1f} s, horizontal band at "
        f"{t[np.argmax(err < eps)]:.1f} s, late radial error max {err[t > 150].max():.2f} m, "
        f"altitude overshoot {dz[in_alt[0] :].max():.1f} m, late altitude error max "
        f"{dz[t > 150].max():.2f} m"
    )
    over = float((p[:, 2] - cfg.guidance.height_above_target_m).max())  # climbing from 50 m
    kept = ((err < eps) & (dz < eps))[::-1].cumprod()[::-1].astype(bool)  # in, to the end
    assert kept.any(), "never kept inside the 3D band"
    t_in = float(t[np.flatnonzero(kept)[0]])
    t_min = plan_to_circle(400.0, 200.0, 0.0, R_MIN, V, "ccw", radius).time_s
    print(f"overshoot {over:.2f} m, kept in the 3D band from {t_in:.1f} s, T {t_min:.1f} s")
    assert cfg.guidance.vertical == "damped"
    assert over <= 5.0 and t_in <= 2.0 * t_min
    assert dz[t > 150.0].max() < eps
    assert err[t > 150.0].max() < eps


def _kept_capture_s(t: np.ndarray, err: np.ndarray, band_m: float, hold_s: float = 20.0) -> float:
    """The first entry into the band that is then kept for ``hold_s`` (inf: none)."""
    inside = err <= band_m
    for i in np.flatnonzero(inside & ~np.r_[False, inside[:-1]]):
        j = int(np.searchsorted(t, t[i] + hold_s))
        if j < t.size and inside[i:j].all():
            return float(t[i])
    return float("inf")


def _lagged_cfg(radius: float | str, turn_lag_s: float) -> Config:
    # ArduPlane SITL's plane as the real tier flies it (23.5 m/s true, r_min 85 m)
    return parse_config(
        {
            "vehicle": {"airspeed_m_s": 23.5, "r_min_m": 85.0, "turn_lag_s": turn_lag_s},
            "guidance": {"law": "time-optimal", "radius": radius},
            "output": {"style": "rates", "rate_hz": 20},
        }
    )


@pytest.mark.parametrize(
    ("start", "radius"), [((600.0, 300.0, 0.0), 200.0), ((-500.0, 200.0, 2.0), 200.0)]
)
def test_a_turn_lag_led_by_the_plan_keeps_the_minimum_time(
    start: tuple[float, float, float], radius: float
) -> None:
    """A roll loop that reaches its bank with a 0.5 s lag (ArduPlane: RLL2SRV_TCONST 0.25 s,
    RMAX 90 deg/s) switches every bang late: the capture comes 8-15 % after the minimum time.
    With vehicle.turn_lag_s the plan's switches come that much early."""
    t_min = plan_to_circle(*start, 85.0, 23.5, "ccw", radius).time_s
    caps = {}
    for lead in (0.0, 0.5):
        log = fly(_lagged_cfg(radius, lead), duration_s=t_min + 60.0, start=start, turn_lag_s=0.5)
        t, err = np.array(log.t_s), log.radial_error_m(radius)
        caps[lead] = _kept_capture_s(t, err, 0.03 * radius)
        assert err[t >= caps[lead] + 20.0].max() <= 0.01 * radius
    print(
        f"\nstart={start}: minimum {t_min:.1f} s, capture unled {caps[0.0]:.1f} s, "
        f"led {caps[0.5]:.1f} s"
    )
    assert abs(caps[0.5] - t_min) <= 0.05 * t_min
    assert caps[0.0] > 1.07 * t_min  # the lag is real: without the lead the capture is late


def test_a_turn_lag_led_by_the_slide_law_holds_r_min() -> None:
    """R = r_min round a still target, the roll lagging 0.5 s: unled, the slide law's straight
    pieces come late and C is never held (real ArduPlane SITL: flown 103 m for 85 m); led, it
    is held within 1 % of R."""
    start = (600.0, 300.0, 0.0)
    held = {}
    for lead in (0.0, 0.5):
        log = fly(_lagged_cfg("min", lead), duration_s=150.0, start=start, turn_lag_s=0.5)
        t, err = np.array(log.t_s), log.radial_error_m(85.0)
        held[lead] = float(np.sqrt(np.mean(err[t >= 110.0] ** 2)))
    print(f"\nR = r_min, last 40 s RMS: no lead {held[0.0]:.2f} m, led {held[0.5]:.2f} m")
    assert held[0.5] <= 0.01 * 85.0
    assert held[0.0] > 0.05 * 85.0


@pytest.mark.parametrize("start", [(900.0, 200.0, 3.0), (-700.0, 500.0, 0.5)])
def test_a_roll_loop_with_a_rate_limit_flies_the_capture_without_chatter(
    start: tuple[float, float, float], monkeypatch: pytest.MonkeyPatch
) -> None:
    """ArduPlane's roll loop (RLL2SRV_TCONST 0.25 s, RMAX 90 deg/s; the config's turn lag 0.5)
    cannot fly a correction shorter than its response: without the correction horizon the
    capture's straight leg was flown as full left and right bank alternating (real ArduPlane
    SITL: 23 reversals in 20 s; here 50-55 in 35 s). With it, only the plan's own switches
    remain, and the capture keeps the minimum time."""
    from companion import law_commands

    radius = 150.0
    cfg = _lagged_cfg(radius, 0.5)
    u_max = cfg.vehicle.turn_rate_max_rad_s
    t_min = plan_to_circle(*start, 85.0, 23.5, "ccw", radius).time_s
    runs = {}
    for lags in (law_commands.CORRECTION_HORIZON_LAGS, 0.0):
        monkeypatch.setattr(law_commands, "CORRECTION_HORIZON_LAGS", lags)
        log = fly(
            cfg, duration_s=t_min + 40.0, start=start, turn_lag_s=0.25,
            roll_rate_max_rad_s=math.radians(90.0),
        )  # fmt: skip
        t, err = np.array(log.t_s), log.radial_error_m(radius)
        cap = _kept_capture_s(t, err, 0.03 * radius)
        turns = [
            o.setpoint.turn_rate_rad_s for o in log.outputs if isinstance(o.setpoint, RateSetpoint)
        ]
        runs[lags] = (cap, bank_reversals(turns[: int(cap * cfg.output.rate_hz)], u_max))
        assert err[t >= cap + 20.0].max() <= 0.01 * radius
    (cap, rev), (cap_old, rev_old) = runs.values()
    print(f"\n{start}: minimum {t_min:.1f} s; capture {cap:.1f} s with {rev} reversals, "
          f"without the horizon {cap_old:.1f} s with {rev_old}")  # fmt: skip
    assert rev <= 4
    assert rev_old >= 20  # the model does chatter without it
    assert cap <= 1.1 * t_min


def test_the_hold_integrates_away_an_airframe_that_turns_tighter_than_modelled() -> None:
    """An airframe turning 20 % tighter than eta says: proportional course feedback alone
    leaves it 0.29 m inside C (real ArduPlane SITL: 0.3-0.8 m inside); the radial integral
    centres it within 0.1 m."""
    cfg = _lagged_cfg(200.0, 0.5)
    log = fly(cfg, duration_s=240.0, start=(600.0, 300.0, 0.0), turn_lag_s=0.5, turn_gain=1.2)
    t = np.array(log.t_s)
    p, z = np.array(log.pos), np.array(log.target)
    signed = np.hypot(p[:, 0] - z[:, 0], p[:, 1] - z[:, 1]) - 200.0
    last = signed[t >= 180.0]
    print(f"\nturn gain 1.2: mean radial error over the last 60 s {last.mean():+.3f} m")
    assert abs(float(last.mean())) <= 0.1
    assert float(np.abs(last).max()) <= 0.01 * 200.0


def _one_corner(
    speed_m_s: float, corner_radius_m: float, t_corner_s: float
) -> Callable[[float], tuple[np.ndarray, np.ndarray]]:
    """A target driving east, turning right (against a ccw orbit) through 90 degrees on an arc
    of ``corner_radius_m`` from ``t_corner_s``, then south."""
    arc_s = 0.5 * math.pi * corner_radius_m / speed_m_s
    x0 = speed_m_s * t_corner_s

    def target(t: float) -> tuple[np.ndarray, np.ndarray]:
        if t <= t_corner_s:
            return np.array([speed_m_s * t, 0.0, 0.0]), np.array([speed_m_s, 0.0, 0.0])
        if t <= t_corner_s + arc_s:
            a = (t - t_corner_s) * speed_m_s / corner_radius_m
            pos = [x0 + corner_radius_m * math.sin(a), -corner_radius_m * (1.0 - math.cos(a)), 0.0]
            return np.array(pos), speed_m_s * np.array([math.cos(a), -math.sin(a), 0.0])
        s = (t - t_corner_s - arc_s) * speed_m_s
        return np.array([x0 + corner_radius_m, -corner_radius_m - s, 0.0]), np.array(
            [0.0, -speed_m_s, 0.0]
        )

    return target


def test_radius_auto_corner_allowance_holds_a_convoy_corner_at_every_phase() -> None:
    """A convoy at 25 % of V turns a right angle on a 15 m arc (v^2 / r = 1.7 m/s^2) with the
    vehicle anywhere on its ccw orbit (six corner times over one lap), the airframe
    reaching its turn rate 0.5 s late. Without an allowance (R 130 m) the corner where the
    vehicle flies against the convoy needs more turn than it has (flyable_radius_m: 30 %
    more), and it drifts out by over 6 % of R (up to 17 m found); with radius_target_accel_m_s2 =
    v^2 / r (R 192.5 m) every phase stays within 4 % of R (3.3 % the worst of these six)."""
    speed, corner = 0.25 * V, 15.0
    worst = {}
    for accel in (0.0, speed**2 / corner):
        cfg = _cfg("time-optimal", "auto", radius_target_accel_m_s2=accel)
        cfg = dataclasses.replace(cfg, vehicle=dataclasses.replace(cfg.vehicle, turn_lag_s=0.5))
        expected = flyable_radius_m(R_MIN, V, speed, accel) + cfg.guidance.radius_margin_m
        # one lap round the moving centre: dt = R dphi / s, s the speed along C (|v_c + s tau| = V)
        phi = np.linspace(-math.pi, math.pi, 720, endpoint=False)
        b = -speed * np.sin(phi)
        period_s = float(np.mean(expected / (-b + np.sqrt(b * b - speed**2 + V**2)))) * 2 * math.pi
        for k in range(6):
            t_corner = 70.0 + k * period_s / 6.0
            target = _one_corner(speed, corner, t_corner)
            log = fly(
                cfg,
                duration_s=t_corner + 25.0,
                start=(400.0, -300.0, 0.0),
                target=target,
                turn_lag_s=0.5,
            )
            t = np.array(log.t_s)
            radius = float(log.outputs[-1].log_row["circle_radius_m"])
            assert abs(radius - expected) <= cfg.guidance.radius_hysteresis_m
            err = log.radial_error_m(radius)
            before = err[(t > t_corner - 20.0) & (t <= t_corner)].max()
            assert before <= 0.01 * radius  # on C when the corner comes
            worst[accel] = max(worst.get(accel, 0.0), float(err[t > t_corner].max()) / radius)
        print(
            f"\nconvoy corner, allowance {accel:.2f} m/s^2, R {expected:.1f} m: worst of six "
            f"phases {100 * worst[accel]:.1f} % of R"
        )
    without, with_allowance = worst.values()
    assert without > 0.06
    assert with_allowance <= 0.04


@pytest.mark.parametrize("law", ["time-optimal", "lyapunov2d"])
def test_the_mean_only_forecasts_ahead_fly_what_full_forecasts_fly(
    law: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The core asks the estimator for the means alone ahead of t (CompanionCore._predict_mean,
    cached by time like the full forecasts): every log row, setpoint included, is the one the
    uncached full forecasts give, through the first 10 s of the track (no forecast record:
    full covariances) and after it, turning road and all."""
    cfg = _cfg(law, "auto")

    def road(t: float) -> tuple[np.ndarray, np.ndarray]:
        th = 0.4 + 0.3 * math.sin(t / 15.0)
        v = 5.0 * np.array([math.cos(th), math.sin(th), 0.0])
        return np.array([5.0 * t, 15.0 * math.sin(t / 15.0), 0.0]), v

    fast = fly(cfg, duration_s=70.0, start=(500.0, -200.0, 0.0), target=road)

    def full_forecast(self: TargetEstimator, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        p = self.predict(t_s)
        return p.pos_enu_m, p.vel_enu_m_s

    monkeypatch.setattr(TargetEstimator, "predict_mean", full_forecast)
    monkeypatch.setattr(
        CompanionCore, "_predict_mean", lambda self, t: full_forecast(self.estimator, t)
    )
    full = fly(cfg, duration_s=70.0, start=(500.0, -200.0, 0.0), target=road)
    assert len(fast.outputs) == len(full.outputs) > 1000
    for a, b in zip(fast.outputs, full.outputs, strict=True):
        assert a.log_row == b.log_row
        assert type(a.setpoint) is type(b.setpoint)
        if a.setpoint is not None:
            for f in dataclasses.fields(a.setpoint):
                x, y = getattr(a.setpoint, f.name), getattr(b.setpoint, f.name)
                assert np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y, f.name


def test_a_re_engagement_on_c_at_r_min_keeps_the_orbit() -> None:
    """R = r_min round a still target, ArduPlane's roll loop (lag 0.5 s, 90 deg/s) led by 0.5 s:
    the core is out of GUIDED for one step at 100 s and back (as after the daemon's dropout:
    the e2e gauntlet's link lost 1 s), the airframe holding its last roll meanwhile as GUIDED
    does. The re-engaged tracker has forgotten its commands; the slide law forecasts the
    vehicle a lag ahead at its measured turn rate until its new commands take effect, so it
    latches the hold at once and the orbit is untouched. (It forecast a straight 0.5 s, 11.8 m
    off its own turning circle, and replanned: on the gauntlet a 13 s swing to 9 m outside.)"""
    cfg = _lagged_cfg("min", 0.5)
    t_away, period = 100.0, 1.0 / cfg.output.rate_hz

    def status(t: float) -> AutopilotStatus:
        engaged = not t_away <= t < t_away + 0.5 * period  # one step away
        return AutopilotStatus(t, True, "GUIDED" if engaged else "LOITER", engaged)

    log = fly(
        cfg, duration_s=140.0, start=(600.0, 300.0, 0.0), status=status, turn_lag_s=0.5,
        roll_rate_max_rad_s=math.radians(90.0), hold_last_command=True,
    )  # fmt: skip
    t, err = np.array(log.t_s), log.radial_error_m(85.0)
    back = [o.log_row["cmd_kind"] for o, ti in zip(log.outputs, t, strict=True) if ti > t_away]
    before = float(err[(t >= 80.0) & (t < t_away)].max())
    after = float(err[t >= t_away].max())
    print(f"\nre-engaged on C: max error 20 s before {before:.2f} m, after {after:.2f} m")
    assert before <= 0.01 * 85.0  # it was holding C
    assert back[0].endswith("circle-hold"), back[:5]  # unfixed: "rates:bang-bang", replanned
    assert after <= 0.01 * 85.0
