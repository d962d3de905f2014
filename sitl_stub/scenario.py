"""Scenario YAML: one strict file per run (issue 5, "Targets and scenarios").

Every key, its unit, default and range is documented in ``sitl_stub/SCENARIOS.md``. Unknown keys
and bad values raise :class:`ScenarioError` naming the key path, the value and what is allowed.
Derived values (ENU start positions, a vehicle's r_min from its bank limit) are filled in here
so that the rest of the stub reads plain numbers.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np
import yaml

from sitl_stub.geo import Origin, enu_to_geodetic, geodetic_to_enu

G_M_S2 = 9.80665

ARDUPILOT_MODES = frozenset(
    {"MANUAL", "CIRCLE", "STABILIZE", "FBWA", "FBWB", "CRUISE", "AUTO", "RTL", "LOITER", "GUIDED"}
)
PX4_MODES = frozenset(
    {"MANUAL", "STABILIZED", "ALTCTL", "POSCTL", "MISSION", "HOLD", "RTL", "OFFBOARD"}
)
PROFILE_MODES: Mapping[str, frozenset[str]] = {"ardupilot": ARDUPILOT_MODES, "px4": PX4_MODES}
DEFAULT_MODE = {"ardupilot": "LOITER", "px4": "HOLD"}
# ArduPlane WP_LOITER_RAD and PX4 NAV_LOITER_RAD defaults.
DEFAULT_LOITER_RADIUS_M = {"ardupilot": 60.0, "px4": 80.0}
# ArduPilot SITL's default home (CMAC, Canberra).
DEFAULT_ORIGIN = Origin(lat_deg=-35.363262, lon_deg=149.165237, alt_m=584.0)
MOTION_KINDS = ("stationary", "straight", "turn", "waypoints", "stop_and_go", "random", "path3d")
# Defaults: 20 m/s at a 30 deg bank limit, r_min = V^2 / (g tan 30 deg) = 70.6 m.
_DEFAULT_R_MIN_M = 20.0**2 / (G_M_S2 * math.tan(math.radians(30.0)))
_DEFAULT_U_MAX = 20.0 / _DEFAULT_R_MIN_M
ENDPOINT_RE = re.compile(r"^(udpin|udpout|udp|tcpin|tcp):([A-Za-z0-9_.\-]+):(\d{1,5})$")

Profile = Literal["ardupilot", "px4"]
Model = Literal["hale", "male"]
MotionKind = Literal[
    "stationary", "straight", "turn", "waypoints", "stop_and_go", "random", "path3d"
]
TargetMessage = Literal["global_position_int", "follow_target"]


class ScenarioError(ValueError):
    """A scenario key is unknown or its value is bad; the message names the key path."""


class Window(NamedTuple):
    """A time window [start_s, end_s) in simulated seconds."""

    start_s: float
    end_s: float


class ModeChange(NamedTuple):
    """Scripted pilot mode change (a failsafe the companion must cope with)."""

    t_s: float
    sysid: int
    mode: str


class Reboot(NamedTuple):
    """Scripted autopilot reboot."""

    t_s: float
    sysid: int


@dataclass(frozen=True)
class VehicleSpec:
    """One simulated aircraft. Angles: heading from East counter-clockwise (paper's theta)."""

    sysid: int = 1
    profile: Profile = "ardupilot"
    model: Model = "hale"
    endpoint: str = "udpin:127.0.0.1:14550"
    start_lat_deg: float = DEFAULT_ORIGIN.lat_deg
    start_lon_deg: float = DEFAULT_ORIGIN.lon_deg
    start_alt_m: float = DEFAULT_ORIGIN.alt_m + 100.0
    heading_deg: float = 0.0
    airspeed_m_s: float = 20.0
    roll_limit_deg: float = 30.0
    r_min_m: float = _DEFAULT_R_MIN_M
    bank_lag_s: float = 0.0
    turn_efficiency: float = 1.0
    body_rate_limits_rad_s: tuple[float, float, float] = (_DEFAULT_U_MAX,) * 3
    mode: str = "LOITER"
    armed: bool = True
    guided_timeout_s: float = 3.0
    com_of_loss_t_s: float = 1.0
    wp_loiter_radius_m: float = 60.0
    # Derived: start position in ENU metres from the scenario origin.
    start_enu_m: tuple[float, float, float] = (0.0, 0.0, 100.0)

    def __post_init__(self) -> None:
        # Specs built in code (tests, tools) get the same guard rails as parsed ones.
        checks = {
            "airspeed_m_s": self.airspeed_m_s > 0.0,
            "r_min_m": self.r_min_m > 0.0,
            "roll_limit_deg": 0.0 < self.roll_limit_deg < 90.0,
            "bank_lag_s": self.bank_lag_s >= 0.0,
            "turn_efficiency": self.turn_efficiency > 0.0,
            "body_rate_limits_rad_s": len(self.body_rate_limits_rad_s) == 3
            and all(x > 0.0 for x in self.body_rate_limits_rad_s),
            "model": self.model in ("hale", "male"),
            "profile": self.profile in ("ardupilot", "px4"),
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"VehicleSpec.{name} is invalid: {getattr(self, name)!r}")
        for name in ("airspeed_m_s", "r_min_m", "bank_lag_s", "turn_efficiency", "heading_deg"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"VehicleSpec.{name} must be finite, got {getattr(self, name)!r}")

    @property
    def max_turn_rate_rad_s(self) -> float:
        """u_max = V / r_min (DESIGN.md, Scaling)."""
        return self.airspeed_m_s / self.r_min_m


@dataclass(frozen=True)
class MotionSpec:
    """Scripted target motion; which fields apply depends on ``kind`` (SCENARIOS.md)."""

    kind: MotionKind = "stationary"
    start_lat_deg: float = DEFAULT_ORIGIN.lat_deg
    start_lon_deg: float = DEFAULT_ORIGIN.lon_deg
    start_alt_m: float = DEFAULT_ORIGIN.alt_m
    heading_deg: float = 0.0
    speed_m_s: float = 5.0
    turn_rate_deg_s: float = 3.0
    waypoints_en_m: tuple[tuple[float, float], ...] = ()
    corner_radius_m: float = 10.0
    loop: bool = False
    go_s: float = 30.0
    stop_s: float = 10.0
    accel_m_s2: float = 1.0
    speed_std_m_s: float = 1.0
    speed_tau_s: float = 20.0
    heading_std_deg: float = 30.0
    heading_tau_s: float = 30.0
    climb_amplitude_m: float = 20.0
    climb_period_s: float = 120.0
    climb_rate_m_s: float = 0.0
    # Derived: start position in ENU metres from the scenario origin.
    start_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class TargetSpec:
    """Ground target: its own MAVLink system sending its position (D2 encodes ``message``)."""

    sysid: int = 2
    compid: int = 1
    message: TargetMessage = "global_position_int"
    rate_hz: float = 5.0
    pos_noise_std_m: float = 1.5
    vel_noise_std_m_s: float = 0.2
    latency_s: float = 0.1
    dropout_prob: float = 0.0
    motion: MotionSpec = field(default_factory=MotionSpec)


@dataclass(frozen=True)
class WindSpec:
    """Steady wind (ENU, m/s, the velocity of the air) plus horizontal OU gusts."""

    east_m_s: float = 0.0
    north_m_s: float = 0.0
    gust_std_m_s: float = 0.0
    gust_tau_s: float = 10.0


@dataclass(frozen=True)
class FaultSpec:
    """Fault schedule; link faults are applied by D2's faults.py, target dropouts by the feed."""

    link_drops: tuple[Window, ...] = ()
    target_dropouts: tuple[Window, ...] = ()
    duplicate_prob: float = 0.0
    reorder_prob: float = 0.0
    mode_changes: tuple[ModeChange, ...] = ()
    reboots: tuple[Reboot, ...] = ()


@dataclass(frozen=True)
class Scenario:
    """A whole run: vehicles, optional target, wind, faults, duration and seed."""

    name: str
    duration_s: float
    seed: int
    origin_lat_deg: float
    origin_lon_deg: float
    origin_alt_m: float
    vehicles: tuple[VehicleSpec, ...]
    target: TargetSpec | None = None
    wind: WindSpec = field(default_factory=WindSpec)
    faults: FaultSpec = field(default_factory=FaultSpec)
    physics_rate_hz: float = 50.0
    description: str = ""

    @property
    def origin(self) -> Origin:
        return Origin(self.origin_lat_deg, self.origin_lon_deg, self.origin_alt_m)

    def vehicle(self, sysid: int) -> VehicleSpec:
        for spec in self.vehicles:
            if spec.sysid == sysid:
                return spec
        raise KeyError(f"no vehicle with sysid {sysid!r}")


# Fixed component ids: a component's stream never depends on which others exist.
COMPONENT_IDS: Mapping[str, int] = {
    "wind": 0,
    "target_motion": 1,
    "target_feed": 2,
    "faults": 3,
    "vehicle": 4,
    "autopilot": 5,
    "link": 6,
}


def component_rng(seed: int, component: str, index: int = 0) -> np.random.Generator:
    """The Generator of one component: ``SeedSequence(seed).spawn(..)[id].spawn(..)[index]``.

    ``index`` separates instances (e.g. a vehicle's sysid). Adding a component or a vehicle does
    not change another's stream.
    """
    if component not in COMPONENT_IDS:
        raise ValueError(f"component must be one of {sorted(COMPONENT_IDS)}, got {component!r}")
    if index < 0:
        raise ValueError(f"index must be >= 0, got {index!r}")
    seq = np.random.SeedSequence(entropy=seed, spawn_key=(COMPONENT_IDS[component], index))
    return np.random.Generator(np.random.PCG64(seq))


# --------------------------------------------------------------------------- parsing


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


def _vehicle(data: Any, path: str, source: str, origin: Origin, index: int) -> VehicleSpec:
    r = _Reader(data, path, source)
    sysid = r.integer("sysid", index + 1, 1, 255)
    profile: Profile = r.string("profile", choices=("ardupilot", "px4"))  # type: ignore[assignment]
    model: Model = r.string("model", "hale", ("hale", "male"))  # type: ignore[assignment]
    endpoint = r.string("endpoint", "udpin:127.0.0.1:14550")
    m = ENDPOINT_RE.match(endpoint)
    if m is None or int(m.group(3)) > 65535:
        raise r.fail("endpoint", endpoint, "SCHEME:HOST:PORT, SCHEME udpin|udpout|udp|tcpin|tcp")
    lat, lon, alt, enu = _start(r, origin, origin.alt_m + 100.0)
    heading_deg = r.number("heading_deg", 0.0, -360.0, 360.0)
    airspeed = r.number("airspeed_m_s", 20.0, 5.0, 100.0)
    roll_limit = r.number("roll_limit_deg", 30.0, 5.0, 80.0)
    if model == "hale":
        bank_lag = r.number("bank_lag_s", 0.0, 0.0, 10.0)
        eff = r.number("turn_efficiency", 1.0, 0.1, 1.0)
        r.refuse("body_rate_limits_rad_s", "model male only")
    else:
        r.refuse("bank_lag_s", "model hale only")
        r.refuse("turn_efficiency", "model hale only")
        bank_lag, eff = 0.0, 1.0
    # The tightest turn the bank limit allows: r = V^2 / (eff g tan(phi_max)).
    r_bank = airspeed**2 / (eff * G_M_S2 * math.tan(math.radians(roll_limit)))
    r_min = r.number("r_min_m", r_bank, 1.0, 100000.0)
    if r_min < r_bank * (1.0 - 1e-9):
        raise r.fail(
            "r_min_m",
            r.data["r_min_m"],
            f">= {r_bank:.2f} m, the tightest turn roll_limit_deg = {roll_limit:g} allows at "
            f"airspeed {airspeed:g} m/s and turn_efficiency {eff:g}"
            " (raise roll_limit_deg or omit r_min_m to derive it)",
        )
    u_max = airspeed / r_min
    limits: tuple[float, float, float] = (u_max, u_max, u_max)
    if model == "male" and r.has("body_rate_limits_rad_s"):
        raw = r.raw("body_rate_limits_rad_s")
        allowed = "a list of 3 numbers in (0, 10] (roll, pitch, yaw rate, FLU)"
        if not isinstance(raw, list) or len(raw) != 3:
            raise r.fail("body_rate_limits_rad_s", raw, allowed)
        vals = [
            _check_number(
                x, 0.0, 10.0, True, False, lambda a, x=raw: r.fail("body_rate_limits_rad_s", x, a)
            )
            for x in raw
        ]
        limits = (vals[0], vals[1], vals[2])
    else:
        r.raw("body_rate_limits_rad_s", None)
    mode = r.string("mode", DEFAULT_MODE[profile], tuple(PROFILE_MODES[profile]))
    armed = r.boolean("armed", True)
    if profile == "ardupilot":
        guided_timeout = r.number("guided_timeout_s", 3.0, 0.1, 60.0)
        r.refuse("com_of_loss_t_s", "profile px4 only")
        com_of_loss = 1.0
    else:
        com_of_loss = r.number("com_of_loss_t_s", 1.0, 0.0, 60.0)
        r.refuse("guided_timeout_s", "profile ardupilot only")
        guided_timeout = 3.0
    loiter = r.number("wp_loiter_radius_m", DEFAULT_LOITER_RADIUS_M[profile], 1.0, 32767.0)
    r.finish()
    return VehicleSpec(
        sysid=sysid,
        profile=profile,
        model=model,
        endpoint=endpoint,
        start_lat_deg=lat,
        start_lon_deg=lon,
        start_alt_m=alt,
        heading_deg=heading_deg,
        airspeed_m_s=airspeed,
        roll_limit_deg=roll_limit,
        r_min_m=r_min,
        bank_lag_s=bank_lag,
        turn_efficiency=eff,
        body_rate_limits_rad_s=limits,
        mode=mode,
        armed=armed,
        guided_timeout_s=guided_timeout,
        com_of_loss_t_s=com_of_loss,
        wp_loiter_radius_m=loiter,
        start_enu_m=enu,
    )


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


def _target(data: Any, source: str, origin: Origin, vehicle_ids: set[int]) -> TargetSpec:
    r = _Reader(data, "target", source)
    sysid = r.integer("sysid", 2, 1, 255)
    if sysid in vehicle_ids:
        raise r.fail("sysid", sysid, f"a system id not used by a vehicle ({sorted(vehicle_ids)})")
    spec = TargetSpec(
        sysid=sysid,
        compid=r.integer("compid", 1, 0, 255),
        message=r.string(  # type: ignore[arg-type]
            "message", "global_position_int", ("global_position_int", "follow_target")
        ),
        rate_hz=r.number("rate_hz", 5.0, 0.0, 50.0, lo_open=True),
        pos_noise_std_m=r.number("pos_noise_std_m", 1.5, 0.0, 100.0),
        vel_noise_std_m_s=r.number("vel_noise_std_m_s", 0.2, 0.0, 20.0),
        latency_s=r.number("latency_s", 0.1, 0.0, 10.0),
        dropout_prob=r.number("dropout_prob", 0.0, 0.0, 1.0, hi_open=True),
        motion=_motion(r.raw("motion", {"kind": "stationary"}), "target.motion", source, origin),
    )
    r.finish()
    return spec


def _wind(data: Any, source: str) -> WindSpec:
    r = _Reader(data, "wind", source)
    spec = WindSpec(
        east_m_s=r.number("east_m_s", 0.0, -50.0, 50.0),
        north_m_s=r.number("north_m_s", 0.0, -50.0, 50.0),
        gust_std_m_s=r.number("gust_std_m_s", 0.0, 0.0, 20.0),
        gust_tau_s=r.number("gust_tau_s", 10.0, 0.0, 3600.0, lo_open=True),
    )
    r.finish()
    return spec


def _faults(
    data: Any, source: str, duration_s: float, vehicles: Mapping[int, VehicleSpec]
) -> FaultSpec:
    r = _Reader(data, "faults", source)
    mode_changes = []
    for i, item in enumerate(_list(r, "mode_changes")):
        m = _Reader(item, f"faults.mode_changes[{i}]", source)
        t_s = m.number("t_s", lo=0.0, hi=duration_s)
        sysid = m.integer("sysid", 1, 1, 255)
        if sysid not in vehicles:
            raise m.fail("sysid", sysid, f"a vehicle's sysid ({sorted(vehicles)})")
        profile = vehicles[sysid].profile
        mode = m.string("mode", choices=tuple(PROFILE_MODES[profile]))
        m.finish()
        mode_changes.append(ModeChange(t_s, sysid, mode))
    reboots = []
    for i, item in enumerate(_list(r, "reboots")):
        m = _Reader(item, f"faults.reboots[{i}]", source)
        t_s = m.number("t_s", lo=0.0, hi=duration_s)
        sysid = m.integer("sysid", 1, 1, 255)
        if sysid not in vehicles:
            raise m.fail("sysid", sysid, f"a vehicle's sysid ({sorted(vehicles)})")
        m.finish()
        reboots.append(Reboot(t_s, sysid))
    spec = FaultSpec(
        link_drops=_window_list(r, "link_drops", duration_s),
        target_dropouts=_window_list(r, "target_dropouts", duration_s),
        duplicate_prob=r.number("duplicate_prob", 0.0, 0.0, 1.0, hi_open=True),
        reorder_prob=r.number("reorder_prob", 0.0, 0.0, 1.0, hi_open=True),
        mode_changes=tuple(sorted(mode_changes)),
        reboots=tuple(sorted(reboots)),
    )
    r.finish()
    return spec


def parse_scenario(data: Mapping[str, Any], source: str = "<dict>") -> Scenario:
    """Validate a scenario mapping (as loaded from YAML) into a frozen :class:`Scenario`."""
    r = _Reader(data, "", source)
    name = r.string("name", Path(source).stem if source != "<dict>" else "scenario")
    description = r.string("description", "")
    duration_s = r.number("duration_s", 300.0, 0.0, 86400.0, lo_open=True)
    seed = r.integer("seed", 0, 0, 2**63 - 1)
    physics_rate_hz = r.number("physics_rate_hz", 50.0, 1.0, 1000.0)
    origin = Origin(
        r.number("origin_lat_deg", DEFAULT_ORIGIN.lat_deg, -90.0, 90.0, True, True),
        r.number("origin_lon_deg", DEFAULT_ORIGIN.lon_deg, -180.0, 180.0),
        r.number("origin_alt_m", DEFAULT_ORIGIN.alt_m, -500.0, 10000.0),
    )
    raw_vehicles = r.raw("vehicles")
    if not isinstance(raw_vehicles, list) or not raw_vehicles:
        raise r.fail("vehicles", raw_vehicles, "a non-empty list of vehicle mappings")
    vehicles = tuple(
        _vehicle(v, f"vehicles[{i}]", source, origin, i) for i, v in enumerate(raw_vehicles)
    )
    by_id: dict[int, VehicleSpec] = {}
    endpoints: dict[str, int] = {}
    for i, v in enumerate(vehicles):
        if v.sysid in by_id:
            raise ScenarioError(f"{source}: vehicles[{i}].sysid = {v.sysid!r}: already used")
        by_id[v.sysid] = v
        if not v.endpoint.endswith(":0") and v.endpoint in endpoints:
            raise ScenarioError(
                f"{source}: vehicles[{i}].endpoint = {v.endpoint!r}: already used by"
                f" vehicles[{endpoints[v.endpoint]}]"
            )
        endpoints[v.endpoint] = i
    target = None
    if r.has("target"):
        target = _target(r.raw("target"), source, origin, set(by_id))
    else:
        r.raw("target", None)
    wind = _wind(r.raw("wind", {}), source)
    steady = math.hypot(wind.east_m_s, wind.north_m_s)
    for i, v in enumerate(vehicles):
        if steady >= v.airspeed_m_s:
            raise ScenarioError(
                f"{source}: wind.east_m_s/wind.north_m_s = ({wind.east_m_s!r},"
                f" {wind.north_m_s!r}): allowed a steady wind speed below"
                f" vehicles[{i}].airspeed_m_s = {v.airspeed_m_s:g}"
            )
    faults = _faults(r.raw("faults", {}), source, duration_s, by_id)
    r.finish()
    return Scenario(
        name=name,
        description=description,
        duration_s=duration_s,
        seed=seed,
        physics_rate_hz=physics_rate_hz,
        origin_lat_deg=origin.lat_deg,
        origin_lon_deg=origin.lon_deg,
        origin_alt_m=origin.alt_m,
        vehicles=vehicles,
        target=target,
        wind=wind,
        faults=faults,
    )


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that refuses a key given twice in one mapping (PyYAML keeps the last)."""


def _no_duplicates(loader: _StrictLoader, node: yaml.MappingNode) -> dict[Any, Any]:
    seen: set[Any] = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark
            )
        seen.add(key)
    return loader.construct_mapping(node)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _no_duplicates)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate one scenario YAML file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot read scenario: {exc}") from exc
    try:
        data = yaml.load(text, Loader=_StrictLoader)  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{p}: not valid YAML: {exc}") from exc
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{p}: expected a mapping at the top level, got {data!r}")
    return parse_scenario(data, str(p))
