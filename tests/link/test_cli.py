"""`companion` CLI: exit codes, the config summary, lazy dispatch of demo/plot."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from companion.app import cli

REPO = Path(__file__).resolve().parents[2]


def test_check_config_valid_prints_summary(capsys: pytest.CaptureFixture[str]) -> None:
    rc = cli.main(["check-config", str(REPO / "configs" / "px4_male_lyapunov3d.yaml")])
    out = capsys.readouterr().out
    assert rc == 0
    assert "valid" in out and "lyapunov3d" in out and "px4" in out


def test_check_config_refusal_exits_2_naming_the_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("output:\n  rate_hz: 500\n")
    assert cli.main(["check-config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "output.rate_hz" in err and "500" in err


def test_check_config_warns_about_a_carrot_inside_the_loiter_circle(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    shipped = (REPO / "configs" / "ardupilot_hale_waypoints.yaml").read_text()
    assert cli.main(["check-config", str(REPO / "configs" / "ardupilot_hale_waypoints.yaml")]) == 0
    assert "warning" not in capsys.readouterr().err
    short = tmp_path / "short.yaml"
    # MISSION_ITEM_INT carries no loiter radius: ArduPlane circles it at WP_LOITER_RAD
    short.write_text(
        shipped.replace("lookahead_s: 8.0", "lookahead_s: 3.0").replace(
            "message: do_reposition", "message: mission_item_int"
        )
    )
    assert "lookahead_s: 3.0" in short.read_text()
    assert cli.main(["check-config", str(short)]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "output.lookahead_s" in err and "WP_LOITER_RAD" in err


def test_run_with_bad_config_exits_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("link: {nope: 1}\n")
    assert cli.main(["run", "--config", str(bad)]) == 2


def test_usage_errors_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main([]) == 2
    assert cli.main(["run"]) == 2


def test_version() -> None:
    p = subprocess.run(
        [sys.executable, "-m", "companion.app.cli", "--version"],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert p.returncode == 0 and p.stdout.startswith("companion ")


def test_missing_subcommand_module_has_a_clear_message(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert cli._dispatch("companion.app.no_such_module", []) == 1
    assert "not available" in capsys.readouterr().err


def test_plot_is_dispatched_with_its_own_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    # plot owns its argv: without LOGDIR it is plot's own parser that refuses (exit 2)
    with pytest.raises(SystemExit) as exc:
        cli.main(["plot"])
    assert exc.value.code == 2
    assert "logdir" in capsys.readouterr().err


def test_daemon_never_imports_matplotlib() -> None:
    code = "import sys, companion.app.cli, companion.app.daemon; print('matplotlib' in sys.modules)"
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                       check=False)  # fmt: skip
    assert p.stdout.strip() == "False"
