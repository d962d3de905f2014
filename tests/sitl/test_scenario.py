"""Scenario YAML: every example loads; unknown keys and bad values are refused by key path."""

from __future__ import annotations

import copy
import dataclasses
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from sitl_stub.geo import geodetic_to_enu
from sitl_stub.scenario import (
    G_M_S2,
    FaultSpec,
    ModeChange,
    MotionSpec,
    Reboot,
    Scenario,
    ScenarioError,
    TargetSpec,
    VehicleSpec,
    WindSpec,
    component_rng,
    load_scenario,
    parse_scenario,
)
from sitl_stub.targets import TargetMotion

SCENARIOS = sorted((Path(__file__).parents[2] / "configs" / "scenarios").glob("*.yaml"))
DOC = Path(__file__).parents[2] / "sitl_stub" / "SCENARIOS.md"


def base() -> dict[str, Any]:
    return {
        "name": "t",
        "duration_s": 100,
        "seed": 1,
        "vehicles": [
            {"profile": "ardupilot", "model": "hale", "r_min_m": 80, "roll_limit_deg": 45},
            {"sysid": 3, "profile": "px4", "model": "male", "endpoint": "udpin:127.0.0.1:14540"},
        ],
        "target": {"motion": {"kind": "straight", "speed_m_s": 5}},
        "wind": {"east_m_s": 1.0},
        "faults": {
            "link_drops": [[10, 20]],
            "mode_changes": [{"t_s": 5, "sysid": 1, "mode": "RTL"}],
            "reboots": [{"t_s": 50, "sysid": 3}],
        },
    }


def put(data: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    out = copy.deepcopy(data)
    node: Any = out
    parts = re.findall(r"[^.\[\]]+", path)
    for p in parts[:-1]:
        node = node[int(p)] if p.isdigit() else node[p]
    last = parts[-1]
    if last.isdigit():
        node[int(last)] = value
    else:
        node[last] = value
    return out


def test_examples_exist_for_each_profile_and_demo() -> None:
    names = {p.stem for p in SCENARIOS}
    assert "demo_convoy" in names
    profiles = {v.profile for p in SCENARIOS for v in load_scenario(p).vehicles}
    models = {v.model for p in SCENARIOS for v in load_scenario(p).vehicles}
    kinds = {s.target.motion.kind for p in SCENARIOS if (s := load_scenario(p)).target is not None}
    assert profiles == {"ardupilot", "px4"}
    assert models == {"hale", "male"}
    assert kinds == {
        "stationary",
        "straight",
        "turn",
        "waypoints",
        "stop_and_go",
        "random",
        "path3d",
    }


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_every_example_loads_and_its_target_moves_sensibly(path: Path) -> None:
    s = load_scenario(path)
    assert s.name == path.stem
    assert s.duration_s > 0 and s.vehicles
    for v in s.vehicles:
        e, n, u = geodetic_to_enu(v.start_lat_deg, v.start_lon_deg, v.start_alt_m, s.origin)
        np.testing.assert_allclose(v.start_enu_m, (e, n, u), atol=1e-6)
        # r_min never tighter than the bank limit allows.
        eff = v.turn_efficiency
        r_bank = v.airspeed_m_s**2 / (eff * G_M_S2 * math.tan(math.radians(v.roll_limit_deg)))
        assert v.r_min_m >= r_bank * (1 - 1e-9)
    if s.target is not None:
        motion = TargetMotion(s.target.motion, component_rng(s.seed, "target_motion"))
        for t in np.linspace(0.0, s.duration_s, 50):
            tt = motion.truth(float(t))
            assert np.all(np.isfinite(tt.pos_enu_m))
            assert float(np.linalg.norm(tt.vel_enu_m_s)) < 0.5 * s.vehicles[0].airspeed_m_s


def test_defaults_and_derived_values() -> None:
    s = parse_scenario({"vehicles": [{"profile": "ardupilot"}]})
    v = s.vehicles[0]
    assert (v.sysid, v.model, v.mode, v.armed, v.airspeed_m_s) == (1, "hale", "LOITER", True, 20.0)
    # r_min derived from the default 30 deg bank: V^2 / (g tan 30 deg).
    assert v.r_min_m == pytest.approx(20.0**2 / (G_M_S2 * math.tan(math.radians(30.0))))
    assert v.start_enu_m == pytest.approx((0.0, 0.0, 100.0), abs=1e-6)
    assert s.target is None and s.physics_rate_hz == 50.0 and s.wind.gust_std_m_s == 0.0
    p = parse_scenario({"vehicles": [{"profile": "px4"}]}).vehicles[0]
    assert (p.mode, p.com_of_loss_t_s, p.wp_loiter_radius_m) == ("HOLD", 1.0, 80.0)


def test_round_trip_through_yaml(tmp_path: Path) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump(base()))
    assert load_scenario(f) == parse_scenario(base(), str(f))


UNKNOWN = [
    "bogus",
    "vehicles[0].bogus",
    "target.bogus",
    "target.motion.bogus",
    "wind.bogus",
    "faults.bogus",
    "faults.mode_changes[0].bogus",
    "faults.reboots[0].bogus",
]


@pytest.mark.parametrize("path", UNKNOWN)
def test_unknown_key_refused_with_its_path(path: str) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(put(base(), path, 1))
    assert path in str(err.value)


BAD = [
    ("duration_s", 0),
    ("duration_s", -5),
    ("duration_s", "long"),
    ("seed", -1),
    ("seed", 1.5),
    ("physics_rate_hz", 0.5),
    ("physics_rate_hz", 5000),
    ("origin_lat_deg", 91),
    ("origin_lon_deg", 181),
    ("origin_alt_m", math.nan),
    ("vehicles", []),
    ("vehicles[0].sysid", 0),
    ("vehicles[0].sysid", 256),
    ("vehicles[0].sysid", True),
    ("vehicles[0].profile", "inav"),
    ("vehicles[0].model", "quad"),
    ("vehicles[0].endpoint", "serial:/dev/ttyS0"),
    ("vehicles[0].endpoint", "udpin:127.0.0.1:70000"),
    ("vehicles[0].start_lat_deg", 95),
    ("vehicles[0].start_lat_deg", -30.0),
    ("vehicles[0].start_alt_m", -1000),
    ("vehicles[0].heading_deg", 400),
    ("vehicles[0].airspeed_m_s", 2),
    ("vehicles[0].airspeed_m_s", math.inf),
    ("vehicles[0].roll_limit_deg", 85),
    ("vehicles[0].r_min_m", 30),
    ("vehicles[0].r_min_m", 0),
    ("vehicles[0].bank_lag_s", -0.1),
    ("vehicles[0].turn_efficiency", 1.2),
    ("vehicles[0].turn_efficiency", 0),
    ("vehicles[0].mode", "OFFBOARD"),
    ("vehicles[0].armed", "yes"),
    ("vehicles[0].guided_timeout_s", 0),
    ("vehicles[0].com_of_loss_t_s", 1.0),
    ("vehicles[0].body_rate_limits_rad_s", [1, 1, 1]),
    ("vehicles[0].wp_loiter_radius_m", 0),
    ("vehicles[0].wp_loiter_radius_m", -0.5),
    ("vehicles[0].wp_loiter_radius_m", -40000),
    ("vehicles[1].sysid", 1),
    ("vehicles[1].mode", "GUIDED"),
    ("vehicles[1].guided_timeout_s", 3),
    ("vehicles[1].bank_lag_s", 0.5),
    ("vehicles[1].turn_efficiency", 0.8),
    ("vehicles[1].body_rate_limits_rad_s", [1, 1]),
    ("vehicles[1].body_rate_limits_rad_s", [1, 0, 1]),
    ("vehicles[1].endpoint", "udpin:127.0.0.1:14550"),
    ("target.sysid", 1),
    ("target.compid", 300),
    ("target.message", "adsb_vehicle"),
    ("target.rate_hz", 0),
    ("target.rate_hz", 100),
    ("target.pos_noise_std_m", -1),
    ("target.vel_noise_std_m_s", 50),
    ("target.latency_s", 11),
    ("target.dropout_prob", 1.0),
    ("target.motion.kind", "teleport"),
    ("target.motion.speed_m_s", -1),
    ("target.motion.speed_m_s", 100),
    ("target.motion.turn_rate_deg_s", 3),
    ("target.motion.waypoints_en_m", [[0, 0], [10, 0]]),
    ("target.motion.start_alt_m", 40000),
    ("wind.east_m_s", 60),
    ("wind.north_m_s", 19.99),
    ("wind.gust_std_m_s", -0.1),
    ("wind.gust_tau_s", 0),
    ("faults.link_drops", [[20, 10]]),
    ("faults.link_drops", [[10, 200]]),
    ("faults.link_drops", [[10]]),
    ("faults.target_dropouts", [[-1, 5]]),
    ("faults.duplicate_prob", 1.5),
    ("faults.reorder_prob", -0.5),
    ("faults.mode_changes[0].t_s", 101),
    ("faults.mode_changes[0].sysid", 7),
    ("faults.mode_changes[0].mode", "HOLD"),
    ("faults.reboots[0].sysid", 2),
    ("faults.reboots[0].t_s", -1),
]


@pytest.mark.parametrize(("path", "value"), BAD, ids=[f"{p}={v!r}" for p, v in BAD])
def test_bad_value_refused_naming_key_and_value(path: str, value: Any) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(put(base(), path, value), "case.yaml")
    msg = str(err.value)
    assert path in msg, msg
    assert re.search("allowed|already used", msg), msg
    assert "case.yaml" in msg


def test_out_of_range_message_names_path_value_and_range() -> None:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(put(base(), "vehicles[0].airspeed_m_s", 2))
    assert str(err.value) == (
        "<dict>: vehicles[0].airspeed_m_s = 2: allowed a finite number in [5, 100]"
    )


def test_r_min_inconsistent_with_roll_limit_explains_the_bound() -> None:
    with pytest.raises(ScenarioError, match=r"vehicles\[0\]\.r_min_m = 30: allowed >= 40\.79 m"):
        parse_scenario(put(base(), "vehicles[0].r_min_m", 30))


def test_motion_keys_depend_on_kind() -> None:
    data = put(base(), "target.motion", {"kind": "stationary", "speed_m_s": 3})
    with pytest.raises(ScenarioError, match=r"target\.motion\.speed_m_s: not allowed"):
        parse_scenario(data)
    road = {"kind": "stop_and_go", "waypoints_en_m": [[0, 0], [100, 0]], "heading_deg": 10}
    with pytest.raises(ScenarioError, match=r"target\.motion\.heading_deg: not allowed"):
        parse_scenario(put(base(), "target.motion", road))
    short = {"kind": "waypoints", "waypoints_en_m": [[0, 0], [10, 0], [10, 10]]}
    short["corner_radius_m"] = 50
    with pytest.raises(ScenarioError, match=r"target\.motion\.waypoints_en_m.*too short"):
        parse_scenario(put(base(), "target.motion", short))


def test_component_rngs_are_independent_and_deterministic() -> None:
    a = component_rng(5, "wind").standard_normal(4)
    b = component_rng(5, "wind").standard_normal(4)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, component_rng(5, "target_feed").standard_normal(4))
    assert not np.allclose(a, component_rng(6, "wind").standard_normal(4))
    # Same stream as spawning from the scenario seed: SeedSequence(5).spawn(1)[0].
    spawned = np.random.SeedSequence(5).spawn(1)[0].spawn(1)[0]
    ref = np.random.Generator(np.random.PCG64(spawned)).standard_normal(4)
    np.testing.assert_array_equal(a, ref)
    with pytest.raises(ValueError, match="component"):
        component_rng(5, "nope")


def test_every_key_is_documented() -> None:
    text = DOC.read_text(encoding="utf-8")
    # Every YAML key is a field of a spec (derived start_enu_m aside): new fields get checked.
    specs = (Scenario, VehicleSpec, TargetSpec, MotionSpec, WindSpec, FaultSpec)
    keys = {f.name for spec in specs for f in dataclasses.fields(spec)} - {"start_enu_m"}
    keys |= set(ModeChange._fields) | set(Reboot._fields)
    assert {"r_min_m", "corner_radius_m", "gust_tau_s", "t_s"} <= keys
    missing = sorted(k for k in keys if f"`{k}`" not in text)
    assert not missing, missing


def test_file_errors(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("vehicles: [\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(bad)
    dup = tmp_path / "dup.yaml"
    dup.write_text("seed: 1\nseed: 2\nvehicles: [{profile: px4}]\n")
    with pytest.raises(ScenarioError, match="duplicate key 'seed'"):
        load_scenario(dup)
    top = tmp_path / "list.yaml"
    top.write_text("- 1\n")
    with pytest.raises(ScenarioError, match="mapping"):
        load_scenario(top)
    listed = tmp_path / "listkey.yaml"
    listed.write_text("? [a, b]\n: 1\nvehicles: [{profile: px4}]\n")
    with pytest.raises(ScenarioError, match=r"listkey\.yaml.*a key must be a name or a number"):
        load_scenario(listed)
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"seed: \xff\n")
    with pytest.raises(ScenarioError, match=r"binary\.yaml: not UTF-8 text: byte 0xff at offset 6"):
        load_scenario(binary)


@pytest.mark.parametrize(
    "text",
    [
        "a: 1e-3\nb: 2E+2\nc: 1.5e3\nd: '1e-3'\ne: 1_000\n",
        "base: &b {x: 1, y: 2}\nuse:\n  <<: *b\n  y: 3\n",
        "a: 1\na: 2\n",
        "base: {<<: {x: 1}, x: 2, x: 3}\n",
        "? [a, b]\n: 1\n",
    ],
)
def test_the_stub_reads_yaml_as_the_daemon_s_config_does(text: str) -> None:
    """sitl_stub may not import companion, so it has its own strict loader: the same values,
    the same refusals (a scenario `companion demo` accepts, sitl-stub must too)."""
    import yaml

    from companion import yaml_strict
    from sitl_stub.scenario_schema import _StrictLoader

    def load(f: object) -> object:
        try:
            return f()  # type: ignore[operator]
        except yaml.YAMLError as exc:
            return type(exc).__name__, str(exc).splitlines()[0]

    ours = load(lambda: yaml_strict.load_yaml_text(text))
    stubs = load(lambda: yaml.load(text, Loader=_StrictLoader))
    assert ours == stubs
