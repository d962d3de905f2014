"""Strict readers for the scenario YAML: typed values, ranges, unknown and duplicate keys.

Each error is a :class:`ScenarioError` naming the file, the key path, the value and what is
allowed (``vehicles[0].airspeed_m_s = 2: allowed a finite number in [5, 100]``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

import yaml

from sitl_stub.geo import Origin, geodetic_to_enu
from sitl_stub.scenario_specs import ScenarioError, Window

_MISSING = object()


class _Reader:
    """Reads one mapping; remembers which keys were used so the rest can be refused."""

    def __init__(self, data: Any, path: str, source: str) -> None:
        if not isinstance(data, Mapping):
            raise ScenarioError(f"{source}: {path or '<top>'}: expected a mapping, got {data!r}")
        self.data = data
        self.path = path
        self.source = source
        self.used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def fail(self, name: str, value: Any, allowed: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {self.key(name)} = {value!r}: allowed {allowed}")

    def has(self, name: str) -> bool:
        return name in self.data and self.data[name] is not None

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        self.used.add(name)
        if name not in self.data or self.data[name] is None:
            if default is _MISSING:
                raise ScenarioError(f"{self.source}: {self.key(name)} is required")
            return default
        return self.data[name]

    def number(
        self,
        name: str,
        default: Any = _MISSING,
        lo: float = -math.inf,
        hi: float = math.inf,
        lo_open: bool = False,
        hi_open: bool = False,
    ) -> float:
        value = self.raw(name, default)
        return _check_number(value, lo, hi, lo_open, hi_open, lambda a: self.fail(name, value, a))

    def integer(self, name: str, default: Any = _MISSING, lo: int = 0, hi: int = 2**31) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise self.fail(name, value, f"an integer in [{lo}, {hi}]")
        return value

    def string(self, name: str, default: Any = _MISSING, choices: Sequence[str] = ()) -> str:
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise self.fail(name, value, "a string")
        if choices and value not in choices:
            raise self.fail(name, value, "one of " + ", ".join(sorted(choices)))
        return value

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.fail(name, value, "true or false")
        return value

    def refuse(self, name: str, why: str) -> None:
        if name in self.data:
            raise ScenarioError(f"{self.source}: {self.key(name)}: not allowed here ({why})")

    def finish(self) -> None:
        unknown = sorted(str(k) for k in self.data if k not in self.used)
        if unknown:
            raise ScenarioError(
                f"{self.source}: unknown key {self.key(unknown[0])!r}"
                f" (allowed here: {', '.join(sorted(self.used))})"
            )


def _interval(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def _check_number(
    value: Any, lo: float, hi: float, lo_open: bool, hi_open: bool, fail: Any
) -> float:
    allowed = "a finite number in " + _interval(lo, hi, lo_open, hi_open)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise fail(allowed)
    x = float(value)
    if not math.isfinite(x):
        raise fail(allowed)
    if x < lo or x > hi or (lo_open and x == lo) or (hi_open and x == hi):
        raise fail(allowed)
    return x


def _list(r: _Reader, name: str) -> list[Any]:
    value = r.raw(name, [])
    if not isinstance(value, list):
        raise r.fail(name, value, "a list")
    return value


def _window_list(r: _Reader, name: str, duration_s: float) -> tuple[Window, ...]:
    windows = []
    for i, item in enumerate(_list(r, name)):
        key = f"{r.key(name)}[{i}]"
        ok = isinstance(item, list) and len(item) == 2
        nums = []
        if ok:
            for x in item:
                try:
                    nums.append(_check_number(x, 0.0, duration_s, False, False, ValueError))
                except ValueError:
                    ok = False
        if not ok or nums[0] >= nums[1]:
            raise ScenarioError(
                f"{r.source}: {key} = {item!r}: allowed [start_s, end_s] with "
                f"0 <= start_s < end_s <= duration_s ({duration_s:g})"
            )
        windows.append(Window(nums[0], nums[1]))
    return tuple(windows)


def _start(
    r: _Reader, origin: Origin, default_alt_m: float
) -> tuple[float, float, float, tuple[float, float, float]]:
    lat = r.number("start_lat_deg", origin.lat_deg, -90.0, 90.0, True, True)
    lon = r.number("start_lon_deg", origin.lon_deg, -180.0, 180.0)
    alt = r.number("start_alt_m", default_alt_m, -500.0, 30000.0)
    enu = geodetic_to_enu(lat, lon, alt, origin)
    if math.hypot(enu[0], enu[1]) > 100e3:
        raise ScenarioError(
            f"{r.source}: {r.key('start_lat_deg')}/{r.key('start_lon_deg')} = ({lat!r}, {lon!r}):"
            " allowed within 100 km of the origin"
        )
    return lat, lon, alt, enu


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that refuses a key given twice in one mapping (PyYAML keeps the last) or a
    key that is not a name or a number, and reads ``1e-3`` (YAML 1.1: a string) as a float.
    The daemon's config loader (companion/yaml_strict.py) reads YAML the same way; sitl_stub
    does not import companion, so this is its own (tests/sitl/test_scenario.py compares)."""


def _no_duplicates(loader: _StrictLoader, node: yaml.MappingNode) -> dict[Any, Any]:
    seen: dict[Any, int] = {}  # key -> its line (0-based)
    for key_node, _ in node.value:
        if key_node.tag == "tag:yaml.org,2002:merge":  # ``<<: *base``: may be overridden
            continue
        key = loader.construct_object(key_node, deep=True)
        try:
            first = seen.get(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, f"a key must be a name or a number, got {key!r}", key_node.start_mark
            ) from None
        if first is not None:
            raise yaml.constructor.ConstructorError(
                None,
                None,
                f"duplicate key {key!r} (first given on line {first + 1})",
                key_node.start_mark,
            )
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=True)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _no_duplicates)
_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)
