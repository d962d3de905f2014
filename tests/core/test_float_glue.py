"""The tracker's float glue against numpy references of the same formulas (issue 12 §4).

The hold's course, the turning centre's offset and the relative-motion mapping run on floats
every step; these are the array versions they replaced, written again here as the reference,
on random states (a rounding's difference allowed: numpy's dot products may fuse).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.config import Config, parse_config
from companion.law_commands import LawCommands
from companion.tracking import HOLD_APPROACH_FRACTION, HOLD_APPROACH_MIN_S, Tracker

V, R_MIN = 20.0, 80.0


def _cfg(direction: str) -> Config:
    return parse_config(
        {
            "vehicle": {"airspeed_m_s": V, "r_min_m": R_MIN},
            "guidance": {"law": "lyapunov2d", "direction": direction},
        }
    )


def _hold_course_ref(
    sg: float, phi: float, d: float, r: float, v_c: np.ndarray, bias_m: float
) -> tuple[float, float]:
    n = np.array([math.cos(phi), math.sin(phi)])
    tau = sg * np.array([-n[1], n[0]])
    length = max(HOLD_APPROACH_FRACTION * r, HOLD_APPROACH_MIN_S * V)
    alpha = math.atan((d - r + bias_m) / length)
    u_d = math.cos(alpha) * tau - math.sin(alpha) * n
    b = float(u_d @ v_c)
    disc = b * b - float(v_c @ v_c) + V**2
    speed_rel = -b + math.sqrt(disc) if disc > 0.0 else 0.0
    ground = speed_rel * u_d + v_c
    course = math.atan2(ground[1], ground[0]) if speed_rel > 0.0 else math.atan2(u_d[1], u_d[0])
    return course, speed_rel * float(u_d @ tau) * sg / max(d, 1e-6)


def _relative_ref(heading: float, v_c: np.ndarray | None, law: object) -> float:
    theta_rel, w = heading, V
    if v_c is not None and float(v_c @ v_c) > 1e-6:
        e = np.array([math.cos(heading), math.sin(heading)])
        rel_v = V * e - v_c
        w = math.hypot(rel_v[0], rel_v[1])
        along = V - float(v_c @ e)
        if w > 0.2 * V and along > 0.2 * V:
            theta_rel = math.atan2(rel_v[1], rel_v[0])
        else:
            v_c, w = None, V
    u_rel = law(theta_rel, w)  # type: ignore[operator]
    if v_c is None:
        return float(u_rel)
    e = np.array([math.cos(heading), math.sin(heading)])
    u = u_rel * w * w / (V * (V - float(v_c @ e)))
    return float(min(max(u, -V / R_MIN), V / R_MIN))


@pytest.mark.parametrize("direction", ["ccw", "cw"])
def test_the_hold_course_and_the_turning_centre_offset_are_the_array_formulas(
    direction: str,
) -> None:
    tracker = Tracker(_cfg(direction))
    sg = 1.0 if direction == "ccw" else -1.0
    rng = np.random.default_rng(21)
    for _ in range(2000):
        phi, heading = rng.uniform(-math.pi, math.pi, 2)
        d, r = rng.uniform(1.0, 400.0), rng.uniform(R_MIN, 300.0)
        v_c = rng.normal(0.0, 8.0, 2) * rng.choice([0.0, 1.0, 3.0])  # still, moving, too fast
        bias = rng.uniform(-3.0, 3.0)
        got = tracker._hold_course(phi, d, r, (float(v_c[0]), float(v_c[1])), bias)
        assert got == pytest.approx(
            _hold_course_ref(sg, phi, d, r, v_c, bias), rel=1e-12, abs=1e-15
        )
        rel = rng.uniform(-300.0, 300.0, 3)
        off = tracker._turning_centre_offset((rel[0], rel[1], rel[2]), heading, r)
        left = np.array([-math.sin(heading), math.cos(heading)])
        assert off == pytest.approx(tuple(-(rel[:2] + sg * r * left)), rel=1e-12, abs=1e-12)


def test_the_relative_motion_mapping_is_the_array_formula() -> None:
    laws = LawCommands(_cfg("ccw"))
    rng = np.random.default_rng(22)

    def law(theta_rel: float, w: float) -> float:
        return 0.01 * math.sin(3.0 * theta_rel) * w

    for k in range(3000):
        heading = float(rng.uniform(-math.pi, math.pi))
        scale = (0.0, 1e-4, 5.0, 18.0, 30.0)[k % 5]  # none, within 1e-6 m^2/s^2, slow, fast
        v_c = rng.normal(0.0, 1.0, 2) * scale
        got = laws.relative(heading, (float(v_c[0]), float(v_c[1])), law)
        assert got == pytest.approx(_relative_ref(heading, v_c, law), rel=1e-12, abs=1e-15)
    assert laws.relative(0.3, None, law) == law(0.3, V)
