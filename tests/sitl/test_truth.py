"""Truth CSV round trip and the simulator's own geodesy."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sitl_stub.geo import Origin, enu_to_geodetic, geodetic_to_enu
from sitl_stub.scenario import MotionSpec, VehicleSpec, component_rng, load_scenario
from sitl_stub.target_feed import TargetFeed
from sitl_stub.targets import TargetMotion
from sitl_stub.truth import COLUMNS, TruthLog, read_truth
from sitl_stub.vehicles import HaleVehicle
from sitl_stub.wind import Wind

ORIGIN = Origin(-35.363262, 149.165237, 584.0)


def test_round_trip(tmp_path: Path) -> None:
    veh = HaleVehicle(VehicleSpec(start_enu_m=(100.0, -50.0, 120.0), heading_deg=10.0))
    target = TargetMotion(MotionSpec(kind="straight", speed_m_s=5.0), np.random.default_rng(0))
    wind = np.array([2.0, -1.0, 0.0])
    path = tmp_path / "truth.csv"
    written = []
    with TruthLog(path, origin=ORIGIN) as log:
        for k in range(50):
            veh.step(0.1, wind, bank_cmd_rad=0.2)
            t = veh.truth()
            tgt = target.truth(t.t_s) if k % 2 == 0 else None
            log.write(t.t_s, 1, t, "GUIDED", k > 10, tgt, f"SET_ATTITUDE_TARGET {k}")
            written.append((t, tgt))
    rows = read_truth(path)
    assert path.read_text().splitlines()[0].split(",") == list(COLUMNS)
    assert len(rows) == 50
    for k, (row, (t, tgt)) in enumerate(zip(rows, written, strict=True)):
        assert row["t_s"] == t.t_s  # repr floats round-trip exactly
        assert row["sysid"] == 1 and row["mode"] == "GUIDED" and row["armed"] == (k > 10)
        assert row["last_command"] == f"SET_ATTITUDE_TARGET {k}"
        assert [row["e_m"], row["n_m"], row["u_m"]] == list(t.pos_enu_m)
        assert row["heading_rad"] == t.heading_rad and row["roll_rad"] == t.roll_rad
        assert row["ground_speed_m_s"] == pytest.approx(math.hypot(*t.vel_enu_m_s[:2]))
        lat, lon, alt = enu_to_geodetic(*t.pos_enu_m, ORIGIN)
        assert (row["lat_deg"], row["lon_deg"], row["alt_m"]) == (lat, lon, alt)
        if tgt is None:
            assert row["tgt_e_m"] is None and row["tgt_lat_deg"] is None
        else:
            assert [row["tgt_e_m"], row["tgt_n_m"], row["tgt_u_m"]] == list(tgt.pos_enu_m)
            assert row["tgt_vel_e_m_s"] == tgt.vel_enu_m_s[0]


def test_missing_parent_directories_are_created(tmp_path: Path) -> None:
    path = tmp_path / "run" / "deep" / "truth.csv"
    TruthLog(path).close()
    assert path.read_text(encoding="utf-8").startswith("t_s,")


def test_without_origin_geodetic_columns_are_empty(tmp_path: Path) -> None:
    veh = HaleVehicle(VehicleSpec())
    log = TruthLog(tmp_path / "t.csv")
    log.write(0.0, 1, veh.truth(), "LOITER", True, None, "")
    log.close()
    (row,) = read_truth(tmp_path / "t.csv")
    assert row["lat_deg"] is None and row["e_m"] == 0.0
    with pytest.raises(ValueError, match="closed"):
        log.write(0.0, 1, veh.truth(), "LOITER", True, None, "")


def test_non_finite_value_refused(tmp_path: Path) -> None:
    veh = HaleVehicle(VehicleSpec())
    with TruthLog(tmp_path / "t.csv") as log, pytest.raises(ValueError, match="finite"):
        log.write(math.nan, 1, veh.truth(), "LOITER", True, None, "")


def test_geodesy_round_trip_and_scale() -> None:
    for e, n, u in [(0.0, 0.0, 0.0), (1500.0, -800.0, 120.0), (-30000.0, 25000.0, 3000.0)]:
        lat, lon, alt = enu_to_geodetic(e, n, u, ORIGIN)
        np.testing.assert_allclose(geodetic_to_enu(lat, lon, alt, ORIGIN), (e, n, u), atol=1e-6)
    # 1 km North is about 1/111 deg of latitude (WGS84 meridian arc near 35 deg S: 110.95 km/deg).
    lat, _, _ = enu_to_geodetic(0.0, 1000.0, 0.0, ORIGIN)
    assert (lat - ORIGIN.lat_deg) * 110.95e3 == pytest.approx(1000.0, rel=2e-3)
    with pytest.raises(ValueError, match="lat_deg"):
        Origin(95.0, 0.0, 0.0)


def _physics_run(path: Path, out: Path) -> None:
    """The physics half of a run (vehicle, wind, target) at 50 Hz, logged at 5 Hz."""
    s = load_scenario(path)
    assert s.target is not None
    wind = Wind(s.wind, component_rng(s.seed, "wind"))
    motion = TargetMotion(s.target.motion, component_rng(s.seed, "target_motion"))
    feed = TargetFeed(s.target, s.faults, component_rng(s.seed, "target_feed"), motion)
    veh = HaleVehicle(s.vehicles[0])
    dt = 1.0 / s.physics_rate_hz
    with TruthLog(out, origin=s.origin) as log:
        for k in range(1500):
            t = k * dt
            reports = feed.due(t)
            bank = 0.3 * math.sin(0.05 * t) + (0.01 * len(reports))
            veh.step(dt, wind.sample(t), bank_cmd_rad=bank)
            if k % 10 == 0:
                log.write(veh.truth().t_s, 1, veh.truth(), "LOITER", True, motion.truth(t), "")


def test_same_seed_same_truth_bytes(tmp_path: Path) -> None:
    demo = Path(__file__).parents[2] / "configs" / "scenarios" / "demo_convoy.yaml"
    _physics_run(demo, tmp_path / "a.csv")
    _physics_run(demo, tmp_path / "b.csv")
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    changed = tmp_path / "seed.yaml"
    changed.write_text(demo.read_text().replace("seed: 7", "seed: 8"))
    _physics_run(changed, tmp_path / "c.csv")
    assert (tmp_path / "c.csv").read_bytes() != (tmp_path / "a.csv").read_bytes()
