"""The one configuration schema: frozen dataclasses, strict loading (issue 6 "Configuration").

Every key is declared once, as a dataclass field whose metadata holds its unit, minimum,
maximum, allowed choices and a one-line description. That metadata drives validation
(:func:`parse_config`) and the reference table (:func:`reference_markdown`, docs/config.md).
Unknown keys and out-of-range values raise :class:`ConfigError` naming the key path, the
value and the allowed range.
"""

from __future__ import annotations

import dataclasses
import math
import types
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin, get_type_hints

import yaml

from companion import connection_strings, yaml_strict

Profile = Literal["ardupilot", "px4"]
Model = Literal["hale", "male"]
TargetSource = Literal["global_position_int", "follow_target"]
TargetModel = Literal["ekf", "imm", "cv"]
Law = Literal["time-optimal", "smooth", "lyapunov2d", "lyapunov3d"]
# Laws whose t* is the §3 plan's minimum time, held on C by the circle hold (smooth: the same
# synthesis with a boundary layer, which reaches C within T / (1 - delta/4)).
SYNTHESIS_LAWS = ("time-optimal", "smooth")
Direction = Literal["ccw", "cw"]
Vertical = Literal["damped", "paper"]
# The smooth law flies R >= this many r_min (its minimum time jumps near r_min: smoothed_synthesis).
SMOOTH_MIN_RADIUS_FRACTION = 1.1
Style = Literal["rates", "waypoints", "path", "autopilot-loiter"]
WaypointMessage = Literal["do_reposition", "mission_item_int"]
LogLevel = Literal["DEBUG", "INFO", "WARNING", "ERROR"]
RadiusChoice = Literal["min", "auto"]

GRAVITY_M_S2 = 9.80665
# ArduPlane's default WP_LOITER_RAD: a guided point closer than this is circled, not flown to.
ARDUPLANE_WP_LOITER_RAD_M = 60.0
# Waypoint-style carrots must lie well beyond that circle (docs/design.md "How the autopilots ...").
ARDUPLANE_MIN_CARROT_M = 2.0 * ARDUPLANE_WP_LOITER_RAD_M
# ArduPlane's fastest stream at its default SCHED_LOOP_RATE (50 Hz): 0.8 x the loop rate
# (GCS_MAVLINK::cap_message_interval).
ARDUPLANE_MAX_STREAM_HZ = 40.0


class ConfigError(ValueError):
    """A refused configuration: the message names the key path, the value and the allowed range."""


def _meta(
    doc: str,
    *,
    unit: str = "",
    lo: float | None = None,
    hi: float | None = None,
) -> dict[str, Any]:
    """A schema entry's metadata: what validation and docs/config.md read."""
    return {"doc": doc, "unit": unit, "lo": lo, "hi": hi}


@dataclass(frozen=True)
class LinkConfig:
    """The MAVLink connection to the autopilot (docs/design.md "Identity on the link")."""

    autopilot: str = field(
        default="udpin:127.0.0.1:14550",
        metadata=_meta(
            "pymavlink connection string: udpin:/udpout:/tcp:HOST:PORT or serial DEVICE,BAUD"
        ),
    )
    autopilot_sysid: int | None = field(
        default=None,
        metadata=_meta(
            "autopilot system id to pin; null = latch when exactly one autopilot is heard",
            lo=1,
            hi=255,
        ),
    )
    autopilot_compid: int = field(
        default=1,
        metadata=_meta(
            "autopilot component id to pin, with link.autopilot_sysid (latched: the heard one)",
            lo=1,
            hi=255,
        ),
    )
    source_compid: int = field(
        default=191,
        metadata=_meta("our component id (191 = MAV_COMP_ID_ONBOARD_COMPUTER)", lo=1, hi=255),
    )
    heartbeat_timeout_s: float = field(
        default=3.0,
        metadata=_meta(
            "autopilot heartbeat silence after which the link counts as lost",
            unit="s",
            lo=0.5,
            hi=60.0,
        ),
    )
    time_rate_max: float = field(
        default=20.0,
        metadata=_meta(
            "highest rate of vehicle time over real time believed from the autopilot's stamps: "
            "no stamp sequence moves the daemon's time faster (docs/design.md, Time). A real "
            "aircraft: 1.5; a simulator at speed-up N: 2 N or more (below N the daemon's time "
            "lags the simulator's)",
            unit="x",
            lo=1.0,
            hi=1000.0,
        ),
    )
    signing_key_file: str | None = field(
        default=None,
        metadata=_meta(
            "MAVLink 2 signing key file (32 raw bytes or 64 hex characters); "
            "credential:NAME = $CREDENTIALS_DIRECTORY/NAME (systemd LoadCredential=); null = no "
            "signing. Signed: every frame sent; only verified frames (and RADIO_STATUS, RADIO) are "
            "read, from the autopilot link and the target link"
        ),
    )
    signing_link_id: int | None = field(
        default=None,
        metadata=_meta(
            "signing link id of the autopilot link (the target link uses the next one); "
            "null = 1 (0 is refused: pymavlink replaces a 0 by the first peer's)",
            lo=1,
            hi=254,
        ),
    )
    signing_state_file: str | None = field(
        default=None,
        metadata=_meta(
            "file keeping the signing timestamp across restarts (saved every 30 s and at exit, "
            "atomically); null = $STATE_DIRECTORY/mavlink-signing-timestamp (systemd "
            "StateDirectory=companion: /var/lib/companion)"
        ),
    )
    signing_unsigned_target_link: bool = field(
        default=False,
        metadata=_meta(
            "leave the separate target link (target.link) unsigned, for a target source that "
            "cannot sign: its frames are then believed unverified"
        ),
    )


@dataclass(frozen=True)
class VehicleConfig:
    """The airframe: speed, turning limits, autopilot profile (docs/design.md "Scaling")."""

    profile: Profile = field(
        default="ardupilot", metadata=_meta("autopilot firmware: ardupilot (Plane) or px4")
    )
    model: Model = field(
        default="hale",
        metadata=_meta("hale: planar Dubins model (§2.1); male: 3D model on SO(3) (§2.2)"),
    )
    airspeed_m_s: float = field(
        default=20.0,
        metadata=_meta(
            "cruise TRUE airspeed V (in still air the ground speed; ArduPlane's AIRSPEED_CRUISE "
            "and VFR_HUD are equivalent airspeeds, lower by EAS2TAS)",
            unit="m/s",
            lo=3.0,
            hi=100.0,
        ),
    )
    r_min_m: float = field(
        default=60.0,
        metadata=_meta(
            "minimum turning radius r_min at V (u_max = V / r_min)", unit="m", lo=5.0, hi=5000.0
        ),
    )
    roll_limit_deg: float = field(
        default=45.0,
        metadata=_meta(
            "bank limit; r_min must be flyable within it: V^2 / (eta g tan limit) <= r_min",
            unit="deg",
            lo=5.0,
            hi=80.0,
        ),
    )
    turn_efficiency: float = field(
        default=1.0,
        metadata=_meta(
            "eta: the airframe turns at eta g tan(bank) / V (ArduPlane SITL plane: 0.75); "
            "ardupilot rates send bank atan(V w / (eta g))",
            lo=0.3,
            hi=1.0,
        ),
    )
    turn_lag_s: float = field(
        default=0.5,
        metadata=_meta(
            "how long the airframe's turn rate lags a commanded step (its roll response; 0.5 "
            "was measured on ArduPlane SITL's plane, RLL2SRV_TCONST 0.25 plus its loop's "
            "delays; the firmware's TCONST default is 0.5, so a stock airframe may lag more: "
            "measure yours; 0 only for a roll that follows at once): the time-optimal and "
            "smooth laws' decisions and the R = r_min slide law's straight pieces come this "
            "much early, and the time-optimal plan's corrections shorter than twice it are "
            "spread over twice it (rates style)",
            unit="s",
            lo=0.0,
            hi=3.0,
        ),
    )
    roll_rate_max_rad_s: float = field(
        default=0.2,
        metadata=_meta("male: roll-rate bound u1_max of eq. 2.5", unit="rad/s", lo=0.01, hi=5.0),
    )
    pitch_rate_max_rad_s: float = field(
        default=0.2,
        metadata=_meta("male: pitch-rate bound u2_max of eq. 2.5", unit="rad/s", lo=0.01, hi=5.0),
    )

    @property
    def turn_rate_max_rad_s(self) -> float:
        """u_max = V / r_min (docs/design.md "Scaling")."""
        return self.airspeed_m_s / self.r_min_m

    @property
    def rate_limits_rad_s(self) -> tuple[float, float, float]:
        """(u1_max, u2_max, u3_max) of eq. 2.5; the yaw-rate bound is V / r_min."""
        return (self.roll_rate_max_rad_s, self.pitch_rate_max_rad_s, self.turn_rate_max_rad_s)


@dataclass(frozen=True)
class TargetConfig:
    """Where the target comes from and how long it is believed (issue 6 "Target input")."""

    source: TargetSource = field(
        default="global_position_int",
        metadata=_meta("message carrying the target: global_position_int or follow_target"),
    )
    sysid: int = field(
        default=2,
        metadata=_meta("target's system id (only this id may move the target)", lo=1, hi=255),
    )
    compid: int | None = field(
        default=None, metadata=_meta("target's component id; null = any", lo=0, hi=255)
    )
    link: str | None = field(
        default=None,
        metadata=_meta(
            "separate pymavlink connection string for the target; null = the autopilot link"
        ),
    )
    lost_after_s: float = field(
        default=2.0,
        metadata=_meta("no target report for this long: PREDICTING", unit="s", lo=0.1, hi=60.0),
    )
    pos_std_m: float = field(
        default=3.0,
        metadata=_meta(
            "standard deviation of one target position report", unit="m", lo=0.01, hi=1000.0
        ),
    )
    model: TargetModel = field(
        default="imm",
        metadata=_meta(
            "target predictor: ekf (eq. 4.1's Dubins EKF), imm (a bank of motion models whose "
            "forecasts are mixed by their record at each horizon), cv (constant velocity)"
        ),
    )
    max_predict_std_m: float = field(
        default=30.0,
        metadata=_meta(
            "while PREDICTING, orbit the prediction until its position std exceeds this: HOLDING",
            unit="m",
            lo=0.1,
            hi=10000.0,
        ),
    )


@dataclass(frozen=True)
class GuidanceConfig:
    """The law, the circle and the §4.2 tracking-loop parameters."""

    law: Law = field(
        default="time-optimal",
        metadata=_meta(
            "time-optimal (§3), smooth (§3 with a boundary layer), lyapunov2d (eq. 2.4), "
            "lyapunov3d (§2.2)"
        ),
    )
    radius: RadiusChoice | float = field(
        default="min",
        metadata=_meta(
            "orbit radius: min = r_min; auto = r_min (1 + v/V)^2 / (1 - a r_min / V^2) + margin "
            "(a: radius_target_accel_m_s2); or metres >= r_min",
            unit="m",
        ),
    )
    radius_margin_m: float = field(
        default=5.0,
        metadata=_meta("auto: added to the smallest flyable radius", unit="m", lo=0.0, hi=1000.0),
    )
    radius_target_accel_m_s2: float = field(
        default=0.0,
        metadata=_meta(
            "auto: the target's largest acceleration across its track (a road corner: v^2 / its "
            "radius) the circle leaves turn for; 0: a corner may need more turn than the "
            "airframe has",
            unit="m/s^2",
            lo=0.0,
            hi=50.0,
        ),
    )
    radius_hysteresis_m: float = field(
        default=5.0,
        metadata=_meta(
            "auto: the radius only moves when the wanted value differs by more than this",
            unit="m",
            lo=0.0,
            hi=1000.0,
        ),
    )
    radius_smoothing_s: float = field(
        default=10.0,
        metadata=_meta(
            "auto: time constant of the low-pass on the estimated speeds",
            unit="s",
            lo=0.0,
            hi=600.0,
        ),
    )
    direction: Direction = field(
        default="ccw", metadata=_meta("orbit direction seen from above (ccw is the paper's C)")
    )
    a_rad_s: float = field(
        default=0.1,
        metadata=_meta(
            "lyapunov laws: gain a of eq. 2.4 / a3 of eq. 2.11 (paper: 0.1 at unit speed)",
            unit="rad/s",
            lo=1e-4,
            hi=10.0,
        ),
    )
    eps_m: float = field(
        default=10.0,
        metadata=_meta(
            "lyapunov laws: band width eps of eq. 2.4 / 2.11; also the t* band",
            unit="m",
            lo=0.01,
            hi=1000.0,
        ),
    )
    boundary_layer: float = field(
        default=0.5,
        metadata=_meta(
            "smooth (and damped lyapunov3d's turn): width delta of the layer on dT/dtheta "
            "(units of r_min/V per rad); capture within T / (1 - delta/4)",
            lo=0.05,
            hi=2.0,
        ),
    )
    turn_slew_s: float = field(
        default=1.0,
        metadata=_meta(
            "smooth: the command moves at most V/r_min per this long (0: no slew limit)",
            unit="s",
            lo=0.0,
            hi=10.0,
        ),
    )
    vertical: Vertical = field(
        default="damped",
        metadata=_meta(
            "lyapunov3d: damped (roll kept near C and under 30 deg, the nose levelled, the turn "
            "from the smooth synthesis; V of eq. 2.8 still non-increasing) or paper (eq. 2.9-2.11)"
        ),
    )
    sigma: float = field(
        default=1.0, metadata=_meta("lyapunov3d: weight sigma of eq. 2.8", lo=1e-3, hi=100.0)
    )
    height_above_target_m: float = field(
        default=100.0,
        metadata=_meta(
            "lyapunov3d: the circle lies this high above the target", unit="m", lo=0.0, hi=5000.0
        ),
    )
    altitude_m: float | None = field(
        default=None,
        metadata=_meta(
            "2D laws: circle altitude (ENU up from the origin); null = altitude at engagement",
            unit="m",
            lo=-500.0,
            hi=20000.0,
        ),
    )
    tstar_horizon_s: float = field(
        default=300.0,
        metadata=_meta(
            "lyapunov laws: forward-simulation horizon for t* (§4.2 STEP 1)",
            unit="s",
            lo=1.0,
            hi=3600.0,
        ),
    )
    tstar_iterations: int = field(
        default=4,
        metadata=_meta(
            "fixed-point iterations solving t* and z(t + t*) together (§4.2 STEP 2)", lo=1, hi=50
        ),
    )
    tstar_tol_s: float = field(
        default=0.05, metadata=_meta("fixed-point tolerance on t*", unit="s", lo=1e-4, hi=10.0)
    )


@dataclass(frozen=True)
class OutputConfig:
    """How setpoints reach the autopilot (docs/design.md "How the autopilots take commands")."""

    style: Style = field(
        default="rates",
        metadata=_meta(
            "ardupilot: rates (roll), waypoints (carrot on the planned path), autopilot-loiter; "
            "px4: path (offboard position + velocity + acceleration), autopilot-loiter"
        ),
    )
    rate_hz: float = field(
        default=20.0, metadata=_meta("control-step rate (§4.2 STEP 4)", unit="Hz", lo=10.0, hi=50.0)
    )
    lookahead_s: float = field(
        default=3.0,
        metadata=_meta(
            "waypoints: carrot this far ahead in time on the planned path",
            unit="s",
            lo=0.1,
            hi=60.0,
        ),
    )
    lookahead_m: float | None = field(
        default=None,
        metadata=_meta(
            "waypoints: carrot this far ahead in distance (overrides lookahead_s)",
            unit="m",
            lo=1.0,
            hi=5000.0,
        ),
    )
    ardupilot_waypoint_message: WaypointMessage = field(
        default="do_reposition",
        metadata=_meta(
            "ardupilot waypoints: COMMAND_INT DO_REPOSITION or MISSION_ITEM_INT current=2"
        ),
    )
    command_period_s: float = field(
        default=1.0,
        metadata=_meta(
            "command-style setpoints (DO_REPOSITION, DO_ORBIT) are re-sent at most this often",
            unit="s",
            lo=0.02,
            hi=10.0,
        ),
    )


@dataclass(frozen=True)
class EnvelopeConfig:
    """The envelope monitor (issue 13, companion/envelope.py): when the aircraft does not do
    what it is told, stop streaming (the autopilot's GUIDED_TIMEOUT / COM_OF_LOSS_T takes over)
    and latch until the pilot enters the engage mode again. docs/operations.md tunes it."""

    enabled: bool = field(
        default=True,
        metadata=_meta("run the envelope monitor while engaged (false: never trip)"),
    )
    height_band_m: float = field(
        default=30.0,
        metadata=_meta(
            "trip when the height leaves the band from the engaged to the commanded height, "
            "widened by this on each side",
            unit="m",
            lo=5.0,
            hi=2000.0,
        ),
    )
    airspeed_min_m_s: float | None = field(
        default=None,
        metadata=_meta(
            "trip below this airspeed (VFR_HUD: ArduPlane's is equivalent airspeed); "
            "null = 0.8 x vehicle.airspeed_m_s",
            unit="m/s",
            lo=1.0,
            hi=200.0,
        ),
    )
    airspeed_max_m_s: float | None = field(
        default=None,
        metadata=_meta(
            "trip above this airspeed; null = 1.5 x vehicle.airspeed_m_s",
            unit="m/s",
            lo=1.0,
            hi=300.0,
        ),
    )
    airspeed_time_s: float = field(
        default=2.0,
        metadata=_meta(
            "the airspeed must stay outside its limits this long to trip", unit="s", lo=0.0, hi=60.0
        ),
    )
    progress_margin_s: float = field(
        default=20.0,
        metadata=_meta(
            "before capture, and after it while beyond the orbit bound: trip when the planned "
            "arrival t + t* slips this far behind the earliest arrival planned since the plan "
            "(re)started or the bound was left (or t* is infinite this long)",
            unit="s",
            lo=2.0,
            hi=3600.0,
        ),
    )
    orbit_error_fraction: float = field(
        default=0.5,
        metadata=_meta(
            "captured once the radial error is within this fraction of R; after capture, "
            "beyond it: the time-optimal and smooth laws judged by progress_margin_s, the "
            "Lyapunov laws trip when it stays beyond for orbit_error_time_s",
            lo=0.05,
            hi=10.0,
        ),
    )
    orbit_error_time_s: float = field(
        default=30.0,
        metadata=_meta(
            "after capture, the Lyapunov laws (lyapunov2d, lyapunov3d): how long the radial "
            "error may stay beyond its bound",
            unit="s",
            lo=1.0,
            hi=3600.0,
        ),
    )
    response_fraction: float = field(
        default=0.5,
        metadata=_meta(
            "rates and path styles: trip when the measured turn rate is below this fraction "
            "of the expected one (or of the wrong sign) for response_time_s",
            lo=0.05,
            hi=0.95,
        ),
    )
    response_time_s: float = field(
        default=5.0,
        metadata=_meta(
            "net time (bad minus good) the turn response may disagree before a trip",
            unit="s",
            lo=0.5,
            hi=120.0,
        ),
    )
    response_lag_s: float = field(
        default=1.0,
        metadata=_meta(
            "time constant of the expected response: the command through a first-order lag",
            unit="s",
            lo=0.0,
            hi=30.0,
        ),
    )
    stale_telemetry_s: float = field(
        default=1.0,
        metadata=_meta(
            "trip when no vehicle state arrived for this long while autopilot heartbeats "
            "still arrive (keep below link.heartbeat_timeout_s); also how recent a NaN "
            "attitude setpoint report must be to trip",
            unit="s",
            lo=0.2,
            hi=60.0,
        ),
    )

    def airspeed_limits_m_s(self, airspeed_m_s: float) -> tuple[float, float]:
        """(floor, ceiling) for cruise airspeed V: the keys, or 0.8 V and 1.5 V."""
        lo = self.airspeed_min_m_s if self.airspeed_min_m_s is not None else 0.8 * airspeed_m_s
        hi = self.airspeed_max_m_s if self.airspeed_max_m_s is not None else 1.5 * airspeed_m_s
        return lo, hi


@dataclass(frozen=True)
class OriginConfig:
    """The mission's tangent-plane origin (WGS84); absent: the autopilot's HOME_POSITION."""

    lat_deg: float = field(
        default=0.0, metadata=_meta("origin latitude", unit="deg", lo=-90.0, hi=90.0)
    )
    lon_deg: float = field(
        default=0.0, metadata=_meta("origin longitude", unit="deg", lo=-180.0, hi=180.0)
    )
    alt_m: float = field(
        default=0.0, metadata=_meta("origin altitude (AMSL)", unit="m", lo=-500.0, hi=10000.0)
    )


@dataclass(frozen=True)
class LogConfig:
    """Logs and the low-rate telemetry to the ground station."""

    dir: str | None = field(
        default=None, metadata=_meta("log directory (companion.tlog, steps.csv); null = no files")
    )
    named_value_rate_hz: float = field(
        default=1.0,
        metadata=_meta(
            "NAMED_VALUE_FLOAT (radial_err, t_star) rate; 0 = off", unit="Hz", lo=0.0, hi=10.0
        ),
    )
    level: LogLevel = field(
        default="INFO", metadata=_meta("log level: DEBUG, INFO, WARNING, ERROR")
    )


@dataclass(frozen=True)
class Config:
    """The whole configuration; ``origin`` is None when the section is absent."""

    link: LinkConfig = field(default_factory=LinkConfig)
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    origin: OriginConfig | None = None
    log: LogConfig = field(default_factory=LogConfig)
    envelope: EnvelopeConfig = field(default_factory=EnvelopeConfig)


ORIGIN_REQUIRED = ("lat_deg", "lon_deg")

SECTIONS: dict[str, type] = {
    "link": LinkConfig,
    "vehicle": VehicleConfig,
    "target": TargetConfig,
    "guidance": GuidanceConfig,
    "output": OutputConfig,
    "origin": OriginConfig,
    "log": LogConfig,
    "envelope": EnvelopeConfig,
}


@dataclass(frozen=True)
class KeySpec:
    """One row of the reference table."""

    path: str
    type_text: str
    default: Any
    unit: str
    lo: float | None
    hi: float | None
    choices: tuple[str, ...]
    doc: str


def _split_type(tp: Any) -> tuple[bool, list[Any]]:
    """(None allowed, the other alternatives) of a field's annotation."""
    origin = get_origin(tp)
    alts = list(get_args(tp)) if origin is Union or origin is types.UnionType else [tp]
    optional = type(None) in alts
    return optional, [a for a in alts if a is not type(None)]


def _choices(alts: list[Any]) -> tuple[str, ...]:
    out: list[str] = []
    for a in alts:
        if get_origin(a) is Literal:
            out.extend(str(c) for c in get_args(a))
    return tuple(out)


def _type_text(optional: bool, alts: list[Any]) -> str:
    parts: list[str] = []
    for a in alts:
        if get_origin(a) is Literal:
            parts.append(" \\| ".join(f"`{c}`" for c in get_args(a)))
        else:
            parts.append(a.__name__)
    if optional:
        parts.append("null")
    return " \\| ".join(parts)


def key_specs() -> list[KeySpec]:
    """Every key of the schema, in file order (drives validation docs and docs/config.md)."""
    specs: list[KeySpec] = []
    for name, cls in SECTIONS.items():
        hints = get_type_hints(cls)
        for f in dataclasses.fields(cls):
            optional, alts = _split_type(hints[f.name])
            specs.append(
                KeySpec(
                    path=f"{name}.{f.name}",
                    type_text=_type_text(optional, alts),
                    default=f.default,
                    unit=f.metadata["unit"],
                    lo=f.metadata["lo"],
                    hi=f.metadata["hi"],
                    choices=_choices(alts),
                    doc=f.metadata["doc"],
                )
            )
    return specs


def _range_text(lo: float | None, hi: float | None, unit: str) -> str:
    u = f" {unit}" if unit else ""
    return f"[{lo:g}, {hi:g}]{u}" if lo is not None and hi is not None else "any"


def _check_number(
    path: str, value: Any, kind: type, lo: float | None, hi: float | None, unit: str
) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(
            f"{path} = {value!r} must be a {kind.__name__} in {_range_text(lo, hi, unit)}"
        )
    if kind is int and not isinstance(value, int):
        raise ConfigError(f"{path} = {value!r} must be an integer in {_range_text(lo, hi, unit)}")
    if not math.isfinite(float(value)):
        raise ConfigError(f"{path} = {value!r} must be finite, allowed {_range_text(lo, hi, unit)}")
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        raise ConfigError(
            f"{path} = {value!r} is out of range: allowed {_range_text(lo, hi, unit)}"
        )
    return int(value) if kind is int else float(value)


def _check_value(path: str, value: Any, tp: Any, meta: Mapping[str, Any]) -> Any:
    optional, alts = _split_type(tp)
    lo, hi, unit = meta["lo"], meta["hi"], meta["unit"]
    if value is None:
        if optional:
            return None
        raise ConfigError(
            f"{path} = null is not allowed: give a value ({_allowed(alts, lo, hi, unit)})"
        )
    if bool in alts:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{path} = {value!r} is not allowed: allowed true or false")
    choices = _choices(alts)
    if isinstance(value, str):
        if value in choices:
            return value
        if str in alts:
            if not value:
                raise ConfigError(f"{path} = '' must be a non-empty string")
            return value
        raise ConfigError(f"{path} = {value!r} is not allowed: {_allowed(alts, lo, hi, unit)}")
    numeric = [a for a in alts if a in (int, float)]
    if numeric:
        return _check_number(path, value, numeric[0], lo, hi, unit)
    raise ConfigError(f"{path} = {value!r} is not allowed: {_allowed(alts, lo, hi, unit)}")


def _allowed(alts: list[Any], lo: float | None, hi: float | None, unit: str) -> str:
    parts = [repr(c) for c in _choices(alts)]
    if str in alts:
        parts.append("a string")
    for a in alts:
        if a in (int, float):
            parts.append(
                f"a{'n integer' if a is int else ' number'} in {_range_text(lo, hi, unit)}"
            )
    return "allowed " + " or ".join(parts)


def _parse_section(name: str, cls: type, data: Any) -> Any:
    if not isinstance(data, Mapping):
        raise ConfigError(f"{name} must be a mapping of keys, got {data!r}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = [k for k in data if k not in fields]
    if unknown:
        raise ConfigError(
            f"unknown key {name}.{unknown[0]} (value {data[unknown[0]]!r}); "
            f"allowed keys in {name}: {', '.join(fields)}"
        )
    kwargs = {
        k: _check_value(f"{name}.{k}", v, hints[k], fields[k].metadata) for k, v in data.items()
    }
    return cls(**kwargs)


def bank_limited_radius_m(v: VehicleConfig) -> float:
    """V^2 / (eta g tan(roll limit)): the tightest turn the airframe flies at its bank limit."""
    return v.airspeed_m_s**2 / (
        v.turn_efficiency * GRAVITY_M_S2 * math.tan(math.radians(v.roll_limit_deg))
    )


def _check_target_accel(g: GuidanceConfig, v: VehicleConfig) -> None:
    """radius_target_accel_m_s2 is radius auto's, and leaves turn for a circle whose largest
    auto radius (the centre at V through the air) is within the numeric radius's 100000 m:
    checked with the runtime's own formula, so no value passes here and fails in flight."""
    from companion.radius import flyable_radius_m  # radius.py imports this module

    a, a_room = g.radius_target_accel_m_s2, v.airspeed_m_s * v.turn_rate_max_rad_s
    if a > 0.0 and g.radius != "auto":
        raise ConfigError(
            f"guidance.radius_target_accel_m_s2 = {a!r} is used by guidance.radius = 'auto' "
            f"only (got {g.radius!r}): set radius: auto, or remove it"
        )
    try:
        worst_m = flyable_radius_m(v.r_min_m, v.airspeed_m_s, v.airspeed_m_s, a)
    except ValueError:
        worst_m = math.inf
    if not worst_m + g.radius_margin_m <= 100000.0:
        raise ConfigError(
            f"guidance.radius_target_accel_m_s2 = {a!r} leaves too little turn for the circle: "
            f"the airframe turns at most V^2 / r_min = {a_room:.2f} m/s^2 (vehicle.airspeed_m_s, "
            f"vehicle.r_min_m), and near it radius auto grows past 100000 m; allowed "
            f"[0, {a_room:.2f}) m/s^2"
        )


def _cross_checks(cfg: Config) -> None:
    """Constraints between keys (docs/design.md "Physical limits worth knowing")."""
    v = cfg.vehicle
    r_bank_m = bank_limited_radius_m(v)
    if v.r_min_m < r_bank_m:
        raise ConfigError(
            f"vehicle.r_min_m = {v.r_min_m!r} is not flyable within vehicle.roll_limit_deg = "
            f"{v.roll_limit_deg!r} at vehicle.airspeed_m_s = {v.airspeed_m_s!r} with "
            f"vehicle.turn_efficiency = {v.turn_efficiency!r}: allowed [{r_bank_m:.1f}, 5000] m"
        )
    g = cfg.guidance
    if not isinstance(g.radius, str) and g.radius < v.r_min_m:
        raise ConfigError(
            f"guidance.radius = {g.radius!r} is below vehicle.r_min_m: allowed 'min', 'auto' "
            f"or a number in [{v.r_min_m:g}, 100000] m"
        )
    if not isinstance(g.radius, str) and g.radius > 100000.0:
        raise ConfigError(
            f"guidance.radius = {g.radius!r} is out of range: allowed 'min', 'auto' or a number "
            f"in [{v.r_min_m:g}, 100000] m"
        )
    _check_target_accel(g, v)
    if g.law == "smooth" and (
        g.radius == "min"
        or (not isinstance(g.radius, str) and g.radius < SMOOTH_MIN_RADIUS_FRACTION * v.r_min_m)
    ):
        raise ConfigError(
            f"guidance.radius = {g.radius!r} is not available with guidance.law = 'smooth': "
            f"near r_min its minimum time jumps just before arrival (docs/design.md); allowed "
            f"'auto' (at least {SMOOTH_MIN_RADIUS_FRACTION:g} r_min with it) or a number >= "
            f"{SMOOTH_MIN_RADIUS_FRACTION * v.r_min_m:g} m"
        )
    if g.law == "lyapunov3d" and v.model != "male":
        raise ConfigError(
            f"guidance.law = 'lyapunov3d' needs vehicle.model = 'male' (got {v.model!r}); "
            f"allowed laws for 'hale': 'time-optimal', 'smooth', 'lyapunov2d'"
        )
    if g.law == "lyapunov3d" and g.direction != "ccw":
        raise ConfigError(
            f"guidance.direction = {g.direction!r} is not available with guidance.law = "
            f"'lyapunov3d' (eq. 2.8-2.11 are written for C, counter-clockwise): allowed 'ccw'"
        )
    o = cfg.output
    allowed_styles = _STYLES_BY_PROFILE[v.profile]
    if o.style not in allowed_styles:
        raise ConfigError(
            f"output.style = {o.style!r} is not available with vehicle.profile = "
            f"{v.profile!r}: {_STYLE_REFUSALS[(v.profile, o.style)]}; allowed "
            + ", ".join(repr(s) for s in allowed_styles)
        )
    env_lo, env_hi = cfg.envelope.airspeed_limits_m_s(v.airspeed_m_s)
    if not env_lo < v.airspeed_m_s < env_hi:
        raise ConfigError(
            f"envelope.airspeed_min_m_s / airspeed_max_m_s = ({env_lo:g}, {env_hi:g}) m/s must "
            f"bracket vehicle.airspeed_m_s = {v.airspeed_m_s!r}: allowed floor < V < ceiling"
        )
    lk = cfg.link
    if lk.signing_key_file is None:
        for key, value, unset in (
            ("signing_link_id", lk.signing_link_id, None),
            ("signing_state_file", lk.signing_state_file, None),
            ("signing_unsigned_target_link", lk.signing_unsigned_target_link, False),
        ):
            if value != unset:
                raise ConfigError(
                    f"link.{key} = {value!r} needs link.signing_key_file (null: no signing): "
                    f"give the key file, or remove link.{key}"
                )
    if lk.signing_unsigned_target_link and cfg.target.link is None:
        raise ConfigError(
            "link.signing_unsigned_target_link = True needs a separate target.link: on the "
            "autopilot link the target's frames must be signed"
        )
    if cfg.link.source_compid == cfg.link.autopilot_compid:
        raise ConfigError(
            f"link.source_compid = {cfg.link.source_compid!r} equals link.autopilot_compid: "
            f"allowed any other value in [1, 255] (191 = onboard computer)"
        )
    _check_links(cfg)


def _check_links(cfg: Config) -> None:
    """The connection strings open, the two links do not collide, and the target's ids are
    not the autopilot's (the decoder reads the target's first: the vehicle would get none)."""
    lk, tg = cfg.link, cfg.target
    ends = {}
    for key, value in (("link.autopilot", lk.autopilot), ("target.link", tg.link)):
        if value is None:
            continue
        try:
            ends[key] = connection_strings.parse(value)
        except ValueError as exc:
            raise ConfigError(
                f"{key} = {value!r} {exc}: allowed {connection_strings.FORMS}"
            ) from None
        if ends[key].scheme == "serial" and Path(ends[key].device).is_file():
            raise ConfigError(
                f"{key} = {value!r} is a regular file, which pymavlink would replay (or run), "
                f"not a serial device: allowed {connection_strings.FORMS}"
            )
    if len(ends) == 2:
        why = connection_strings.conflict(ends["link.autopilot"], ends["target.link"])
        if why is not None:
            raise ConfigError(
                f"target.link = {tg.link!r} and link.autopilot = {lk.autopilot!r}: {why}; give "
                f"the target its own port or device, or remove target.link to read the target "
                f"on the autopilot link"
            )
    if lk.autopilot_sysid == tg.sysid and tg.compid in (None, lk.autopilot_compid):
        raise ConfigError(
            f"target.sysid = {tg.sysid!r} is the autopilot's (link.autopilot_sysid, "
            f"link.autopilot_compid = {lk.autopilot_compid!r}, target.compid = {tg.compid!r}): "
            f"the autopilot's positions would be read as the target's; allowed another sysid "
            f"in [1, 255], or a target.compid other than the autopilot's"
        )


# docs/design.md "How the autopilots take commands": what each firmware really flies.
_STYLES_BY_PROFILE: dict[str, tuple[str, ...]] = {
    "ardupilot": ("rates", "waypoints", "autopilot-loiter"),
    "px4": ("path", "autopilot-loiter"),
}
_STYLE_REFUSALS: dict[tuple[str, str], str] = {
    ("ardupilot", "path"): "ArduPlane flies SET_POSITION_TARGET_GLOBAL_INT only as an altitude",
    ("px4", "rates"): (
        "PX4 flies body rates with a fixed thrust, bypassing TECS (real PX4 SITL fell from 98 m "
        "to 55 m and slowed to 8.5 m/s)"
    ),
    ("px4", "waypoints"): (
        "PX4 flies a lone position setpoint as a go-to point and circles over it at its "
        "tightest turn; 'path' carries the plan with its tangent and curvature"
    ),
}


def config_warnings(cfg: Config) -> list[str]:
    """Accepted but doubtful settings, one sentence each naming the key (for check-config / logs).

    ArduPlane circles a guided point at its loiter radius instead of flying through it
    (Plane::update_loiter). DO_REPOSITION carrots carry a 2 m radius and are homed on; a
    MISSION_ITEM_INT carrot gets WP_LOITER_RAD, so one inside that circle is orbited.
    """
    v, o = cfg.vehicle, cfg.output
    out: list[str] = []
    env = cfg.envelope
    if env.enabled and env.stale_telemetry_s >= cfg.link.heartbeat_timeout_s:
        out.append(
            f"envelope.stale_telemetry_s = {env.stale_telemetry_s!r} is not below "
            f"link.heartbeat_timeout_s = {cfg.link.heartbeat_timeout_s!r}: vehicle state that "
            f"stops while heartbeats continue disengages (NO_VEHICLE) before the envelope "
            f"latches"
        )
    if v.profile == "ardupilot" and o.rate_hz > ARDUPLANE_MAX_STREAM_HZ:
        out.append(
            f"output.rate_hz = {o.rate_hz!r} is above {ARDUPLANE_MAX_STREAM_HZ:g} Hz: ArduPlane "
            f"refuses a stream interval under 1.25 loop periods (GCS_MAVLINK::"
            f"set_message_interval, DENIED at its default SCHED_LOOP_RATE 50), so position and "
            f"attitude stay at their old rates until the daemon asks a lower one (40 Hz at "
            f"SCHED_LOOP_RATE 50, a few seconds later); raise SCHED_LOOP_RATE or lower the rate"
        )
    if (
        v.profile == "ardupilot"
        and o.style == "rates"
        and cfg.guidance.law == "time-optimal"
        and v.turn_lag_s == 0.0
    ):
        out.append(
            "vehicle.turn_lag_s = 0.0 with ArduPlane rates and the time-optimal law: the plan "
            "takes no lead on the roll loop and sends its short corrections as full-bank bangs "
            "(flown so on ArduPlane SITL's plane, whose lag is 0.5 s, the hold's roll swung "
            "11.8 deg against 1.7); set your airframe's lag (docs/config.md)"
        )
    if v.profile == "px4" and o.style == "autopilot-loiter":
        out.append(
            "output.style = 'autopilot-loiter' with vehicle.profile = 'px4': each orbit update "
            "is a DO_ORBIT, which on a fixed-wing PX4 is also a switch to HOLD "
            "(Commander::handle_command); one sent in the second after a pilot's mode change, "
            "before its heartbeat shows it, puts the aircraft back in HOLD, and a geofence "
            "breach's HOLD (GF_ACTION 2) engages the daemon; prefer output.style = 'path'"
        )
    if cfg.link.signing_key_file is not None and v.profile == "px4":
        out.append(
            "link.signing_key_file is set with vehicle.profile = 'px4': PX4 up to v1.16 has "
            "no MAVLink 2 signing (it neither handles SETUP_SIGNING nor signs its frames), so "
            "the daemon will drop every PX4 frame as unsigned"
        )
    # DO_REPOSITION carrots carry a 2 m loiter radius (encode.py): homed on, never circled.
    # MISSION_ITEM_INT has no radius, so WP_LOITER_RAD applies to it.
    if (
        v.profile == "ardupilot"
        and o.style == "waypoints"
        and o.ardupilot_waypoint_message == "mission_item_int"
    ):
        carrot_m = o.lookahead_m if o.lookahead_m is not None else o.lookahead_s * v.airspeed_m_s
        if carrot_m < ARDUPLANE_MIN_CARROT_M:
            key = "output.lookahead_m" if o.lookahead_m is not None else "output.lookahead_s"
            value = o.lookahead_m if o.lookahead_m is not None else o.lookahead_s
            out.append(
                f"{key} = {value!r} puts the carrot {carrot_m:.0f} m ahead, not well beyond "
                f"ArduPlane's WP_LOITER_RAD (default {ARDUPLANE_WP_LOITER_RAD_M:g} m): the plane "
                f"may circle the carrot; use a carrot >= {ARDUPLANE_MIN_CARROT_M:g} m "
                f"(lookahead_s >= {ARDUPLANE_MIN_CARROT_M / v.airspeed_m_s:.1f} s at "
                f"vehicle.airspeed_m_s = {v.airspeed_m_s!r}), or twice WP_LOITER_RAD if larger"
            )
    return out


def parse_config(data: Mapping[str, Any] | None, source: str = "<dict>") -> Config:
    """Validate a mapping (e.g. parsed YAML) into a :class:`Config`; refusals name the key path."""
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: the top level must be a mapping of sections, got {data!r}")
    unknown = [k for k in data if k not in SECTIONS]
    if unknown:
        raise ConfigError(
            f"{source}: unknown key {unknown[0]} (value {data[unknown[0]]!r}); "
            f"allowed sections: {', '.join(SECTIONS)}"
        )
    kwargs = {
        name: _parse_section(name, SECTIONS[name], value)
        for name, value in data.items()
        if not (name == "origin" and value is None)  # null: absent, HOME_POSITION's
    }
    origin = data.get("origin")
    if isinstance(origin, Mapping):
        missing = [k for k in ORIGIN_REQUIRED if k not in origin]
        if missing:
            raise ConfigError(
                f"{source}: origin.{missing[0]} is missing (origin = {dict(origin)!r}): an "
                f"origin needs {' and '.join(ORIGIN_REQUIRED)} (alt_m defaults to 0); remove "
                f"the section to take the autopilot's HOME_POSITION"
            )
    try:
        cfg = Config(**kwargs)
        _cross_checks(cfg)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return cfg


def load_config(path: str | Path) -> Config:
    """Read a YAML file (``yaml_strict``: no duplicate keys, UTF-8) and validate it with
    :func:`parse_config`."""
    p = Path(path)
    try:
        text = yaml_strict.read_text(p)
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the config file: {exc.strerror}") from None
    except ValueError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    try:
        data = yaml_strict.load_yaml_text(text)
    except yaml.YAMLError as exc:
        where = str(exc).replace('"<unicode string>"', f'"{p}"')
        raise ConfigError(f"{p}: not valid YAML: {where}") from None
    if data is None:
        # Every key has a default, but a flight program started on an empty file is a mistake.
        raise ConfigError(f"{p}: the config file is empty (see docs/config.md)")
    try:
        return parse_config(data, source=str(p))
    except ConfigError as exc:
        if str(exc).startswith(str(p)):
            raise
        raise ConfigError(f"{p}: {exc}") from None


def to_mapping(cfg: Config) -> dict[str, Any]:
    """The config as plain data (round-trips through :func:`parse_config`)."""
    out = dataclasses.asdict(cfg)
    if out["origin"] is None:
        del out["origin"]
    return out


def reference_markdown() -> str:
    """docs/config.md: every key with its type, unit, default, minimum, maximum."""
    lines = [
        "# Configuration reference",
        "",
        "Generated from `companion/config.py` (`python -m companion.config > docs/config.md`).",
        "One YAML file with the sections below; a key left out takes its default (where the",
        "default breaks a cross-key rule below, e.g. `vehicle.profile: px4` with the default",
        "`output.style: rates`, the key must be given). Unknown keys, a key given twice, values",
        "out of range and an empty file are refused at start-up (`companion check-config`).",
        "The `origin` section is optional (null or absent: the autopilot's HOME_POSITION); given,",
        "it needs `lat_deg` and `lon_deg`.",
        "",
        "Cross-key rules: `vehicle.r_min_m` >= V^2 / (eta g tan `vehicle.roll_limit_deg`),",
        "eta = `vehicle.turn_efficiency`;",
        "a numeric `guidance.radius` >= `vehicle.r_min_m`;",
        "`guidance.radius_target_accel_m_s2` needs `guidance.radius: auto` and must be below",
        "V^2 / `vehicle.r_min_m`;",
        "`lyapunov3d` needs `vehicle.model: male` and `guidance.direction: ccw`;",
        "`link.source_compid` != `link.autopilot_compid`;",
        "`link.autopilot` and `target.link` are connection strings pymavlink opens (udpin:,",
        "udpout:, udpbcast:, tcp:, tcpin: HOST:PORT; a serial /dev/DEVICE[,BAUD] or COMn) and",
        "may not open one device, one address or one listening port twice;",
        "`target.sysid` is not `link.autopilot_sysid` (unless `target.compid` names another",
        "component);",
        "`output.style` is one the profile flies (ArduPlane: rates, waypoints, autopilot-loiter;",
        "PX4: path, autopilot-loiter);",
        "`guidance.law: smooth` needs `guidance.radius: auto` or a number >= 1.1 r_min;",
        "`envelope.airspeed_min_m_s` < V < `envelope.airspeed_max_m_s`;",
        "the other `link.signing_*` keys need `link.signing_key_file` (docs/operations.md",
        '"MAVLink 2 signing"), and `link.signing_unsigned_target_link` a `target.link`;',
        "a numeric `guidance.radius` is at most 100000 m.",
        "",
        "Warned of, not refused (`companion check-config` prints them; the daemon logs them):",
        "`envelope.stale_telemetry_s` not below `link.heartbeat_timeout_s`; signing with PX4;",
        "ArduPlane rates with the time-optimal law and `vehicle.turn_lag_s` set to 0 (no lead",
        "on the roll loop: the hold's roll swung 11.8 deg on ArduPlane SITL's plane, 1.7 with",
        "the default 0.5);",
        "ArduPlane with `output.rate_hz` above 40 (it DENIES faster streams at its default",
        "SCHED_LOOP_RATE; the daemon then asks the next lower of 333, 250, 167, 83, 40, 20, 10",
        "and 5 Hz, link/stream_rate.py); PX4 `autopilot-loiter` (each DO_ORBIT is also a switch",
        "to HOLD);",
        "ArduPlane waypoints sent as MISSION_ITEM_INT (`output.ardupilot_waypoint_message`) with",
        "a carrot (`output.lookahead_m`, else `output.lookahead_s` x V) under 2 x WP_LOITER_RAD:",
        "a MISSION_ITEM_INT guided point takes WP_LOITER_RAD (default 60 m) and one inside that",
        "circle is orbited. The default DO_REPOSITION carries a 2 m radius and is homed on.",
        "",
        "`vehicle.turn_efficiency` (eta) is for airframes that turn at eta g tan(bank) / V",
        "instead of g tan(bank) / V (ArduPlane SITL's plane model: 0.70). It changes the",
        "ArduPlane rate encoding (bank = atan(V w / (eta g)), clipped to the roll limit), the",
        "r_min check above and the forecast a turn lag ahead (`vehicle.turn_lag_s`); PX4 flies",
        "paths, where the autopilot's own loops choose the bank.",
        "",
        "| key | type | unit | default | min | max | meaning |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in key_specs():
        default = "null" if s.default is None else f"`{s.default}`"
        lo = "" if s.lo is None else f"{s.lo:g}"
        hi = "" if s.hi is None else f"{s.hi:g}"
        lines.append(
            f"| `{s.path}` | {s.type_text} | {s.unit} | {default} | {lo} | {hi} | {s.doc} |"
        )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(reference_markdown(), end="")
