"""A synthetic log directory (steps.csv + truth.csv) shaped like a convoy run."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from companion.core import STEPS_CSV_COLUMNS
from sitl_stub.truth import COLUMNS as TRUTH_CSV_COLUMNS

STEP_COLUMNS = list(STEPS_CSV_COLUMNS)
TRUTH_COLUMNS = list(TRUTH_CSV_COLUMNS)  # the simulator's own columns, as the demo reads them
R_M = 250.0


def synthetic_run(t_end_s: float = 200.0, dt_s: float = 0.1) -> tuple[list[dict], list[dict]]:
    """Target drives East then North; the vehicle spirals in onto R and orbits CCW."""
    t = np.round(np.arange(0.0, t_end_s, dt_s), 9)
    corner = 100.0
    tgt_e = np.where(t < corner, 8.0 * t, 8.0 * corner)
    tgt_n = np.where(t < corner, 0.0, 8.0 * (t - corner))
    vel_e = np.where(t < corner, 8.0, 0.0)
    vel_n = np.where(t < corner, 0.0, 8.0)
    d = R_M + 1200.0 * np.exp(-t / 20.0) + 2.0 * np.sin(t / 5.0)
    bearing = -2.0 + 0.1 * t
    ve, vn = tgt_e + d * np.cos(bearing), tgt_n + d * np.sin(bearing)
    state = np.where(t < 5, "DISENGAGED", "TRACKING")
    state = np.where((t >= 150) & (t < 160), "PREDICTING", state)
    state = np.where((t >= 160) & (t < 170), "HOLDING", state)
    steps, truth = [], []
    for i, ti in enumerate(t):
        engaged = state[i] != "DISENGAGED"
        noise = 3.0 * math.sin(7.0 * ti)
        steps.append(
            {
                "t_s": ti,
                "state": state[i],
                "veh_e_m": ve[i],
                "veh_n_m": vn[i],
                "veh_u_m": 500.0,
                "veh_heading_rad": bearing[i] + math.pi / 2,
                "veh_speed_m_s": 25.0,
                "tgt_e_m": tgt_e[i] + noise,
                "tgt_n_m": tgt_n[i] - noise,
                "tgt_u_m": 0.0,
                "tgt_vel_e_m_s": vel_e[i],
                "tgt_vel_n_m_s": vel_n[i],
                "tgt_cov_ee_m2": 4.0,
                "tgt_cov_nn_m2": 4.0,
                "tgt_cov_en_m2": 0.0,
                "t_star_s": 10.0 if engaged else "",
                "centre_e_m": tgt_e[i] + 10 * vel_e[i] if engaged else "",
                "centre_n_m": tgt_n[i] + 10 * vel_n[i] if engaged else "",
                "centre_u_m": 500.0 if engaged else "",
                "circle_radius_m": R_M if engaged else "",
                "cmd_turn_rate_rad_s": 0.1 if engaged else "",
                "cmd_kind": "rate" if engaged else "none",
                "radial_error_m": abs(d[i] - R_M) if engaged else "",
            }
        )
        truth.append(
            {
                "t_s": ti,
                "sysid": 1,
                "e_m": ve[i],
                "n_m": vn[i],
                "u_m": 500.0,
                "lat_deg": 0.0,
                "lon_deg": 0.0,
                "alt_m": 500.0,
                "heading_rad": bearing[i] + math.pi / 2,
                "roll_rad": 0.3,
                "pitch_rad": 0.0,
                "airspeed_m_s": 25.0,
                "ground_speed_m_s": 25.0,
                "mode": "GUIDED",
                "armed": 1,
                "tgt_e_m": tgt_e[i],
                "tgt_n_m": tgt_n[i],
                "tgt_u_m": 0.0,
                "tgt_lat_deg": 0.0,
                "tgt_lon_deg": 0.0,
                "tgt_alt_m": 0.0,
                "tgt_vel_e_m_s": vel_e[i],
                "tgt_vel_n_m_s": vel_n[i],
                "last_command": "SET_ATTITUDE_TARGET",
            }
        )
    return steps, truth


def write_csv(path: Path, columns: list[str], rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)


@pytest.fixture
def synthetic_logdir(tmp_path: Path) -> Path:
    steps, truth = synthetic_run()
    d = tmp_path / "run"
    d.mkdir()
    write_csv(d / "steps.csv", STEP_COLUMNS, steps)
    write_csv(d / "truth.csv", TRUTH_COLUMNS, truth)
    return d
