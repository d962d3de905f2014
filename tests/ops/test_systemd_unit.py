"""systemd/companion.service: the directives issue 4 asks for, and `systemd-analyze verify`."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

UNIT = Path(__file__).resolve().parents[2] / "systemd" / "companion.service"


def _directives(text: str) -> dict[tuple[str, str], list[str]]:
    """(section, key) -> values in order; systemd allows a key several times."""
    out: dict[tuple[str, str], list[str]] = {}
    section = ""
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("[") and line.endswith("]"):
            section = line[1:-1]
            continue
        key, _, value = line.partition("=")
        out.setdefault((section, key.strip()), []).append(value.strip())
    return out


def test_unit_has_notify_watchdog_restart_brake_and_hardening() -> None:
    d = _directives(UNIT.read_text())
    one = {k: v[-1] for k, v in d.items()}
    assert one["Service", "Type"] == "notify"
    assert one["Service", "Restart"] == "on-failure"
    assert one["Service", "KillSignal"] == "SIGTERM"
    assert float(one["Service", "WatchdogSec"].removesuffix("s")) > 0
    assert int(one["Unit", "StartLimitBurst"]) >= 1
    assert int(one["Unit", "StartLimitIntervalSec"]) > 0
    exec_start = one["Service", "ExecStart"].split()
    assert (
        exec_start[1:3] == ["run", "--config"] and exec_start[3] == "/etc/companion/companion.yaml"
    )
    for key, value in [
        ("DynamicUser", "yes"),
        ("SupplementaryGroups", "dialout"),
        ("DevicePolicy", "closed"),
        ("ProtectSystem", "strict"),
        ("ProtectHome", "yes"),
        ("PrivateTmp", "yes"),
        ("NoNewPrivileges", "yes"),
        ("IPAddressDeny", "any"),
        ("IPAddressAllow", "localhost"),
        ("StateDirectory", "companion"),
        ("LogsDirectory", "companion"),
    ]:
        assert one["Service", key] == value, key
    assert "/dev/ttyAMA0 rw" in d["Service", "DeviceAllow"]
    # The log dir handed to the daemon is the one systemd creates and makes writable.
    assert exec_start[exec_start.index("--log-dir") + 1] == "/var/log/companion"


def _verify(unit: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["systemd-analyze", "verify", str(unit)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=unit.parent,
    )


@pytest.mark.skipif(
    shutil.which("systemd-analyze") is None,
    reason="systemd-analyze is not installed (apt-get install systemd provides it)",
)
def test_systemd_analyze_verify_passes(tmp_path: Path) -> None:
    # verify also checks that ExecStart's binary exists: point it at this interpreter's
    # `companion` script (installed by pip install -e) instead of /opt/companion/venv.
    exe = Path(sys.executable).with_name("companion")
    if not exe.exists():
        pytest.skip(f"no companion entry point next to {sys.executable} (pip install -e . first)")
    text = UNIT.read_text().replace("/opt/companion/venv/bin/companion", str(exe))
    unit = tmp_path / "companion.service"
    unit.write_text(text)
    result = _verify(unit)
    assert result.returncode == 0 and result.stderr.strip() == "", result.stderr
    # The tool does catch mistakes (so a pass above means something).
    broken = tmp_path / "broken" / "companion.service"
    broken.parent.mkdir()
    broken.write_text(text.replace("Type=notify", "Type=notifyy"))
    assert "notifyy" in _verify(broken).stderr
