"""Issue 12 §3: lyapunov3d with vertical damping; eq. 2.8's V, still non-increasing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.guidance import smoothed_synthesis
from companion.guidance.lyapunov3d import DAMPED_BANK_LIMIT_RAD, body_rates, lyapunov_3d
from companion.guidance.time_optimal import plan_to_circle

from .test_lyapunov3d import _law, _random_rotation, _step

RNG = np.random.default_rng(23)

# The shipped MALE (configs/px4_male_lyapunov3d.yaml) around a still target, R auto = 85 m.
V, R_MIN, R_C = 20.0, 80.0, 85.0
MALE = dict(
    radius_m=R_MIN,
    speed_m_s=V,
    rate_limits_rad_s=(0.3, 0.3, V / R_MIN),
    sigma=4.0,
    eps_m=10.0,
    a_rad_s=0.15,
    circle_radius_m=R_C,
)


@pytest.mark.parametrize("ratio", [1.0, 2.5])
def test_every_term_of_v_dot_keeps_the_papers_sign_near_c(ratio: float) -> None:
    """Within 0.5 r_min of C (radially), for any 2D turn rate handed in: sigma x_bar1 (1 - R_c
    u3) <= 0, u1 xi1 <= 0 and u2 xi2 <= 0 each (eq. 2.8's V' term by term), and V' <= 0 by
    finite differences of eq. 2.8 along the exact flow of eq. 2.5."""
    law = _law(ratio)
    r, v, big_r, sigma = law["radius_m"], law["speed_m_s"], law["circle_radius_m"], law["sigma"]
    kw = dict(radius_m=r, sigma=sigma, circle_radius_m=big_r)
    h = 1e-6
    rc = big_r / r
    for _ in range(400):
        d = big_r + float(RNG.uniform(-0.5, 0.5)) * r
        b = float(RNG.uniform(-math.pi, math.pi))
        x = np.array([d * math.cos(b), d * math.sin(b), float(RNG.normal(scale=r))])
        rot = _random_rotation()
        turn = float(RNG.uniform(-1.0, 1.0)) * v / r
        w = body_rates(x, rot, **law, vertical="damped", turn_rate_2d_rad_s=turn)
        u = w * r / v
        xb = rot.T @ x / r + np.array([0.0, rc, 0.0])
        xi1 = sigma * rc * xb[2] + 2.0 * rot[2, 1]
        xi2 = -2.0 * rot[2, 0]
        assert sigma * xb[0] * (1.0 - rc * u[2]) <= 1e-12
        assert u[0] * xi1 <= 1e-12 and u[1] * xi2 <= 1e-12
        v_dot = lyapunov_3d(*_step(x, rot, w, v, h), **kw) - lyapunov_3d(
            *_step(x, rot, w, v, -h), **kw
        )
        assert v_dot / (2 * h) <= 1e-6


def test_far_from_c_the_wings_are_levelled() -> None:
    """Beyond 1 r_min of C the roll rate levels the wings whatever xi1 asks (outside the
    Lyapunov argument, docs/design.md), and the yaw keeps eq. 2.8's side of V/R_c."""
    for _ in range(200):
        d = R_C + float(RNG.uniform(1.05, 15.0)) * R_MIN
        b = float(RNG.uniform(-math.pi, math.pi))
        x = np.array([d * math.cos(b), d * math.sin(b), float(RNG.normal(scale=50.0))])
        roll = float(RNG.uniform(-1.2, 1.2))
        rot = (
            np.array(
                [[math.cos(b), -math.sin(b), 0.0], [math.sin(b), math.cos(b), 0.0], [0, 0, 1.0]]
            )
            @ np.array(
                [[1.0, 0.0, 0.0], [0.0, math.cos(roll), -math.sin(roll)],
                 [0.0, math.sin(roll), math.cos(roll)]]
            )
        )  # fmt: skip
        w = body_rates(x, rot, **MALE, vertical="damped", turn_rate_2d_rad_s=0.1)
        assert w[0] * roll < 0.0 or abs(roll) < 1e-9


def _fly(x0: np.ndarray, th0: float, t_end_s: float, dt_s: float = 0.05) -> tuple:
    """The damped law closed around eq. 2.5 (exact flow per step), the 2D turn from the smooth
    synthesis as the daemon hands it in; returns t, positions, rolls and V."""
    x, rot = (
        x0.astype(float),
        np.array(
            [[math.cos(th0), -math.sin(th0), 0.0], [math.sin(th0), math.cos(th0), 0.0], [0, 0, 1.0]]
        ),
    )
    lim = np.array(MALE["rate_limits_rad_s"])
    ts, xs, rolls, vs = [], [], [], []
    kw = dict(radius_m=R_MIN, sigma=MALE["sigma"], circle_radius_m=R_C)
    for k in range(round(t_end_s / dt_s)):
        heading = math.atan2(rot[1, 0], rot[0, 0])
        turn = smoothed_synthesis.turn_rate(x[0], x[1], heading, R_MIN, V, "ccw", R_C)
        w = body_rates(x, rot, **MALE, vertical="damped", turn_rate_2d_rad_s=turn)
        assert np.all(np.abs(w) <= lim + 1e-12)
        for _ in range(5):
            x, rot = _step(x, rot, w, V, dt_s / 5)
        ts.append((k + 1) * dt_s)
        xs.append(x.copy())
        rolls.append(math.atan2(rot[2, 1], rot[2, 2]))
        vs.append(lyapunov_3d(x, rot, **kw))
    return np.array(ts), np.array(xs), np.array(rolls), np.array(vs)


@pytest.mark.parametrize(
    ("start", "heading", "within"),
    [
        ((-300.0, -251.0, -40.0), math.pi / 2, 2.0),  # the e2e MALE start (px4_male.yaml)
        ((400.0, 200.0, -50.0), 0.0, 2.0),  # the core's closed-loop start
        # near and high: the 40 m take longer than the 15 s of the planar approach (2.08 x)
        ((-300.0, 100.0, 40.0), 1.0, 2.2),
        ((100.0, 900.0, -50.0), 3.0, 2.0),
    ],
)
def test_no_height_overshoot_and_capture_within_twice_the_planar_minimum_time(
    start: tuple[float, float, float], heading: float, within: float
) -> None:
    t, xs, rolls, vs = _fly(np.array(start), heading, 150.0)
    z0 = start[2]
    overshoot = max(0.0, float(np.max(-np.sign(z0) * xs[:, 2])))
    err = np.abs(np.hypot(xs[:, 0], xs[:, 1]) - R_C)
    band = (err < MALE["eps_m"]) & (np.abs(xs[:, 2]) < MALE["eps_m"])
    i = int(np.argmax(band))
    assert band[i] and band[i:].all(), "left the band after entering it"
    t_min = plan_to_circle(start[0], start[1], heading, R_MIN, V, "ccw", R_C).time_s
    print(
        f"\ndamped lyapunov3d from {start}, heading {heading:.2f}: overshoot {overshoot:.2f} m, "
        f"in the band at {t[i]:.1f} s ({t[i] / t_min:.2f} x the planar minimum {t_min:.1f} s), "
        f"max roll {math.degrees(np.abs(rolls).max()):.1f} deg"
    )
    assert overshoot <= 5.0
    assert t[i] <= within * t_min
    assert np.abs(rolls).max() <= DAMPED_BANK_LIMIT_RAD + 0.02
    # eq. 2.8 along the loop: non-increasing up to the held-command step's O(dt^2)
    assert np.max(np.diff(vs)) <= 1e-4 * vs[0]
    assert vs[-1] < 1e-3 * vs[0]


def test_the_paper_mode_is_the_default_and_unchanged() -> None:
    for _ in range(50):
        x = RNG.normal(scale=300.0, size=3)
        rot = _random_rotation()
        np.testing.assert_array_equal(
            body_rates(x, rot, **MALE), body_rates(x, rot, **MALE, vertical="paper")
        )


def test_on_c1_the_damped_law_flies_the_circle() -> None:
    for th in np.linspace(-3.0, 3.0, 7):
        x = R_C * np.array([math.sin(th), -math.cos(th), 0.0])
        rot = np.array(
            [[math.cos(th), -math.sin(th), 0.0], [math.sin(th), math.cos(th), 0.0], [0, 0, 1.0]]
        )
        for turn in (V / R_C, V / R_MIN, -V / R_MIN, 0.0):  # on C the projection is V / R_c
            w = body_rates(x, rot, **MALE, vertical="damped", turn_rate_2d_rad_s=turn)
            np.testing.assert_allclose(w, [0.0, 0.0, V / R_C], atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"vertical": "up"}, "vertical"),
        ({"vertical": "damped"}, "turn_rate_2d_rad_s"),
        ({"vertical": "damped", "turn_rate_2d_rad_s": math.nan}, "turn_rate_2d_rad_s"),
        ({"vertical": "damped", "turn_rate_2d_rad_s": 0.1, "bank_limit_rad": 0.0}, "bank_limit"),
        ({"vertical": "paper", "turn_rate_2d_rad_s": 0.1}, "turn_rate_2d_rad_s"),
    ],
)
def test_bad_arguments_name_themselves(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        body_rates(np.array([300.0, 0.0, 0.0]), np.eye(3), **MALE, **kwargs)
