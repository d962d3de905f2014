"""Config schema (issue 6 "Configuration"): strict loading, refusals that name key/value/range."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path
from typing import get_args

import pytest
import yaml

from companion import config as cfgmod
from companion.config import (
    Config,
    ConfigError,
    TargetModel,
    key_specs,
    load_config,
    parse_config,
    to_mapping,
)
from companion.estimation.estimator import TARGET_MODELS

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted(p for p in (ROOT / "configs").glob("*.yaml"))


def test_defaults_are_valid_and_round_trip() -> None:
    c = parse_config({})
    assert c == Config()
    assert parse_config(to_mapping(c)) == c


def test_round_trip_through_yaml_with_every_section(tmp_path: Path) -> None:
    data = {
        "link": {"autopilot": "tcp:127.0.0.1:5760", "autopilot_sysid": 7},
        "vehicle": {"profile": "px4", "model": "male", "airspeed_m_s": 25, "r_min_m": 90.0},
        "target": {
            "source": "follow_target",
            "sysid": 9,
            "compid": 1,
            "link": "udpin:0.0.0.0:1",
            "model": "imm",
        },
        "guidance": {"law": "lyapunov3d", "radius": 120, "eps_m": 4.5},
        "output": {"style": "path", "rate_hz": 50, "lookahead_m": 80.0},
        "origin": {"lat_deg": -35.36, "lon_deg": 149.16, "alt_m": 584.0},
        "log": {"dir": "/var/log/companion", "named_value_rate_hz": 2.0, "level": "DEBUG"},
    }
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(data))
    c = load_config(p)
    assert c.vehicle.airspeed_m_s == 25.0 and isinstance(c.vehicle.airspeed_m_s, float)
    assert c.guidance.radius == 120.0 and c.origin is not None and c.origin.alt_m == 584.0
    assert c.vehicle.rate_limits_rad_s[2] == pytest.approx(25.0 / 90.0)
    assert c.target.model == "imm"
    p2 = tmp_path / "c2.yaml"
    p2.write_text(yaml.safe_dump(to_mapping(c)))
    assert load_config(p2) == c
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.vehicle.airspeed_m_s = 3.0  # type: ignore[misc]


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_config_loads(path: Path) -> None:
    c = load_config(path)
    assert isinstance(c, Config)


def test_the_required_configs_are_shipped() -> None:
    names = {p.name for p in SHIPPED}
    for n in (
        "ardupilot_hale_time_optimal_rates.yaml",
        "ardupilot_hale_waypoints.yaml",
        "ardupilot_hale_autopilot_loiter.yaml",
        "px4_hale_path.yaml",
        "px4_male_lyapunov3d.yaml",
        "px4_hale_autopilot_loiter.yaml",
    ):
        assert n in names


def _numeric_specs() -> list[cfgmod.KeySpec]:
    return [s for s in key_specs() if s.lo is not None and s.hi is not None]


def _with(path: str, value: object) -> dict[str, dict[str, object]]:
    section, key = path.split(".")
    return {section: {key: value}}


@pytest.mark.parametrize("spec", _numeric_specs(), ids=lambda s: s.path)
def test_out_of_range_refusal_names_key_value_and_range(spec: cfgmod.KeySpec) -> None:
    assert spec.lo is not None and spec.hi is not None
    for bad in (spec.lo - 1.0, spec.hi + 1.0):
        if spec.type_text.startswith("int"):
            bad = int(bad)
        with pytest.raises(ConfigError) as exc:
            parse_config(_with(spec.path, bad))
        msg = str(exc.value)
        assert spec.path in msg and repr(bad) in msg
        assert f"[{spec.lo:g}, {spec.hi:g}]" in msg


@pytest.mark.parametrize("spec", _numeric_specs(), ids=lambda s: s.path)
def test_range_ends_are_accepted(spec: cfgmod.KeySpec) -> None:
    # Ends that are valid on their own (cross-key rules are tested separately).
    for ok in (spec.lo, spec.hi):
        data = _with(spec.path, int(ok) if spec.type_text.startswith("int") else ok)  # type: ignore[arg-type]
        try:
            parse_config(data)
        except ConfigError as e:
            # only a cross-key rule may refuse a range end, and then it names another key too
            keys = set(re.findall(r"\b[a-z]+\.[a-z_0-9]+\b", str(e)))
            assert keys - {spec.path}, str(e)


@pytest.mark.parametrize(
    ("data", "needles"),
    [
        ({"guidance": {"nope": 1}}, ["guidance.nope", "1", "allowed keys"]),
        ({"wat": {}}, ["wat", "allowed sections"]),
        ({"guidance": {"law": "pid"}}, ["guidance.law", "'pid'", "'time-optimal'"]),
        ({"target": {"model": "IMM"}}, ["target.model", "'IMM'", "'ekf'", "'imm'", "'cv'"]),
        ({"output": {"style": "Rates"}}, ["output.style", "'Rates'", "'autopilot-loiter'"]),
        ({"guidance": {"radius": "big"}}, ["guidance.radius", "'big'", "'min'", "'auto'"]),
        ({"guidance": {"radius": 10}}, ["guidance.radius", "10", "vehicle.r_min_m", "[60"]),
        ({"vehicle": {"airspeed_m_s": "fast"}}, ["vehicle.airspeed_m_s", "'fast'", "[3, 100]"]),
        ({"vehicle": {"airspeed_m_s": True}}, ["vehicle.airspeed_m_s", "True"]),
        ({"vehicle": {"airspeed_m_s": float("nan")}}, ["vehicle.airspeed_m_s", "nan"]),
        ({"link": {"autopilot_sysid": 1.5}}, ["link.autopilot_sysid", "1.5", "integer"]),
        ({"target": {"lost_after_s": None}}, ["target.lost_after_s", "null"]),
        ({"link": {"autopilot": ""}}, ["link.autopilot", "''"]),
        ({"vehicle": {"r_min_m": 10.0}}, ["vehicle.r_min_m", "10.0", "roll_limit_deg"]),
        ({"guidance": {"law": "lyapunov3d"}}, ["guidance.law", "vehicle.model", "'hale'"]),
        (
            {"vehicle": {"model": "male"}, "guidance": {"law": "lyapunov3d", "direction": "cw"}},
            ["guidance.direction", "'cw'", "'ccw'"],
        ),
        ({"link": {"source_compid": 1}}, ["link.source_compid", "1"]),
        (
            {"guidance": {"radius_target_accel_m_s2": 1.0}},
            ["guidance.radius_target_accel_m_s2", "1.0", "'auto'", "'min'"],
        ),
        (
            {"guidance": {"radius": "auto", "radius_target_accel_m_s2": 30.0}},
            ["guidance.radius_target_accel_m_s2", "30.0", "vehicle.r_min_m", "allowed [0, "],
        ),
        (  # exactly V^2 / r_min (20 m/s, 60 m by default): no turn left
            {"guidance": {"radius": "auto", "radius_target_accel_m_s2": 20.0**2 / 60.0}},
            ["guidance.radius_target_accel_m_s2", "6.66", "100000 m"],
        ),
        (  # a float below V^2 / r_min that the runtime's 1 - a r_min / V^2 <= 0 refuses
            {
                "vehicle": {"airspeed_m_s": 15.0, "r_min_m": 74.0},
                "guidance": {"radius": "auto", "radius_target_accel_m_s2": 3.0405405405405403},
            },
            ["guidance.radius_target_accel_m_s2", "3.0405405405405403"],
        ),
        ({"guidance": []}, ["guidance", "mapping"]),
    ],
)
def test_refusals_name_the_key_and_value(data: dict[str, object], needles: list[str]) -> None:
    with pytest.raises(ConfigError) as exc:
        parse_config(data, source="x.yaml")
    msg = str(exc.value)
    for n in needles:
        assert n in msg, (n, msg)


def test_load_config_refuses_bad_yaml_and_missing_file(tmp_path: Path) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text("guidance: [unclosed\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml"):
        load_config(p)
    with pytest.raises(ConfigError, match=r"missing\.yaml"):
        load_config(tmp_path / "missing.yaml")
    p.write_text("!!python/object/apply:os.system ['true']\n")  # safe_load refuses tags
    with pytest.raises(ConfigError):
        load_config(p)


def test_load_config_names_the_file_in_every_refusal(tmp_path: Path) -> None:
    p = tmp_path / "site.yaml"
    for text, key in (
        ("output:\n  rate_hz: 500\n", "output.rate_hz"),
        ("vehicle:\n  air_speed: 20\n", "vehicle.air_speed"),
        ("guidance: [unclosed\n", "line 1"),
    ):
        p.write_text(text)
        with pytest.raises(ConfigError) as info:
            load_config(p)
        message = str(info.value)
        assert message.startswith(str(p)), message
        assert key in message and "<unicode string>" not in message, message


def test_an_empty_config_file_is_refused(tmp_path: Path) -> None:
    p = tmp_path / "empty.yaml"
    p.write_text("# nothing here\n")
    with pytest.raises(ConfigError, match=r"empty\.yaml: the config file is empty"):
        load_config(p)


def test_every_key_has_unit_doc_default_and_bounds_where_numeric() -> None:
    for s in key_specs():
        assert s.doc, s.path
        numeric = not s.choices and ("float" in s.type_text or "int" in s.type_text)
        if numeric and s.path != "guidance.radius":
            assert s.lo is not None and s.hi is not None, s.path
            if s.default is not None:
                assert s.lo <= s.default <= s.hi, s.path
        if s.path.endswith(("_m", "_s", "_m_s", "_hz", "_deg", "_rad_s")):
            assert s.unit, s.path


def test_docs_config_md_lists_every_key_and_is_current() -> None:
    text = (ROOT / "docs" / "config.md").read_text(encoding="utf-8")
    for s in key_specs():
        assert f"`{s.path}`" in text, s.path
    assert text == cfgmod.reference_markdown()


@pytest.mark.parametrize("radius", ["min", 80.0, 87.9])
def test_smooth_below_1_1_r_min_is_refused_naming_the_key(radius: object) -> None:
    with pytest.raises(ConfigError) as exc:
        parse_config(
            {"vehicle": {"r_min_m": 80.0}, "guidance": {"law": "smooth", "radius": radius}},
            source="x.yaml",
        )
    msg = str(exc.value)
    assert "guidance.radius" in msg and repr(radius) in msg and "88 m" in msg
    parse_config({"vehicle": {"r_min_m": 80.0}, "guidance": {"law": "smooth", "radius": 88.0}})


@pytest.mark.parametrize("bad", [0.29, 1.01, 0.0])
def test_turn_efficiency_out_of_range_is_refused_naming_the_key(bad: float) -> None:
    with pytest.raises(ConfigError) as exc:
        parse_config({"vehicle": {"turn_efficiency": bad}}, source="x.yaml")
    msg = str(exc.value)
    assert "vehicle.turn_efficiency" in msg and repr(bad) in msg and "[0.3, 1]" in msg


def test_r_min_check_uses_the_turn_efficiency() -> None:
    # V = 20, 45 deg: the tightest turn is V^2 / (eta g tan 45) = 40.79 / eta m.
    base = {"airspeed_m_s": 20.0, "roll_limit_deg": 45.0, "r_min_m": 60.0}
    r_bank = 20.0**2 / (0.6 * cfgmod.GRAVITY_M_S2)  # 67.98 m > 60
    assert cfgmod.bank_limited_radius_m(
        parse_config({"vehicle": {**base, "r_min_m": 70.0, "turn_efficiency": 0.6}}).vehicle
    ) == pytest.approx(r_bank)
    assert parse_config({"vehicle": {**base, "turn_efficiency": 0.75}}).vehicle.r_min_m == 60.0
    with pytest.raises(ConfigError) as exc:
        parse_config({"vehicle": {**base, "turn_efficiency": 0.6}})
    msg = str(exc.value)
    assert "vehicle.r_min_m" in msg and "vehicle.turn_efficiency = 0.6" in msg
    assert f"[{r_bank:.1f}, 5000]" in msg


@pytest.mark.parametrize(
    ("profile", "style", "why"),
    [
        ("px4", "rates", "bypassing TECS"),
        ("px4", "waypoints", "go-to point"),
        ("ardupilot", "path", "altitude"),
    ],
)
def test_styles_the_firmware_does_not_fly_are_refused(profile: str, style: str, why: str) -> None:
    with pytest.raises(ConfigError) as exc:
        parse_config({"vehicle": {"profile": profile}, "output": {"style": style}})
    msg = str(exc.value)
    assert f"output.style = {style!r}" in msg and f"vehicle.profile = {profile!r}" in msg
    assert why in msg and "allowed" in msg


def test_ardupilot_waypoint_carrot_inside_loiter_radius_is_warned() -> None:
    def warn(output: dict[str, object], profile: str = "ardupilot") -> list[str]:
        out = {"style": "waypoints", "ardupilot_waypoint_message": "mission_item_int", **output}
        return cfgmod.config_warnings(
            parse_config({"vehicle": {"profile": profile}, "output": out})
        )

    w = warn({"lookahead_s": 3.0})  # 60 m at 20 m/s: on ArduPlane's WP_LOITER_RAD
    assert len(w) == 1 and "output.lookahead_s" in w[0] and "WP_LOITER_RAD" in w[0]
    assert "output.lookahead_m = 100.0" in warn({"lookahead_m": 100.0})[0]
    assert warn({"lookahead_s": 6.0}) == []  # 120 m = 2 x 60 m
    assert cfgmod.config_warnings(parse_config({"output": {"style": "rates"}})) == []
    # DO_REPOSITION carrots carry a 2 m loiter radius: homed on, whatever the lookahead
    short = {"style": "waypoints", "lookahead_s": 1.0}
    assert cfgmod.config_warnings(parse_config({"output": short})) == []


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_configs_raise_no_warning(path: Path) -> None:
    """Except the PX4 DO_ORBIT baseline's: its orbit updates are mode switches to HOLD."""
    warnings = cfgmod.config_warnings(load_config(path))
    if path.name == "px4_hale_autopilot_loiter.yaml":
        assert len(warnings) == 1 and "Commander::handle_command" in warnings[0]
        assert "DO_ORBIT" in path.read_text()
    else:
        assert warnings == []


@pytest.mark.parametrize(("rate_hz", "warned"), [(40.0, False), (40.5, True), (50.0, True)])
def test_an_arduplane_stream_rate_it_refuses_is_warned_of(rate_hz: float, warned: bool) -> None:
    cfg = parse_config({"output": {"rate_hz": rate_hz}})
    found = [w for w in cfgmod.config_warnings(cfg) if "SCHED_LOOP_RATE" in w]
    assert bool(found) is warned
    if warned:
        assert f"output.rate_hz = {rate_hz!r}" in found[0]
    px4 = {"vehicle": {"profile": "px4"}, "output": {"style": "path", "rate_hz": rate_hz}}
    assert not [w for w in cfgmod.config_warnings(parse_config(px4)) if "SCHED" in w]


@pytest.mark.parametrize(
    ("over", "warned"),
    [
        ({}, False),  # the schema's default: ArduPlane rates, time-optimal, lag 0.5
        ({"vehicle": {"turn_lag_s": 0.0}}, True),
        ({"vehicle": {"turn_lag_s": 0.25}}, False),
        # at 0 too: smooth takes the lead but was not flown at 0 (the 11.8 deg were the
        # time-optimal law's); waypoints take none; PX4 flies its own roll loop
        ({"vehicle": {"turn_lag_s": 0.0}, "guidance": {"law": "smooth", "radius": 100.0}}, False),
        (
            {"vehicle": {"turn_lag_s": 0.0}, "output": {"style": "waypoints", "lookahead_s": 6.0}},
            False,
        ),
        ({"vehicle": {"profile": "px4", "turn_lag_s": 0.0}, "output": {"style": "path"}}, False),
    ],
)
def test_arduplane_rates_without_a_roll_lag_are_warned_of(
    over: dict[str, dict[str, object]], warned: bool
) -> None:
    found = [w for w in cfgmod.config_warnings(parse_config(over)) if "turn_lag_s" in w]
    assert bool(found) is warned
    if warned:
        assert found[0].startswith("vehicle.turn_lag_s = 0.0 with ArduPlane rates")


def test_the_target_models_are_the_estimator_s() -> None:
    assert sorted(get_args(TargetModel)) == sorted(TARGET_MODELS)
