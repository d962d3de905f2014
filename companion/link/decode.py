"""MAVLink messages -> core_types: NED/FRD, degE7, mm, cm/s, cdeg -> SI.

docs/design.md "Conventions".

The decoder holds the little state decoding needs: the latest attitude and airspeed (joined to
each GLOBAL_POSITION_INT), the vehicle clock, the pinned autopilot and the target filter. It
never reads a clock itself: every call carries the arrival time (monotonic seconds).
Messages that would poison the core (lat = lon = 0, non-finite fields) are refused and counted.
Only ``CLOCK_SOURCES`` feed the vehicle clock; a state message stamped on a time base the clock
has not confirmed yet is refused (``rejected["unconfirmed_time_base"]``). A message of
``BELIEF_TYPES`` from ids that may not change that belief is refused and counted as
``foreign_<type>`` (``foreign_target_link_<type>`` on the target link): docs/design.md "Hostile
input".
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.core_types import AttitudeTargetEcho, AutopilotStatus, TargetSample, VehicleSample
from companion.geometry.frames import (
    euler_ned_to_body_to_enu,
    heading_rate_from_body_rates,
    ned_to_enu,
    quat_ned_frd_to_body_to_enu,
    wrap_pi,
    yaw_ned_to_heading,
)
from companion.geometry.geodesy import LocalFrame
from companion.link.clock import Stamp, VehicleClock
from companion.link.identity import AutopilotPin, TargetFilter
from companion.link.modes import decode_heartbeat, engage_mode

FOLLOW_TARGET_POS = 1  # est_capabilities bit 0: position
FOLLOW_TARGET_VEL = 2  # est_capabilities bit 1: velocity
_UINT16_MAX = 65535
# A target faster than this (m/s, any axis) or outside this altitude (m AMSL) is a corrupt or
# forged field, not a vehicle: FOLLOW_TARGET's floats carry up to 3.4e38 (GLOBAL_POSITION_INT's
# int16 cm/s stop at 327 m/s), and a finite 3.4e38 m/s made the estimator's candidate track
# solve a singular matrix (LinAlgError out of the daemon loop; found by bench/bench_fuzz.py).
TARGET_MAX_SPEED_M_S = 1000.0
TARGET_ALT_RANGE_M = (-1000.0, 100_000.0)
AIRSPEED_MAX_M_S = 300.0  # a VFR_HUD airspeed above this is a broken sensor or a forgery
# A target report stamped (its own time_boot_ms / timestamp) up to this much behind the last one
# taken is a reordered packet; further behind, the source restarted its clock.
TARGET_REORDER_WINDOW_S = 2.0
# An attitude older than this (vehicle s) is not joined to a position report.
_ATTITUDE_MAX_AGE_S = 1.0
# Messages whose time_boot_ms is the instant of the vehicle's own state (estimator, sensors, the
# boot clock itself), the only ones fed to the vehicle clock. Setpoint echoes are not: PX4 stamps
# ATTITUDE_TARGET and POSITION_TARGET_LOCAL_NED with the setpoint's own timestamp
# (streams/ATTITUDE_TARGET.hpp, POSITION_TARGET_LOCAL_NED.hpp), frozen while none arrives.
CLOCK_SOURCES = frozenset(
    {
        "ATTITUDE",
        "ATTITUDE_QUATERNION",
        "GLOBAL_POSITION_INT",
        "LOCAL_POSITION_NED",
        "SYSTEM_TIME",
        "SCALED_IMU",
        "SCALED_IMU2",
        "SCALED_IMU3",
        "SCALED_PRESSURE",
        "SCALED_PRESSURE2",
        "SCALED_PRESSURE3",
    }
)
# What a message of these types says would change a belief (vehicle state, clock, mode, home,
# target) if its ids were believed: from any other ids each one is counted as foreign_<type>.
BELIEF_TYPES = CLOCK_SOURCES | {
    "HEARTBEAT",
    "VFR_HUD",
    "HOME_POSITION",
    "FOLLOW_TARGET",
    "ATTITUDE_TARGET",
}
# Every type ``handle`` reads (the belief types are also counted from foreign ids): on UDP no
# other is decoded (link/prefilter.py). COMMAND_ACK changes no belief: a refusal is reported.
READ_TYPES = BELIEF_TYPES | {"COMMAND_ACK"}
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_IN_PROGRESS = 5


@dataclass(frozen=True)
class LinkEvent:
    """Something the daemon loop must act on: "heartbeat", "reboot", "latched", "home", or
    "refused" (detail: a :class:`Refusal`)."""

    kind: str
    sysid: int = 0
    compid: int = 0
    detail: Any = None


@dataclass(frozen=True)
class Refusal:
    """A COMMAND_ACK that did not accept a command, and whom it answers."""

    command: int
    result: int
    target_system: int
    target_component: int

    @property
    def command_name(self) -> str:
        entry = mav2.enums["MAV_CMD"].get(self.command)
        return entry.name if entry is not None else f"command {self.command}"

    @property
    def result_name(self) -> str:
        entry = mav2.enums["MAV_RESULT"].get(self.result)
        return entry.name if entry is not None else f"MAV_RESULT {self.result}"


Decoded = VehicleSample | TargetSample | AutopilotStatus | AttitudeTargetEcho | LinkEvent


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def _msg_ids(msg: Any) -> tuple[int, int]:
    return int(msg.get_srcSystem()), int(msg.get_srcComponent())


class LinkDecoder:
    """Decode messages from the autopilot link (and the optional target link)."""

    def __init__(
        self,
        *,
        profile: str,
        style: str,
        pin: AutopilotPin,
        target: TargetFilter,
        target_source: str,
        frame: LocalFrame | None,
        default_airspeed_m_s: float,
        clock: VehicleClock | None = None,
    ) -> None:
        self.profile = profile
        self.engage_mode = engage_mode(profile, style)
        self.pin = pin
        self.target = target
        self.target_source = target_source
        self.frame = frame
        self.default_airspeed_m_s = default_airspeed_m_s
        self.clock = clock if clock is not None else VehicleClock()
        self.rejected: Counter[str] = Counter()
        self.home: tuple[float, float, float] | None = None  # lat_deg, lon_deg, alt_m
        self._yaw_ned_rad: float | None = None
        self._body_to_enu: np.ndarray | None = None
        self._attitude_t_s = -math.inf
        self._heading_rate_rad_s = 0.0  # the latest attitude's, from its body rates
        self._airspeed_m_s: float | None = None
        self.last_vehicle: VehicleSample | None = None
        self.last_time_boot_ms = 0
        self.first_fix: tuple[float, float, float] | None = None  # a fallback origin
        self._target_last: tuple[int, int, int, float] | None = None  # stamp ms, lat, lon, alt

    def handle(self, msg: Any, mono_s: float, *, from_target_link: bool = False) -> list[Decoded]:
        """Decode one message that arrived at ``mono_s``; unknown or foreign ones give []."""
        mtype = msg.get_type()
        sysid, compid = _msg_ids(msg)
        if mtype in ("GLOBAL_POSITION_INT", "FOLLOW_TARGET") and self.target.accepts(sysid, compid):
            return self._target(msg, mtype, mono_s)
        if from_target_link:
            # Only the target is read there; another id claiming the autopilot (or a target
            # with the wrong ids) is counted. The target's own heartbeat is not a claim.
            if mtype in BELIEF_TYPES and not self.target.accepts(sysid, compid):
                self.rejected["foreign_target_link_" + mtype.lower()] += 1
            return []
        if mtype == "HEARTBEAT":
            return self._heartbeat(msg, sysid, compid, mono_s)
        if not self.pin.is_pinned(sysid, compid):
            if mtype in BELIEF_TYPES:
                self.rejected["foreign_" + mtype.lower()] += 1
            return []
        if mtype == "COMMAND_ACK":
            if msg.result in (MAV_RESULT_ACCEPTED, MAV_RESULT_IN_PROGRESS):
                return []
            # the addressee: 0, 0 in a MAVLink 1 ACK (no such fields)
            to = (int(getattr(msg, "target_system", 0)), int(getattr(msg, "target_component", 0)))
            refusal = Refusal(int(msg.command), int(msg.result), *to)
            return [LinkEvent("refused", sysid, compid, refusal)]
        events: list[Decoded] = []
        if mtype in CLOCK_SOURCES:
            t_boot = int(msg.time_boot_ms)
            stamp = self.clock.observe(t_boot, mono_s, mtype)
            if stamp is Stamp.PENDING:
                self.rejected["unconfirmed_time_base"] += 1
                return events
            if stamp is Stamp.REBOOT:
                events.append(LinkEvent("reboot", sysid, compid))
            self.last_time_boot_ms = t_boot
        if mtype == "GLOBAL_POSITION_INT":
            events.extend(self._vehicle_position(msg))
        elif mtype == "ATTITUDE":
            self._attitude_euler(msg)
        elif mtype == "ATTITUDE_QUATERNION":
            self._attitude_quaternion(msg)
        elif mtype == "VFR_HUD":
            if not _finite(msg.airspeed) or msg.airspeed < 0.0:
                self.rejected["nonfinite_vfr_hud"] += 1
            elif msg.airspeed > AIRSPEED_MAX_M_S:
                self.rejected["implausible_vfr_hud"] += 1
            else:
                self._airspeed_m_s = float(msg.airspeed)
        elif mtype == "HOME_POSITION":
            events.extend(self._home(msg, sysid, compid))
        elif mtype == "ATTITUDE_TARGET":
            # PX4 v1.16 can lock its attitude setpoint at NaN on entering OFFBOARD (TECS's pitch
            # integrator, docs/design.md "The autopilot's own attitude setpoint"): it is sent
            # as it is (streams/ATTITUDE_TARGET.hpp, 10 Hz on the onboard link). Its stamp is
            # the setpoint's (never the clock's), mapped onto the current time base.
            if not self.clock.started:
                self.rejected["attitude_target_before_vehicle_time"] += 1
            else:
                q_finite = _finite(*msg.q)
                setpoint_t_s = self.clock.vehicle_time(int(msg.time_boot_ms))
                events.append(AttitudeTargetEcho(self.clock.now(mono_s), q_finite, setpoint_t_s))
        return events

    # -- autopilot ------------------------------------------------------------------------
    def _heartbeat(self, msg: Any, sysid: int, compid: int, mono_s: float) -> list[Decoded]:
        was_pinned = self.pin.pinned is not None
        if not self.pin.offer_heartbeat(sysid, compid, msg.autopilot, msg.type, mono_s):
            # Its mode and armed state say nothing about our vehicle. Before latching a
            # heartbeat is a candidate; refused as one while two are heard, it is counted too.
            if was_pinned:
                self.rejected["foreign_heartbeat"] += 1
            elif self.pin.ambiguous:
                self.rejected["latch_ambiguous_heartbeat"] += 1
            return []
        events: list[Decoded] = []
        if not was_pinned:
            events.append(LinkEvent("latched", sysid, compid))
        events.append(LinkEvent("heartbeat", sysid, compid))
        if self.clock.started:
            hb = decode_heartbeat(self.profile, msg.base_mode, msg.custom_mode)
            events.append(
                AutopilotStatus(
                    t_s=self.clock.now(mono_s),
                    armed=hb.armed,
                    mode=hb.mode,
                    in_engage_mode=hb.mode == self.engage_mode,
                )
            )
        return events

    def _home(self, msg: Any, sysid: int, compid: int) -> list[Decoded]:
        lat, lon, alt = msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3
        if not _finite(lat, lon, alt) or (msg.latitude == 0 and msg.longitude == 0):
            self.rejected["bad_home_position"] += 1
            return []
        self.home = (lat, lon, alt)
        return [LinkEvent("home", sysid, compid, self.home)]

    def _attitude_euler(self, msg: Any) -> None:
        if not _finite(msg.roll, msg.pitch, msg.yaw, msg.pitchspeed, msg.yawspeed):
            self.rejected["nonfinite_attitude"] += 1
            return
        self._body_to_enu = euler_ned_to_body_to_enu(msg.roll, msg.pitch, msg.yaw)
        self._yaw_ned_rad = float(msg.yaw)
        self._heading_rate_rad_s = heading_rate_from_body_rates(
            msg.roll, msg.pitch, msg.pitchspeed, msg.yawspeed
        )
        self._attitude_t_s = self.clock.vehicle_time(msg.time_boot_ms)

    def _attitude_quaternion(self, msg: Any) -> None:
        q = (msg.q1, msg.q2, msg.q3, msg.q4)
        rates_ok = _finite(msg.pitchspeed, msg.yawspeed)
        if not _finite(*q) or not rates_ok or math.sqrt(sum(c * c for c in q)) < 1e-6:
            self.rejected["nonfinite_attitude_quaternion"] += 1
            return
        r = quat_ned_frd_to_body_to_enu(q)
        self._body_to_enu = r
        # The FLU x axis in ENU gives the nose's heading directly; the FLU y (left) axis's up
        # component is sin(roll) cos(pitch) (FRD roll right-wing-down), x's up sin(pitch).
        self._yaw_ned_rad = math.atan2(float(r[0, 0]), float(r[1, 0]))
        pitch = math.asin(max(-1.0, min(1.0, float(r[2, 0]))))
        roll = math.atan2(float(r[2, 1]), float(r[2, 2]))
        self._heading_rate_rad_s = heading_rate_from_body_rates(
            roll, pitch, msg.pitchspeed, msg.yawspeed
        )
        self._attitude_t_s = self.clock.vehicle_time(msg.time_boot_ms)

    def _vehicle_position(self, msg: Any) -> list[Decoded]:
        lat, lon, alt = msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3
        if msg.lat == 0 and msg.lon == 0:
            self.rejected["vehicle_lat_lon_zero"] += 1
            return []
        vel_ned = (msg.vx * 0.01, msg.vy * 0.01, msg.vz * 0.01)
        if not _finite(lat, lon, alt, *vel_ned) or abs(lat) > 90.0 or abs(lon) > 180.0:
            self.rejected["vehicle_nonfinite"] += 1
            return []
        if self.first_fix is None:
            self.first_fix = (lat, lon, alt)
        if self.frame is None:
            self.rejected["vehicle_before_origin"] += 1
            return []
        t_s = self.clock.vehicle_time(msg.time_boot_ms)
        pos = self.frame.to_enu(lat, lon, alt)
        # ned_to_enu without its checks: the fields were found finite above (50 Hz)
        vel = np.array([vel_ned[1], vel_ned[0], -vel_ned[2]])
        age_att_s = t_s - self._attitude_t_s
        fresh_att = abs(age_att_s) <= _ATTITUDE_MAX_AGE_S
        body_to_enu = self._body_to_enu if fresh_att else None
        if fresh_att and self._yaw_ned_rad is not None:
            # The attitude and the position are separate streams (PX4: each on its own
            # schedule; ArduPilot: one bucket when their intervals match): carried on its body
            # rates to the position's instant, or a turn at u would shift the turning centre by
            # r u age (2 m at 0.25 rad/s, 0.1 s, 80 m).
            turned_rad = self._heading_rate_rad_s * age_att_s
            heading = wrap_pi(yaw_ned_to_heading(self._yaw_ned_rad) + turned_rad)
            if body_to_enu is not None and turned_rad != 0.0:
                c, sn = math.cos(turned_rad), math.sin(turned_rad)
                body_to_enu = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]]) @ body_to_enu
        elif msg.hdg != _UINT16_MAX:
            heading = yaw_ned_to_heading(math.radians(msg.hdg * 0.01))
        else:
            heading = math.atan2(float(vel[1]), float(vel[0]))
        airspeed = self._airspeed_m_s
        if airspeed is None:
            airspeed = self.default_airspeed_m_s
        sample = VehicleSample(
            t_s=t_s,
            pos_enu_m=pos,
            vel_enu_m_s=vel,
            heading_rad=heading,
            airspeed_m_s=airspeed,
            body_to_enu=body_to_enu,
        )
        self.last_vehicle = sample
        return [sample]

    # -- target ---------------------------------------------------------------------------
    def _target(self, msg: Any, mtype: str, mono_s: float) -> list[Decoded]:
        if mtype == "GLOBAL_POSITION_INT" and self.target_source != "global_position_int":
            return []
        if mtype == "FOLLOW_TARGET" and self.target_source != "follow_target":
            return []
        if self.frame is None or not self.clock.started:
            self.rejected["target_before_vehicle_time"] += 1
            return []
        vel_ned: tuple[float, float, float] | None
        if mtype == "GLOBAL_POSITION_INT":
            lat_e7, lon_e7 = msg.lat, msg.lon
            alt = msg.alt * 1e-3
            vel_ned = (msg.vx * 0.01, msg.vy * 0.01, msg.vz * 0.01)
        else:
            if not msg.est_capabilities & FOLLOW_TARGET_POS:
                self.rejected["follow_target_no_position"] += 1
                return []
            lat_e7, lon_e7 = msg.lat, msg.lon
            alt = float(msg.alt)
            vel_ned = (
                (float(msg.vel[0]), float(msg.vel[1]), float(msg.vel[2]))
                if msg.est_capabilities & FOLLOW_TARGET_VEL
                else None
            )
        if lat_e7 == 0 and lon_e7 == 0:
            self.rejected["target_lat_lon_zero"] += 1
            return []
        lat, lon = lat_e7 * 1e-7, lon_e7 * 1e-7
        if not _finite(lat, lon, alt, *(vel_ned or ())) or abs(lat) > 90.0 or abs(lon) > 180.0:
            self.rejected["target_nonfinite"] += 1
            return []
        lo_m, hi_m = TARGET_ALT_RANGE_M
        if not lo_m <= alt <= hi_m or any(abs(v) > TARGET_MAX_SPEED_M_S for v in vel_ned or ()):
            self.rejected["target_implausible"] += 1
            return []
        stamp_ms = int(msg.time_boot_ms if mtype == "GLOBAL_POSITION_INT" else msg.timestamp)
        if self._target_repeat(stamp_ms, lat_e7, lon_e7, alt):
            return []
        pos = self.frame.to_enu(lat, lon, alt)
        vel = None if vel_ned is None else ned_to_enu(vel_ned)
        # The target's own stamps come from another clock: its arrival, in vehicle time, is used;
        # they only tell a duplicated or reordered packet (``_target_repeat``).
        return [TargetSample(t_s=self.clock.now(mono_s), pos_enu_m=pos, vel_enu_m_s=vel)]

    def _target_repeat(self, stamp_ms: int, lat_e7: int, lon_e7: int, alt_m: float) -> bool:
        """True (counted) for a duplicated packet (the last one taken, bit for bit) or one
        stamped up to ``TARGET_REORDER_WINDOW_S`` behind it (a 0 stamp, a source without a
        clock, is never judged). Arrival stamps would make both fresh samples for the filter."""
        last = self._target_last
        if last is not None and stamp_ms != 0:
            if (stamp_ms, lat_e7, lon_e7, alt_m) == last:
                self.rejected["target_duplicate"] += 1
                return True
            if last[0] - TARGET_REORDER_WINDOW_S * 1000.0 < stamp_ms < last[0]:
                self.rejected["target_reordered"] += 1
                return True
        self._target_last = (stamp_ms, lat_e7, lon_e7, alt_m)
        return False
