"""The pure core does no I/O: walk its imports (architecture "Layers", docs/design.md "Shape")."""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pytest

FORBIDDEN = {
    "socket",
    "time",
    "threading",
    "logging.handlers",
    "pymavlink",
    "select",
    "asyncio",
    "subprocess",
}
PURE = [
    "companion.guidance",
    "companion.estimation",
    "companion.geometry",
    "companion.tracking",
    "companion.vehicle_forecast",
    "companion.supervisor",
    "companion.envelope",
    "companion.core",
    "companion.radius",
    "companion.config",
    "companion.validation",
    "companion.core_types",
]


def _files(module: str, whole_package: bool) -> list[Path]:
    spec = importlib.util.find_spec(module)
    assert spec is not None and spec.origin is not None, module
    origin = Path(spec.origin)
    if origin.name == "__init__.py" and whole_package:
        return sorted(origin.parent.rglob("*.py"))
    return [origin]


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out |= {f"{node.module}.{a.name}" for a in node.names}
    return out


def _closure(module: str) -> dict[str, set[str]]:
    """Every companion module reachable from ``module`` -> the names it imports."""
    seen: dict[str, set[str]] = {}
    todo = [module]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        names: set[str] = set()
        for f in _files(m, whole_package=m == module):
            names |= _imports(f)
        seen[m] = names
        for n in names:
            if not n.startswith("companion"):
                continue
            try:
                found = importlib.util.find_spec(n) is not None
            except (ModuleNotFoundError, ValueError):
                found = False  # "from companion.x import name": the module is the prefix
            if found:
                todo.append(n)
    return seen


def _forbidden(name: str) -> bool:
    return any(name == f or name.startswith(f + ".") for f in FORBIDDEN)


@pytest.mark.parametrize("module", PURE)
def test_pure_module_imports_no_io(module: str) -> None:
    bad = {(m, n) for m, names in _closure(module).items() for n in names if _forbidden(n)}
    assert not bad, f"{module} reaches I/O imports: {sorted(bad)}"


def test_only_config_may_import_yaml() -> None:
    for module in PURE:
        for m, names in _closure(module).items():
            if m not in ("companion.config", "companion.yaml_strict"):
                assert "yaml" not in names, m


def test_the_walker_catches_a_forbidden_import(tmp_path: Path) -> None:
    f = tmp_path / "m.py"
    f.write_text("import time\nfrom pymavlink import mavutil\n")
    assert {n for n in _imports(f) if _forbidden(n)} == {"time", "pymavlink", "pymavlink.mavutil"}
