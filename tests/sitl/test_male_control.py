"""MALE airframe under the emulated autopilots: coordinated bank capped by the body-rate limits.

The paper's MALE limits (§2.2, Figures 2-3: u1_max = u2_max = 0.1, u3_max = 0.5 at unit speed,
so r3 = 1 / u3_max = 2 length units) scaled to SI with V = 20 m/s and r_min = 80 m: one length
unit is r_min / 2 = 40 m, one time unit 2 s, so u = (0.05, 0.05, 0.25) rad/s and
u3_max = V / r_min.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl_stub.nav import G_M_S2, max_coordinated_bank_rad
from sitl_stub.vehicles import attitude_matrix
from tests.sitl.conftest import MAV, Harness, radii_about, scenario_dict

pytestmark = pytest.mark.timeout(60)

V_M_S = 20.0
R_MIN_M = 80.0
PAPER_LIMITS = (
    0.1 * V_M_S / (R_MIN_M / 2),
    0.1 * V_M_S / (R_MIN_M / 2),
    0.5 * V_M_S / (R_MIN_M / 2),
)
ALT_TOL_M = 1.0


def male(profile: str, mode: str, limits: tuple[float, float, float] = PAPER_LIMITS) -> Harness:
    v = {
        "profile": profile,
        "model": "male",
        "airspeed_m_s": V_M_S,
        "roll_limit_deg": 30.0,
        "r_min_m": R_MIN_M,
        "body_rate_limits_rad_s": list(limits),
        "mode": mode,
    }
    h = Harness(scenario_dict(v))
    h.run(0.5, decode=False)
    return h


def fly(h: Harness, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """(e, n) and up every 5 steps."""
    en, up = [], []
    for i in range(round(seconds / h.sim.dt_s)):
        h.sim.step()
        if i % 5 == 0:
            p = h.truth().pos_enu_m
            en.append((float(p[0]), float(p[1])))
            up.append(float(p[2]))
    return np.array(en), np.array(up)


def test_paper_limits_scale_to_u3_max_equal_v_over_r_min() -> None:
    assert PAPER_LIMITS[2] == pytest.approx(V_M_S / R_MIN_M)


@pytest.mark.parametrize(
    "limits", [PAPER_LIMITS, (0.5, 0.2, 0.3), (1.0, 1.0, 0.1), (0.02, 0.02, 2.0)]
)
def test_bank_cap_is_the_largest_bank_whose_steady_turn_fits_the_limits(
    limits: tuple[float, float, float],
) -> None:
    margin = 0.8
    cap = max_coordinated_bank_rad(V_M_S, V_M_S / R_MIN_M, limits, margin)

    def fits(phi: float) -> bool:
        w = G_M_S2 * math.tan(phi) / V_M_S
        # Steady level turn: body rates R^T (0, 0, w), from the attitude matrix itself.
        rates = attitude_matrix(0.3, 0.0, phi).T @ np.array([0.0, 0.0, w])
        return bool(
            w <= V_M_S / R_MIN_M + 1e-12
            and w <= margin * limits[2] + 1e-12  # while the roll is still zero: all yaw
            and abs(rates[1]) <= margin * limits[1] + 1e-12
            and abs(rates[2]) <= margin * limits[2] + 1e-12
        )

    # Independent check: a fine grid of banks, the cap is the last one that fits.
    grid = np.linspace(0.0, math.radians(89.0), 20001)
    feasible = [phi for phi in grid if fits(phi)]
    assert fits(cap * (1.0 - 1e-9))
    assert not fits(cap + 1e-4)
    assert cap == pytest.approx(max(feasible), abs=math.radians(89.0) / 20000)


def test_bank_cap_refuses_bad_input() -> None:
    with pytest.raises(ValueError, match="airspeed_m_s"):
        max_coordinated_bank_rad(0.0, 0.25, PAPER_LIMITS)
    with pytest.raises(ValueError, match="body_rate_limits_rad_s"):
        max_coordinated_bank_rad(20.0, 0.25, (0.1, 0.0, 0.1))
    with pytest.raises(ValueError, match="margin"):
        max_coordinated_bank_rad(20.0, 0.25, PAPER_LIMITS, margin=1.5)


def test_px4_orbit_with_the_paper_limits_holds_altitude_and_radius() -> None:
    h = male("px4", "HOLD")
    lat, lon, _ = h.geodetic(0.0, 0.0)
    h.send(h.command_int(MAV.MAV_CMD_DO_ORBIT, (200.0, 0, 0, 0), lat, lon))
    en, up = fly(h, 120.0)  # capture from inside, then about one lap
    assert np.max(np.abs(up - 100.0)) < ALT_TOL_M
    r = radii_about(en[-len(en) // 3 :], (0.0, 0.0))
    assert float(np.sqrt(np.mean((r - 200.0) ** 2))) < 3.0


def test_ardupilot_loiter_tighter_than_the_cap_allows_flies_wider_at_constant_altitude() -> None:
    h = male("ardupilot", "LOITER")  # WP_LOITER_RAD 60 m: needs more bank than u2_max allows
    cap = max_coordinated_bank_rad(V_M_S, V_M_S / R_MIN_M, PAPER_LIMITS)
    w_cap = G_M_S2 * math.tan(cap) / V_M_S
    assert V_M_S / w_cap > 60.0
    up, rolls, rates = [], [], []
    for _ in range(round(120.0 / h.sim.dt_s)):
        h.sim.step()
        t = h.truth()
        up.append(float(t.pos_enu_m[2]))
        rolls.append(abs(t.roll_rad))
        rates.append(abs(t.turn_rate_rad_s))
    assert np.max(np.abs(np.array(up) - 100.0)) < ALT_TOL_M
    assert max(rolls) <= cap * 1.02
    assert max(rates) <= w_cap * 1.05  # flies its tightest coordinated turn, not the 60 m asked
    assert max(rates) >= w_cap * 0.95


def test_navigation_modes_recover_an_altitude_error() -> None:
    h = male("px4", "HOLD")
    h.sim.vehicle(1).vehicle._pos[2] -= 20.0  # e.g. after a reboot glide
    _, up = fly(h, 40.0)
    assert up[0] < 81.0
    assert abs(up[-1] - 100.0) < ALT_TOL_M
    assert np.all(np.diff(up) > -0.05)  # climbs back without oscillating below


def test_hold_after_an_offboard_climb_keeps_the_new_altitude() -> None:
    h = male("px4", "HOLD", limits=(0.5, 0.2, 0.3))
    climb = MAV.MAVLink_set_attitude_target_message(
        0,
        1,
        1,
        0x80,
        [1, 0, 0, 0],
        0.0,
        0.02,
        0.0,
        0.5,  # FRD q > 0: nose up
    )
    for _ in range(30):
        h.send(climb)
        h.run(0.1, decode=False)
    h.send(h.command_long(MAV.MAV_CMD_DO_SET_MODE, 1, 6, 0))
    for _ in range(100):  # 10 s of climbing under OFFBOARD body rates
        h.send(climb)
        h.run(0.1, decode=False)
    assert h.autopilot().mode == "OFFBOARD"
    h.run(1.5, decode=False)  # setpoints stop: COM_OF_LOSS_T -> HOLD
    assert h.autopilot().mode == "HOLD"
    entered_m = h.autopilot().hold_altitude_m
    assert entered_m > 120.0
    _, up = fly(h, 60.0)
    assert abs(up[-1] - entered_m) < ALT_TOL_M  # levels off where HOLD began, no dive back


def test_arduplane_guided_change_altitude_moves_the_held_height_as_the_firmware_reads_it() -> None:
    h = male("ardupilot", "GUIDED", limits=(0.5, 0.2, 0.3))
    lat, lon, _ = h.geodetic(0.0, 0.0)

    def change(z: float, frame: int) -> None:
        h.send(h.command_int(MAV.MAV_CMD_GUIDED_CHANGE_ALTITUDE, (0, 0, 0, 0), lat, lon, z, frame))

    change(130.0, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT)  # above home (the origin, 584 m)
    change(50.0, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)  # Plane compares with the non-INT ids
    change(0.0, MAV.MAV_FRAME_GLOBAL)  # 0 and -1 are refused as dangerous defaults
    h.run(0.1)
    ok, denied = MAV.MAV_RESULT_ACCEPTED, MAV.MAV_RESULT_DENIED
    assert h.acks(MAV.MAV_CMD_GUIDED_CHANGE_ALTITUDE) == [ok, denied, denied]
    _, up = fly(h, 40.0)
    assert abs(up[-1] - 130.0) < ALT_TOL_M  # 30 m at <= 2 m/s: there within 40 s
    assert np.all(np.diff(up) < 2.0 * 0.1 + 1e-6)  # climb rate limit (samples every 0.1 s)
    change(684.0 + 20.0, MAV.MAV_FRAME_GLOBAL)  # AMSL: 20 m above the start
    _, up = fly(h, 30.0)
    assert abs(up[-1] - 120.0) < ALT_TOL_M
    h.send(h.command_long(MAV.MAV_CMD_DO_SET_MODE, 1, 12))  # LOITER: holds where it is
    h.run(0.1)
    change(200.0, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT)
    h.run(0.1)
    assert h.acks(MAV.MAV_CMD_GUIDED_CHANGE_ALTITUDE)[-1] == MAV.MAV_RESULT_FAILED
