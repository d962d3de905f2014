"""Scenario value objects: the frozen dataclasses a parsed scenario YAML becomes (issue 5).

Every field, its unit, default and range is documented in ``sitl_stub/SCENARIOS.md``; the
validating parser is :mod:`sitl_stub.scenario` (which re-exports every name defined here).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np

from sitl_stub.geo import Origin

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


class Teleport(NamedTuple):
    """The target jumps by (east_m, north_m) at ``t_s`` and stays there (a towed or swapped
    tracker, a relabelled track): its truth and its reports move together."""

    t_s: float
    east_m: float
    north_m: float


# What goes wrong with one aircraft in [start_s, end_s) (SCENARIOS.md "faults.vehicle_faults").
VEHICLE_FAULT_KINDS = (
    "roll_reversed",  # hale: the bank flown is minus the bank demanded (a crossed aileron)
    "roll_stuck",  # hale: the bank stays at `value` deg, or where it was at start_s (jammed)
    "thrust_loss",  # hale: full throttle gives `value` of its power (0: engine out)
    "turn_efficiency",  # hale: the airframe turns at `value` g tan(bank) / V
    "ignore_setpoints",  # the autopilot drops every companion setpoint, silently
    # px4, hale: the attitude setpoint is NaN (PX4 v1.16's OFFBOARD entry lock-up): the bank
    # stays where it was, ATTITUDE_TARGET's q is NaN
    "attitude_setpoint_nan",
    "telemetry_stop",  # the autopilot sends only HEARTBEAT
)
HALE_ONLY_FAULTS = frozenset(
    {"roll_reversed", "roll_stuck", "thrust_loss", "turn_efficiency", "attitude_setpoint_nan"}
)


class VehicleFault(NamedTuple):
    """A scripted airframe or autopilot fault of vehicle ``sysid`` in [start_s, end_s)."""

    kind: str
    sysid: int
    start_s: float
    end_s: float
    value: float = 0.0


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
    bank_delay_s: float = 0.0  # a dead time before the lag (the roll loop, the EKF, the stream)
    bank_rate_max_deg_s: float = 0.0  # the lag's roll-rate limit (ArduPlane RLL2SRV_RMAX); 0: none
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
            "bank_delay_s": self.bank_delay_s >= 0.0,
            "bank_rate_max_deg_s": self.bank_rate_max_deg_s >= 0.0,
            "turn_efficiency": self.turn_efficiency > 0.0,
            "body_rate_limits_rad_s": len(self.body_rate_limits_rad_s) == 3
            and all(x > 0.0 for x in self.body_rate_limits_rad_s),
            "model": self.model in ("hale", "male"),
            "profile": self.profile in ("ardupilot", "px4"),
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"VehicleSpec.{name} is invalid: {getattr(self, name)!r}")
        for name in ("airspeed_m_s", "r_min_m", "bank_lag_s", "bank_delay_s",
                     "bank_rate_max_deg_s", "turn_efficiency", "heading_deg"):  # fmt: skip
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"VehicleSpec.{name} must be finite, got {getattr(self, name)!r}")

    @property
    def max_turn_rate_rad_s(self) -> float:
        """u_max = V / r_min (docs/design.md, Scaling)."""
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
    vehicle_faults: tuple[VehicleFault, ...] = ()
    target_teleports: tuple[Teleport, ...] = ()
    # Windows in which every state message (vehicle and target) is followed by a poisoned copy:
    # lat = lon = 0, NaN / inf floats (faults.poisoned).
    bad_fields: tuple[Window, ...] = ()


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
