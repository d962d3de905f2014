"""Scenario YAML: one strict file per run (issue 5, "Targets and scenarios").

Every key, its unit, default and range is documented in ``sitl_stub/SCENARIOS.md``. Unknown keys
and bad values raise :class:`ScenarioError` naming the key path, the value and what is allowed.
Derived values (ENU start positions, a vehicle's r_min from its bank limit) are filled in here
so that the rest of the stub reads plain numbers. The value objects live in
:mod:`sitl_stub.scenario_specs`, the key readers in :mod:`sitl_stub.scenario_schema` and the
target motion keys in :mod:`sitl_stub.scenario_motion`; every public name stays importable
from here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from sitl_stub.geo import Origin
from sitl_stub.scenario_motion import _motion
from sitl_stub.scenario_schema import (
    _check_number,
    _list,
    _Reader,
    _start,
    _StrictLoader,
    _window_list,
)
from sitl_stub.scenario_specs import (
    ARDUPILOT_MODES,
    COMPONENT_IDS,
    DEFAULT_LOITER_RADIUS_M,
    DEFAULT_MODE,
    DEFAULT_ORIGIN,
    ENDPOINT_RE,
    G_M_S2,
    HALE_ONLY_FAULTS,
    MOTION_KINDS,
    PROFILE_MODES,
    PX4_MODES,
    VEHICLE_FAULT_KINDS,
    FaultSpec,
    ModeChange,
    Model,
    MotionKind,
    MotionSpec,
    Profile,
    Reboot,
    Scenario,
    ScenarioError,
    TargetMessage,
    TargetSpec,
    Teleport,
    VehicleFault,
    VehicleSpec,
    Window,
    WindSpec,
    component_rng,
)

__all__ = [
    "ARDUPILOT_MODES",
    "COMPONENT_IDS",
    "DEFAULT_LOITER_RADIUS_M",
    "DEFAULT_MODE",
    "DEFAULT_ORIGIN",
    "ENDPOINT_RE",
    "G_M_S2",
    "MOTION_KINDS",
    "PROFILE_MODES",
    "PX4_MODES",
    "FaultSpec",
    "ModeChange",
    "Model",
    "MotionKind",
    "MotionSpec",
    "Origin",
    "Profile",
    "Reboot",
    "Scenario",
    "ScenarioError",
    "TargetMessage",
    "TargetSpec",
    "Teleport",
    "VehicleFault",
    "VehicleSpec",
    "WindSpec",
    "Window",
    "component_rng",
    "load_scenario",
    "parse_scenario",
]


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
        bank_delay = r.number("bank_delay_s", 0.0, 0.0, 2.0)
        bank_rate = r.number("bank_rate_max_deg_s", 0.0, 0.0, 1000.0)
        eff = r.number("turn_efficiency", 1.0, 0.1, 1.0)
        r.refuse("body_rate_limits_rad_s", "model male only")
    else:
        r.refuse("bank_lag_s", "model hale only")
        r.refuse("bank_delay_s", "model hale only")
        r.refuse("bank_rate_max_deg_s", "model hale only")
        r.refuse("turn_efficiency", "model hale only")
        bank_lag, bank_delay, bank_rate, eff = 0.0, 0.0, 0.0, 1.0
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
    # WP_LOITER_RAD / NAV_LOITER_RAD: the sign is the direction (< 0 counter-clockwise).
    loiter = r.number("wp_loiter_radius_m", DEFAULT_LOITER_RADIUS_M[profile], -32767.0, 32767.0)
    if abs(loiter) < 1.0:
        raise r.fail("wp_loiter_radius_m", loiter, "a number in [-32767, -1] or [1, 32767]")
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
        bank_delay_s=bank_delay,
        bank_rate_max_deg_s=bank_rate,
        turn_efficiency=eff,
        body_rate_limits_rad_s=limits,
        mode=mode,
        armed=armed,
        guided_timeout_s=guided_timeout,
        com_of_loss_t_s=com_of_loss,
        wp_loiter_radius_m=loiter,
        start_enu_m=enu,
    )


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
    vehicle_faults = []
    for i, item in enumerate(_list(r, "vehicle_faults")):
        m = _Reader(item, f"faults.vehicle_faults[{i}]", source)
        kind = m.string("kind", choices=VEHICLE_FAULT_KINDS)
        sysid = m.integer("sysid", 1, 1, 255)
        if sysid not in vehicles:
            raise m.fail("sysid", sysid, f"a vehicle's sysid ({sorted(vehicles)})")
        if kind in HALE_ONLY_FAULTS and vehicles[sysid].model != "hale":
            raise m.fail("kind", kind, "a fault of a model male vehicle: ignore_setpoints, "
                         "telemetry_stop")  # fmt: skip
        if kind == "attitude_setpoint_nan" and vehicles[sysid].profile != "px4":
            raise m.fail("kind", kind, f"for a px4 vehicle only (PX4's ATTITUDE_TARGET "
                         f"carries it); vehicle {sysid} is {vehicles[sysid].profile}")  # fmt: skip
        start_s = m.number("start_s", lo=0.0, hi=duration_s)
        end_s = m.number("end_s", duration_s, lo=0.0, hi=duration_s)
        if end_s <= start_s:
            raise m.fail("end_s", end_s, f"a time after start_s ({start_s:g})")
        if kind == "thrust_loss":
            value = m.number("value", 0.0, 0.0, 1.0)
        elif kind == "turn_efficiency":
            value = m.number("value", lo=0.1, hi=1.0)
        elif kind == "roll_stuck":  # the bank it sticks at (deg); absent: where it was
            value = (
                math.radians(m.number("value", math.nan, -80.0, 80.0))
                if m.has("value")
                else math.nan
            )
            m.raw("value", None)
        else:
            m.refuse("value", f"kind {kind} takes no value")
            value = 0.0
        m.finish()
        vehicle_faults.append(VehicleFault(kind, sysid, start_s, end_s, value))
    teleports = []
    for i, item in enumerate(_list(r, "target_teleports")):
        m = _Reader(item, f"faults.target_teleports[{i}]", source)
        teleports.append(
            Teleport(
                m.number("t_s", lo=0.0, hi=duration_s),
                m.number("east_m", 0.0, -1e5, 1e5),
                m.number("north_m", 0.0, -1e5, 1e5),
            )
        )
        m.finish()
    spec = FaultSpec(
        link_drops=_window_list(r, "link_drops", duration_s),
        target_dropouts=_window_list(r, "target_dropouts", duration_s),
        duplicate_prob=r.number("duplicate_prob", 0.0, 0.0, 1.0, hi_open=True),
        reorder_prob=r.number("reorder_prob", 0.0, 0.0, 1.0, hi_open=True),
        mode_changes=tuple(sorted(mode_changes)),
        reboots=tuple(sorted(reboots)),
        vehicle_faults=tuple(vehicle_faults),
        target_teleports=tuple(sorted(teleports)),
        bad_fields=_window_list(r, "bad_fields", duration_s),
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


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate one scenario YAML file."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot read scenario: {exc}") from exc
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"{p}: not UTF-8 text: byte 0x{raw[exc.start]:02x} at offset {exc.start}"
        ) from None
    try:
        data = yaml.load(text, Loader=_StrictLoader)  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{p}: not valid YAML: {exc}") from exc
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{p}: expected a mapping at the top level, got {data!r}")
    return parse_scenario(data, str(p))
