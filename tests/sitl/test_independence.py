"""sitl_stub never imports companion/ (issue 5): the two meet only over MAVLink.

Walks every module's AST, so an import inside a function or under TYPE_CHECKING counts too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "sitl_stub"
FORBIDDEN = "companion"


def imported_modules(source: str, module: str) -> set[str]:
    """Absolute names of everything a module imports (relative imports resolved)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")[: -node.level]
                names.add(".".join([*base, *([node.module] if node.module else [])]))
            elif node.module:
                names.add(node.module)
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute | ast.Name)
            and getattr(node.func, "attr", getattr(node.func, "id", "")) == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            names.add(node.args[0].value)
    return names


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


SOURCES = sorted(PACKAGE.rglob("*.py"))


def test_the_walk_sees_the_whole_package() -> None:
    names = {module_name(p) for p in SOURCES}
    assert {"sitl_stub.runner", "sitl_stub.autopilot.common", "sitl_stub.vehicles"} <= names


@pytest.mark.parametrize("path", SOURCES, ids=[module_name(p) for p in SOURCES])
def test_no_sitl_stub_module_imports_companion(path: Path) -> None:
    imports = imported_modules(path.read_text(encoding="utf-8"), module_name(path))
    bad = sorted(n for n in imports if n == FORBIDDEN or n.startswith(FORBIDDEN + "."))
    assert not bad, f"{module_name(path)} imports {bad}"


@pytest.mark.parametrize(
    "source",
    [
        "import companion",
        "import companion.guidance as g",
        "from companion.link import codec",
        "def f():\n    from companion import tracking\n",
        "import importlib\nimportlib.import_module('companion.app')",
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import companion.config\n",
    ],
)
def test_the_walk_catches_every_form_of_import(source: str) -> None:
    imports = imported_modules(source, "sitl_stub.x")
    assert any(n == FORBIDDEN or n.startswith(FORBIDDEN + ".") for n in imports)


def test_relative_imports_resolve_inside_the_package() -> None:
    assert imported_modules("from .common import Autopilot", "sitl_stub.autopilot.px4") == {
        "sitl_stub.autopilot.common"
    }
    assert "companion" not in imported_modules("from ..vehicles import x", "sitl_stub.autopilot.a")
