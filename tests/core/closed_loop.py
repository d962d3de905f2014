"""A tiny in-process closed loop for the core: exact Dubins / SO(3) integration, no simulator.

The vehicle flies the core's RateSetpoint with a zero-order hold over each control period:
2D, the turn rate clamped to V / r_min (and, with ``turn_lag_s``, reached through a first-order
lag, as a real roll loop reaches its bank; with ``roll_rate_max_rad_s`` too, the bank itself
lags and slews at most that fast, as ArduPlane's roll loop: RLL2SRV_TCONST, RLL2SRV_RMAX;
``turn_gain`` times the command, as an airframe whose turn efficiency is not the configured
one) and integrated as an exact circular arc (eq. 2.1);
3D, the body rates clamped to their limits and integrated by the exponential map (eq. 2.5).
The target reports its position (seeded Gaussian noise) and velocity at ``target_rate_hz``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from companion.config import Config
from companion.core import CompanionCore
from companion.core_types import (
    AutopilotStatus,
    CoreOutput,
    RateSetpoint,
    TargetSample,
    VehicleSample,
)
from companion.geometry.so3 import exp_so3

Vec = NDArray[np.float64]
ROOT_CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def arc_step(
    x: float, y: float, th: float, w: float, v: float, dt: float
) -> tuple[float, float, float]:
    """Exact Dubins flow over ``dt`` at constant turn rate ``w`` (eq. 2.1)."""
    if abs(w * dt) < 1e-12:
        return x + v * dt * math.cos(th), y + v * dt * math.sin(th), th
    th1 = th + w * dt
    return (
        x + v / w * (math.sin(th1) - math.sin(th)),
        y - v / w * (math.cos(th1) - math.cos(th)),
        th1,
    )


def _roll_limited(
    x: float,
    y: float,
    th: float,
    bank: float,
    w: float,
    v: float,
    dt: float,
    lag_s: float,
    rate_max: float,
) -> tuple[float, float, float, float]:
    """One period of a roll loop (bank toward atan(V w / g), time constant ``lag_s``, at most
    ``rate_max`` rad/s) and the arcs it flies, in 10 substeps; returns (x, y, th, bank)."""
    target = math.atan(v * w / 9.80665)
    h = dt / 10.0
    for _ in range(10):
        step = (target - bank) * h / lag_s if lag_s > 0.0 else target - bank
        bank += max(-rate_max * h, min(rate_max * h, step))
        x, y, th = arc_step(x, y, th, 9.80665 * math.tan(bank) / v, v, h)
    return x, y, th, bank


@dataclass
class Log:
    t_s: list[float] = field(default_factory=list)
    pos: list[Vec] = field(default_factory=list)
    target: list[Vec] = field(default_factory=list)
    outputs: list[CoreOutput] = field(default_factory=list)
    attitude: list[Vec] = field(default_factory=list)  # body (FLU) to ENU, as flown

    def radial_error_m(self, radius_m: float) -> Vec:
        """| |vehicle - true target| - R |, horizontal, from the ground truth (not the core)."""
        p = np.array(self.pos)
        z = np.array(self.target)
        return np.abs(np.hypot(p[:, 0] - z[:, 0], p[:, 1] - z[:, 1]) - radius_m)


def fly(
    config: Config,
    *,
    duration_s: float,
    start: tuple[float, float, float],
    start_alt_m: float = 100.0,
    target: Callable[[float], tuple[Vec, Vec]] = lambda t: (np.zeros(3), np.zeros(3)),
    target_rate_hz: float = 5.0,
    pos_noise_m: float = 0.3,
    seed: int = 1,
    status: Callable[[float], AutopilotStatus] | None = None,
    turn_lag_s: float = 0.0,
    turn_gain: float = 1.0,
    roll_rate_max_rad_s: float | None = None,
    hold_last_command: bool = False,
) -> Log:
    """Run the core against the ideal vehicle; the autopilot is armed in its engage mode.
    A step without a rate setpoint is flown straight, or with ``hold_last_command`` at the
    last rate commanded (ArduPlane's GUIDED holds the last attitude target for 3 s,
    ``ModeGuided::update``)."""
    rng = np.random.default_rng(seed)
    core = CompanionCore(config)
    veh = config.vehicle
    v, u_max = veh.airspeed_m_s, veh.turn_rate_max_rad_s
    lim = np.array(veh.rate_limits_rad_s)
    dt = 1.0 / config.output.rate_hz
    x, y, th = start
    pos = np.array([x, y, start_alt_m])
    rot = np.array(
        [[math.cos(th), -math.sin(th), 0.0], [math.sin(th), math.cos(th), 0.0], [0, 0, 1.0]]
    )
    three_d = config.guidance.law == "lyapunov3d"
    log = Log()
    w_flown = bank = w_last = 0.0
    lag = 1.0 - math.exp(-dt / turn_lag_s) if turn_lag_s > 0.0 else 1.0
    next_target_t = 0.0
    n = round(duration_s / dt)
    for k in range(n + 1):
        t = k * dt
        st = status(t) if status is not None else AutopilotStatus(t, True, "GUIDED", True)
        core.on_autopilot_status(st)
        if t >= next_target_t - 1e-9:
            zp, zv = target(t)
            core.on_target(TargetSample(t, zp + rng.normal(0.0, pos_noise_m, 3), zv.copy()))
            next_target_t += 1.0 / target_rate_hz
        heading = math.atan2(rot[1, 0], rot[0, 0])
        att = rot.copy() if three_d else None
        if not three_d and turn_lag_s > 0.0:  # the bank that flies w_flown (eta = 1)
            roll = -math.atan(v * w_flown / 9.80665)
            c, s = math.cos(roll), math.sin(roll)
            att = rot @ np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
        core.on_vehicle(VehicleSample(t, pos.copy(), v * rot[:, 0], heading, v, att))
        out = core.step(t)
        log.t_s.append(t)
        log.pos.append(pos.copy())
        log.target.append(target(t)[0])
        log.outputs.append(out)
        log.attitude.append(rot.copy())
        sp = out.setpoint
        if three_d and isinstance(sp, RateSetpoint) and sp.body_rates_flu_rad_s is not None:
            u = np.clip(sp.body_rates_flu_rad_s, -lim, lim)
            for _ in range(10):  # X' = V R e1, R' = R hat(u): midpoint position, exact rotation
                half = rot @ exp_so3(u * dt / 20.0)
                pos = pos + v * dt / 10.0 * half[:, 0]
                rot = rot @ exp_so3(u * dt / 10.0)
        else:
            if isinstance(sp, RateSetpoint):
                w = w_last = sp.turn_rate_rad_s
            else:
                w = w_last if hold_last_command else 0.0
            w = min(max(w, -u_max), u_max) * turn_gain  # an airframe turning tighter or wider
            if roll_rate_max_rad_s is not None:
                x, y, th, bank = _roll_limited(
                    float(pos[0]), float(pos[1]), heading, bank, w, v, dt, turn_lag_s,
                    roll_rate_max_rad_s,
                )  # fmt: skip
                w_flown = 9.80665 * math.tan(bank) / v
            else:
                w_flown += lag * (w - w_flown)
                x, y, th = arc_step(float(pos[0]), float(pos[1]), heading, w_flown, v, dt)
            pos = np.array([x, y, pos[2]])
            rot = np.array(
                [[math.cos(th), -math.sin(th), 0.0], [math.sin(th), math.cos(th), 0.0], [0, 0, 1.0]]
            )
    return log
