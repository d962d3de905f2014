"""Where the vehicle is at the step's time, and where it will be a turn lag later.

The link hands the tracker vehicle samples that are a little old, and a real roll loop flies
each command late; the tracker decides from forecasts made here (paper eq. 2.1, exact arcs
through the air plus the wind), pure functions of the sample, the commands and the time.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from companion.config import GRAVITY_M_S2
from companion.core_types import VehicleSample

MAX_DEAD_RECKON_S = 0.5  # older vehicle samples are used as they are (supervision judges age)


# (e, n, u) position, (e, n, u) ground velocity and heading of a forecast, as floats
State = tuple[float, float, float, float, float, float, float]


def _state(sample: VehicleSample) -> State:
    p, v = sample.pos_enu_m, sample.vel_enu_m_s
    return (
        float(p[0]),
        float(p[1]),
        float(p[2]),
        float(v[0]),
        float(v[1]),
        float(v[2]),
        sample.heading_rad,
    )


def dead_reckon(
    sample: VehicleSample,
    t_s: float,
    commands: Sequence[tuple[float, float]],
    delay_s: float = 0.0,
    rate_before_rad_s: float = 0.0,
) -> VehicleSample:
    """The vehicle at ``t_s`` from an older sample: exact Dubins arcs (eq. 2.1) through the air
    under the turn rates commanded since (``commands``: (time issued, turn rate), ascending;
    each in force ``delay_s`` after it was issued; ``rate_before_rad_s`` until the first is),
    plus the sample's wind (ground minus air velocity).

    A position older than the step makes the hold chase a phantom offset of V (t - t_sample)
    along the heading; this removes it. Attitude matrices (lyapunov3d) are rotated about the
    world vertical only."""
    dt = t_s - sample.t_s
    if not 0.0 < dt <= MAX_DEAD_RECKON_S:
        return sample
    (pe, pn, pu, ve, vn, climb, heading), turned = _reckon(
        _state(sample), sample.t_s, sample.airspeed_m_s, t_s, commands, delay_s, rate_before_rad_s
    )
    rot = sample.body_to_enu
    if rot is not None:
        c, sn = math.cos(turned), math.sin(turned)
        rot = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]]) @ rot
    return VehicleSample(
        t_s, np.array([pe, pn, pu]), np.array([ve, vn, climb]), heading, sample.airspeed_m_s, rot
    )


def reckon_now(
    sample: VehicleSample, t_s: float, commands: Sequence[tuple[float, float]]
) -> tuple[float, float, float, float]:
    """:func:`dead_reckon`'s (e, n, u) position and heading, bit for bit, as floats: what the
    2D laws read of the vehicle at the step's time (its attitude is not turned)."""
    dt = t_s - sample.t_s
    if not 0.0 < dt <= MAX_DEAD_RECKON_S:
        p = sample.pos_enu_m
        return float(p[0]), float(p[1]), float(p[2]), sample.heading_rad
    state, _ = _reckon(_state(sample), sample.t_s, sample.airspeed_m_s, t_s, commands, 0.0)
    return state[0], state[1], state[2], state[6]


def _reckon(
    state: State,
    t0_s: float,
    airspeed_m_s: float,
    t_s: float,
    commands: Sequence[tuple[float, float]],
    delay_s: float,
    rate_before_rad_s: float = 0.0,
) -> tuple[State, float]:
    """:func:`dead_reckon`'s arithmetic on floats (0 < t_s - t0_s): the state at ``t_s``, its
    heading wrapped to (-pi, pi], and the heading turned since ``t0_s``, unwrapped. In the
    order of operations of the numpy code it replaced (the same results, a third of the cost:
    it runs every step). ``rate_before_rad_s`` is flown until the first command takes effect."""
    cos, sin = math.cos, math.sin
    p0e, p0n, p0u, v0e, v0n, climb, th0 = state
    dt = t_s - t0_s
    th = th0
    va = airspeed_m_s
    wind_e = v0e - va * cos(th)
    wind_n = v0n - va * sin(th)
    pe, pn, pu = p0e + wind_e * dt, p0n + wind_n * dt, p0u + climb * dt  # the climb carried along
    t = t0_s

    # The commands are ascending in time (a second of them at 50 Hz): bisected, not scanned;
    # their times in force, tc + delay_s, stay ascending (rounding is monotone).
    def in_force(c: tuple[float, float]) -> float:
        return c[0] + delay_s

    first = bisect.bisect_right(commands, t, key=in_force)
    last = bisect.bisect_left(commands, t_s, key=in_force)
    w = commands[first - 1][1] if first > 0 else rate_before_rad_s
    bounds = [in_force(commands[k]) for k in range(first, last)] + [t_s]
    for i, t_next in enumerate(bounds):
        h = t_next - t
        th1 = th + w * h
        if abs(w * h) < 1e-9:
            k = va * h
            pe += k * cos(th)
            pn += k * sin(th)
        else:
            k = va / w
            pe += k * (sin(th1) - sin(th))
            pn += k * (cos(th) - cos(th1))
        th, t = th1, t_next
        if first + i < last:  # the command whose time this was (of several at one time, the
            w = commands[first + i][1]  # next ones follow as steps of length zero)
    out = (
        pe,
        pn,
        pu,
        va * cos(th) + wind_e,
        va * sin(th) + wind_n,
        climb,
        math.atan2(sin(th), cos(th)),
    )
    return out, th - th0


def _dead_reckon_far(
    sample: VehicleSample,
    t_s: float,
    commands: Sequence[tuple[float, float]],
    delay_s: float = 0.0,
    rate_before_rad_s: float = 0.0,
) -> VehicleSample:
    """:func:`dead_reckon` out to ``t_s`` in steps of at most MAX_DEAD_RECKON_S."""
    for t_k in _piece_ends(sample.t_s, t_s):
        sample = dead_reckon(sample, t_k, commands, delay_s, rate_before_rad_s)
    return sample


def _piece_ends(t0_s: float, t_s: float) -> list[float]:
    """Where a forecast from ``t0_s`` to ``t_s`` ends its pieces, each shorter than
    MAX_DEAD_RECKON_S (9/10 of it: rounding cannot push one over)."""
    steps = max(1, math.ceil((t_s - t0_s) / (0.9 * MAX_DEAD_RECKON_S)))
    return [t0_s + (t_s - t0_s) * k / steps for k in range(1, steps + 1)]


def reckon_ahead(
    sample: VehicleSample,
    t_s: float,
    commands: Sequence[tuple[float, float]],
    delay_s: float = 0.0,
    rate_before_rad_s: float = 0.0,
) -> tuple[float, float, float, float]:
    """:func:`_dead_reckon_far`'s (e, n, u) position and heading, bit for bit, as floats: what
    the tracker reads of its forecasts a turn lag ahead (``turning_ahead``, ``delayed_ahead``),
    every step, without a sample's arrays. Until the first command takes effect the vehicle
    turns at ``rate_before_rad_s`` (the tracker's measured rate: after a re-engagement its
    commands are forgotten, and the vehicle still flies the orbit it was on)."""
    state, t_prev, va = _state(sample), sample.t_s, sample.airspeed_m_s
    for t_k in _piece_ends(sample.t_s, t_s):
        if 0.0 < t_k - t_prev <= MAX_DEAD_RECKON_S:  # else dead_reckon keeps the sample
            state, _ = _reckon(state, t_prev, va, t_k, commands, delay_s, rate_before_rad_s)
            t_prev = t_k
    return state[0], state[1], state[2], state[6]


def delayed_ahead(
    sample: VehicleSample,
    t_s: float,
    commands: Sequence[tuple[float, float]],
    delay_s: float,
    rate_before_rad_s: float = 0.0,
) -> VehicleSample:
    """The vehicle at ``t_s`` if each command takes effect ``delay_s`` after it was sent (a
    pure delay: :func:`dead_reckon` over the commands shifted by it), turning at
    ``rate_before_rad_s`` until the first does. The tracker reads its position and heading as
    floats (:func:`reckon_ahead`)."""
    return _dead_reckon_far(sample, t_s, commands, delay_s, rate_before_rad_s)


def turn_rate_from_bank(sample: VehicleSample, turn_efficiency: float) -> float | None:
    """w = -eta g tan(roll) / V from the sample's attitude (FLU roll > 0: right wing down,
    a right turn), or None without one."""
    rot = sample.body_to_enu
    if rot is None or sample.airspeed_m_s <= 0.0:
        return None
    roll = math.atan2(float(rot[2, 1]), float(rot[2, 2]))
    return -turn_efficiency * GRAVITY_M_S2 * math.tan(roll) / sample.airspeed_m_s


def turning_ahead(sample: VehicleSample, t_s: float, turn_rate_rad_s: float) -> VehicleSample:
    """The vehicle at ``t_s`` still turning at the rate it turns now (an exact arc, eq. 2.1,
    through the air, plus the sample's wind): where a roll loop with a lag of t_s - t_sample
    (ArduPlane ``AP_RollController``) takes it whatever is commanded now. Made from the
    measured rate, not from the commands, so a decision cannot feed back into its own forecast
    (from the commands, the bang-bang plan flipped +-u_max every control period). The tracker
    reads its position and heading as floats (:func:`reckon_ahead`)."""
    return _dead_reckon_far(sample, t_s, (), rate_before_rad_s=turn_rate_rad_s)


def course_from_velocity(
    sample: VehicleSample, wind_e_m_s: float, wind_n_m_s: float
) -> VehicleSample:
    """The air-relative course from the sample's own velocity minus the wind estimate.

    The link pairs a position with the latest attitude, which may be from another instant;
    the velocity comes with the position (GLOBAL_POSITION_INT), so the two agree in time.
    Kept as it is when the air velocity is too small to give a direction."""
    v = sample.vel_enu_m_s
    air_e, air_n = float(v[0]) - wind_e_m_s, float(v[1]) - wind_n_m_s
    if math.hypot(air_e, air_n) < 0.3 * sample.airspeed_m_s:
        return sample
    return dataclasses.replace(sample, heading_rad=math.atan2(air_n, air_e))
