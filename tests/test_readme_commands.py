"""The README's first code block holds the two commands a new user runs; CI runs the second."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    match = re.search(r"```[a-z]*\n(.*?)```", text, flags=re.S)
    assert match, "README.md has no code block"
    return [line for line in match.group(1).splitlines() if line.strip()]


def test_readme_first_block_has_demo_and_test_commands() -> None:
    commands = _readme_commands()
    assert len(commands) == 2, commands
    assert "companion demo" in commands[0]
    assert "pytest" in commands[1]
    for tool in ("ruff check", "ruff format --check", "mypy"):
        assert tool in commands[1], tool


def test_ci_runs_exactly_the_readme_test_command() -> None:
    ci_lines = [
        line
        for line in (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
        if line.strip() and not line.lstrip().startswith("#")
    ]
    assert ci_lines[-1] == _readme_commands()[1]
