"""The demo's pieces that need no simulator: prepared files, steps.csv tailing, refusals."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
import yaml

from companion.app import demo


def test_prepare_wires_port_origin_duration_and_pilot_switch(tmp_path: Path) -> None:
    scenario_src = demo.find_file(demo.DEFAULT_SCENARIO)
    config_src = demo.find_file(demo.DEFAULT_CONFIG)
    prep = demo.prepare(tmp_path, scenario_src, config_src, duration_s=120.0, port=40123)
    scenario = yaml.safe_load(prep.scenario.read_text())
    config = yaml.safe_load(prep.config.read_text())
    src = yaml.safe_load(scenario_src.read_text())
    assert scenario["vehicles"][0]["endpoint"] == "udpout:127.0.0.1:40123"
    assert config["link"]["autopilot"] == "udpin:127.0.0.1:40123"
    assert scenario["duration_s"] == 120.0
    assert config["origin"] == {
        "lat_deg": src["origin_lat_deg"],
        "lon_deg": src["origin_lon_deg"],
        "alt_m": src["origin_alt_m"],
    }
    assert config["log"]["dir"] == str(tmp_path)
    switch = scenario["faults"]["mode_changes"][-1]
    assert switch == {"t_s": demo.ENGAGE_AT_S, "sysid": prep.sysid, "mode": "GUIDED"}
    # The simulator's own strict loader accepts what the demo wrote.
    from sitl_stub.scenario import load_scenario

    assert load_scenario(prep.scenario).duration_s == 120.0


def test_prepare_refuses_a_bad_config(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("vehicle:\n  airspeed_m_s: -3\n")
    with pytest.raises(demo.DemoError, match="airspeed_m_s"):
        demo.prepare(tmp_path, demo.find_file(demo.DEFAULT_SCENARIO), bad, 60.0, 40000)


@pytest.mark.parametrize(
    ("which", "content", "wanted"),
    [
        ("config", b"origin: [1]\n", "origin must be a mapping of keys, got [1]"),
        ("config", b"link: 3\n", "link must be a mapping of keys, got 3"),
        ("config", b"vehicle: {airspeed_m_s: \xff}\n", "not UTF-8 text: byte 0xff"),
        ("config", b"log: {}\nlog: {}\n", "duplicate key 'log'"),
        ("scenario", b"vehicles: [{sysid: abc}]\n", "vehicles[0].sysid = 'abc' is not an int"),
        ("scenario", b"vehicles: [{}]\nfaults: 5\n", "faults must be a mapping of keys, got 5"),
    ],
)
def test_prepare_names_what_is_wrong_in_its_inputs(
    tmp_path: Path, which: str, content: bytes, wanted: str
) -> None:
    """Each is refused as a DemoError naming the file and the key (demo.main: exit 2)."""
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(content)
    scenario, config = demo.find_file(demo.DEFAULT_SCENARIO), demo.find_file(demo.DEFAULT_CONFIG)
    if which == "config":
        config = bad
    else:
        scenario = bad
    with pytest.raises(demo.DemoError) as exc:
        demo.prepare(tmp_path / "out", scenario, config, 60.0, 40000)
    assert wanted in str(exc.value) and "bad.yaml" in str(exc.value)


def test_step_tail_returns_only_complete_new_rows(tmp_path: Path) -> None:
    path = tmp_path / "steps.csv"
    tail = demo.StepTail(path)
    assert tail.rows() == []  # not written yet
    path.write_text("t_s,state,radial_error_m\n0.0,DISENGAGED,\n0.05,TRA")
    assert tail.rows() == [{"t_s": "0.0", "state": "DISENGAGED", "radial_error_m": ""}]
    with open(path, "a") as f:
        f.write("CKING,12.5\n0.1,TRACKING,11.0\n")
    assert [r["radial_error_m"] for r in tail.rows()] == ["12.5", "11.0"]
    assert tail.rows() == []


def test_progress_lines_without_a_terminal() -> None:
    out = io.StringIO()
    p = demo.Progress(out)
    rows = [
        {"t_s": "0", "state": "DISENGAGED", "radial_error_m": "", "circle_radius_m": ""},
        {"t_s": "10", "state": "TRACKING", "radial_error_m": "300", "circle_radius_m": "130"},
        {"t_s": "40", "state": "TRACKING", "radial_error_m": "4.0", "circle_radius_m": "130"},
    ]
    for r in rows:
        p.show(r)
    lines = out.getvalue().splitlines()
    assert len(lines) == 2  # t = 10 s is within PROGRESS_EVERY_S of t = 0
    assert "waiting for the pilot" in lines[0]
    assert "on the circle" in lines[1] and "4.0 m" in lines[1] and "R 130 m" in lines[1]


def test_missing_scenario_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = demo.main(["--scenario", str(tmp_path / "nope.yaml"), "--out-dir", str(tmp_path)])
    assert rc == 2
    assert "nope.yaml" in capsys.readouterr().err


def test_report_scores_and_skips_the_plot_without_matplotlib(
    synthetic_logdir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "matplotlib", None)
    prep = demo.Prepared(synthetic_logdir / "scenario.yaml", synthetic_logdir / "c.yaml", 1, "x")
    out = io.StringIO()
    assert demo._report(synthetic_logdir, prep, [], no_plot=False, out=out) == 0
    text = out.getvalue()
    assert "capture                at t = " in text and "PASS" in text
    assert "skipped: matplotlib is needed" in text and "pip install 'companion[plot]'" in text
    assert "mission passed" in text
    # A crash reported by the run fails the mission even with a good scorecard.
    out = io.StringIO()
    rc = demo._report(synthetic_logdir, prep, ["the daemon exited with status 1"], True, out)
    assert rc == 1 and "MISSION FAILED: the daemon exited with status 1" in out.getvalue()


def test_default_output_dirs_never_collide(tmp_path: Path) -> None:
    base = tmp_path / "companion-demo-20260101-000000"
    first, second = demo._fresh_dir(base), demo._fresh_dir(base)
    assert first == base.resolve() and second.name == base.name + "-2"
    assert first.is_dir() and second.is_dir()


def test_prepare_lets_the_daemon_believe_the_simulators_speed(tmp_path: Path) -> None:
    """The clock's rate bound (link.time_rate_max) must allow the demo's --speed, 2x over."""
    scenario_src = demo.find_file(demo.DEFAULT_SCENARIO)
    config_src = demo.find_file(demo.DEFAULT_CONFIG)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    slow = demo.prepare(tmp_path / "a", scenario_src, config_src, 60.0, 40123, speed=4.0)
    fast = demo.prepare(tmp_path / "b", scenario_src, config_src, 60.0, 40124, speed=50.0)
    assert yaml.safe_load(slow.config.read_text())["link"]["time_rate_max"] == 20.0
    assert yaml.safe_load(fast.config.read_text())["link"]["time_rate_max"] == 100.0
    from companion.config import load_config

    assert load_config(fast.config).link.time_rate_max == 100.0
