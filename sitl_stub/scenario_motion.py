"""Target motion keys of the scenario YAML (``target.motion``): which keys each kind takes.

Part of :mod:`sitl_stub.scenario`'s strict parser; every key is in ``sitl_stub/SCENARIOS.md``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from sitl_stub.geo import Origin, enu_to_geodetic
from sitl_stub.scenario_schema import _check_number, _Reader, _start
from sitl_stub.scenario_specs import MOTION_KINDS, MotionKind, MotionSpec

# Keys each motion kind takes besides ``kind`` (anything else is refused).
_MOTION_KEYS: Mapping[str, frozenset[str]] = {
    "stationary": frozenset({"start", "heading_deg"}),
    "straight": frozenset({"start", "heading_deg", "speed_m_s"}),
    "turn": frozenset({"start", "heading_deg", "speed_m_s", "turn_rate_deg_s"}),
    "waypoints": frozenset({"road", "speed_m_s"}),
    "stop_and_go": frozenset(
        {"start", "heading_deg", "road", "speed_m_s", "go_s", "stop_s", "accel_m_s2"}
    ),
    "random": frozenset(
        {
            "start",
            "heading_deg",
            "speed_m_s",
            "speed_std_m_s",
            "speed_tau_s",
            "heading_std_deg",
            "heading_tau_s",
        }
    ),
    "path3d": frozenset(
        {
            "start",
            "heading_deg",
            "speed_m_s",
            "turn_rate_deg_s",
            "climb_amplitude_m",
            "climb_period_s",
            "climb_rate_m_s",
        }
    ),
}
_KEY_GROUPS: Mapping[str, tuple[str, ...]] = {
    "start": ("start_lat_deg", "start_lon_deg", "start_alt_m"),
    "road": ("waypoints_en_m", "corner_radius_m", "loop"),
}


def _waypoints(r: _Reader) -> tuple[tuple[float, float], ...]:
    raw = r.raw("waypoints_en_m")
    allowed = "a list of >= 2 [east_m, north_m] pairs, |coordinate| <= 1e5, consecutive distinct"
    if not isinstance(raw, list) or len(raw) < 2:
        raise r.fail("waypoints_en_m", raw, allowed)
    points: list[tuple[float, float]] = []
    for i, p in enumerate(raw):
        key = f"waypoints_en_m[{i}]"
        if not isinstance(p, list) or len(p) != 2:
            raise r.fail(key, p, allowed)
        e, n = (
            _check_number(x, -1e5, 1e5, False, False, lambda a, k=key, p=p: r.fail(k, p, a))
            for x in p
        )
        if points and math.hypot(e - points[-1][0], n - points[-1][1]) < 1e-3:
            raise r.fail(key, p, allowed)
        points.append((e, n))
    return tuple(points)


def _motion(data: Any, path: str, source: str, origin: Origin) -> MotionSpec:
    r = _Reader(data, path, source)
    kind: MotionKind = r.string("kind", choices=MOTION_KINDS)  # type: ignore[assignment]
    allowed = _MOTION_KEYS[kind]
    for group, keys in _KEY_GROUPS.items():
        if group not in allowed:
            for k in keys:
                r.refuse(k, f"not used by kind {kind}")
    for k in (
        "heading_deg",
        "speed_m_s",
        "turn_rate_deg_s",
        "go_s",
        "stop_s",
        "accel_m_s2",
        "speed_std_m_s",
        "speed_tau_s",
        "heading_std_deg",
        "heading_tau_s",
        "climb_amplitude_m",
        "climb_period_s",
        "climb_rate_m_s",
    ):
        if k not in allowed:
            r.refuse(k, f"not used by kind {kind}")
    values: dict[str, Any] = {"kind": kind}
    has_road = "road" in allowed and r.has("waypoints_en_m")
    if kind == "stop_and_go" and has_road:
        for k in (*_KEY_GROUPS["start"], "heading_deg"):
            r.refuse(k, "a stop_and_go road given by waypoints_en_m starts at its first point")
    if has_road or kind == "waypoints":
        points = _waypoints(r)
        values["waypoints_en_m"] = points
        values["corner_radius_m"] = r.number("corner_radius_m", 10.0, 0.0, 1000.0)
        values["loop"] = r.boolean("loop", False)
        # The road's own geometry decides where it starts (a looped road starts mid-leg).
        from sitl_stub.targets import Road

        try:
            road = Road(points, values["corner_radius_m"], values["loop"])
        except ValueError as exc:
            raise r.fail("waypoints_en_m", list(points), f"a drivable road: {exc}") from exc
        e0, n0, h0 = road.at(0.0)
        values["start_enu_m"] = (e0, n0, 0.0)
        values["heading_deg"] = math.degrees(h0)
        lat, lon, alt = _enu_start_geodetic((e0, n0), origin)
        values.update(start_lat_deg=lat, start_lon_deg=lon, start_alt_m=alt)
    elif "start" in allowed:
        if kind == "stop_and_go":
            r.refuse("corner_radius_m", "only with waypoints_en_m")
            r.refuse("loop", "only with waypoints_en_m")
        lat, lon, alt, enu = _start(r, origin, origin.alt_m)
        values.update(start_lat_deg=lat, start_lon_deg=lon, start_alt_m=alt, start_enu_m=enu)
        values["heading_deg"] = r.number("heading_deg", 0.0, -360.0, 360.0)
    if "speed_m_s" in allowed:
        values["speed_m_s"] = r.number("speed_m_s", 5.0, 0.0, 60.0)
    if kind == "turn" or kind == "path3d":
        rate = r.number("turn_rate_deg_s", 3.0 if kind == "turn" else 0.0, -90.0, 90.0)
        if kind == "turn" and rate == 0.0:
            raise r.fail("turn_rate_deg_s", rate, "a non-zero number in [-90, 90]")
        values["turn_rate_deg_s"] = rate
    if kind == "stop_and_go":
        values["go_s"] = r.number("go_s", 30.0, 0.0, 3600.0, lo_open=True)
        values["stop_s"] = r.number("stop_s", 10.0, 0.0, 3600.0)
        values["accel_m_s2"] = r.number("accel_m_s2", 1.0, 0.0, 20.0, lo_open=True)
    if kind == "random":
        values["speed_std_m_s"] = r.number("speed_std_m_s", 1.0, 0.0, 20.0)
        values["speed_tau_s"] = r.number("speed_tau_s", 20.0, 0.0, 3600.0, lo_open=True)
        values["heading_std_deg"] = r.number("heading_std_deg", 30.0, 0.0, 180.0)
        values["heading_tau_s"] = r.number("heading_tau_s", 30.0, 0.0, 3600.0, lo_open=True)
    if kind == "path3d":
        values["climb_amplitude_m"] = r.number("climb_amplitude_m", 20.0, 0.0, 1000.0)
        values["climb_period_s"] = r.number("climb_period_s", 120.0, 0.0, 36000.0, lo_open=True)
        values["climb_rate_m_s"] = r.number("climb_rate_m_s", 0.0, -20.0, 20.0)
    r.finish()
    return MotionSpec(**values)


def _enu_start_geodetic(point: tuple[float, float], origin: Origin) -> tuple[float, float, float]:
    return enu_to_geodetic(point[0], point[1], 0.0, origin)
