"""Simulation loop: physics at physics_rate_hz in simulated time, autopilots, link, target, truth.

:class:`Simulation` is the whole simulator without sockets or clocks (tests drive it directly,
feeding frames with :meth:`Simulation.deliver` and reading :meth:`Simulation.step`'s output).
:class:`Runner` adds the endpoints and the pacing: ``speed`` N runs simulated time N times
faster than the wall clock, ``None`` as fast as possible. Deterministic for the scenario seed
(wall-clock pacing only decides *when* a received frame is applied, at a physics-step boundary).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sitl_stub.autopilot.ardupilot import ArduPlane
from sitl_stub.autopilot.common import Autopilot, Demand
from sitl_stub.autopilot.px4 import Px4
from sitl_stub.autopilot.wgs84 import LocalFrame
from sitl_stub.faults import BadFields, EventSchedule, LinkFaults, VehicleFaults
from sitl_stub.mav import MAV, Link, open_endpoint, wait_readable
from sitl_stub.nav import (
    attitude_rates_flu,
    bank_for_turn_rate,
    climb_pitch_rad,
    max_coordinated_bank_rad,
    turn_rate_of_body_rates,
)
from sitl_stub.scenario import Scenario, VehicleSpec, component_rng
from sitl_stub.target_feed import TargetFeed, TargetReport
from sitl_stub.targets import TargetMotion, TargetTruth
from sitl_stub.truth import TruthLog
from sitl_stub.vehicles import HaleVehicle, MaleVehicle, VehicleTruth, make_vehicle, wrap_pi

# The target's own clock starts 1000 s before the vehicle's: a companion must not mix the two.
TARGET_CLOCK_OFFSET_S = 1000.0


def make_autopilot(spec: VehicleSpec, frame: LocalFrame, physics_rate_hz: float) -> Autopilot:
    if spec.profile == "ardupilot":
        return ArduPlane(spec, frame, physics_rate_hz)
    if spec.profile == "px4":
        return Px4(spec, frame, physics_rate_hz)
    raise ValueError(f"profile must be 'ardupilot' or 'px4', got {spec.profile!r}")


def actuate(
    vehicle: HaleVehicle | MaleVehicle,
    truth: VehicleTruth,
    demand: Demand,
    dt_s: float,
    wind_enu_m_s: np.ndarray,
) -> None:
    """Map an autopilot demand onto the model's input (bank for HALE, body rates for MALE)."""
    rates_frd = demand.rates_frd_rad_s
    if isinstance(vehicle, HaleVehicle):
        if rates_frd is not None:
            flu = np.array([rates_frd[0], -rates_frd[1], -rates_frd[2]])
            bank = bank_for_turn_rate(turn_rate_of_body_rates(truth, flu), truth.airspeed_m_s)
        else:
            bank = demand.bank_rad
        vehicle.step(dt_s, wind_enu_m_s, bank_cmd_rad=bank)
    else:
        if rates_frd is not None:
            flu = np.array([rates_frd[0], -rates_frd[1], -rates_frd[2]])
        else:
            spec = vehicle.spec
            cap = max_coordinated_bank_rad(
                spec.airspeed_m_s, spec.max_turn_rate_rad_s, spec.body_rate_limits_rad_s
            )
            bank = max(-cap, min(cap, demand.bank_rad))
            pitch = demand.pitch_rad
            if demand.altitude_m is not None:
                pitch = climb_pitch_rad(truth, demand.altitude_m)
            flu = attitude_rates_flu(truth, bank, pitch)
        vehicle.step(dt_s, wind_enu_m_s, body_rates_cmd_flu_rad_s=flu)


@dataclass
class VehicleRun:
    """One aircraft: its model, autopilot, link and fault filter."""

    spec: VehicleSpec
    vehicle: HaleVehicle | MaleVehicle
    autopilot: Autopilot
    link: Link
    faults: LinkFaults
    events: EventSchedule
    truth: VehicleTruth
    vehicle_faults: VehicleFaults
    inbox: list[Any] = field(default_factory=list)


class Simulation:
    """Everything but sockets and clocks. ``step()`` advances one physics step."""

    def __init__(
        self,
        scenario: Scenario,
        truth_path: str | Path | None = None,
        truth_rate_hz: float = 10.0,
    ) -> None:
        if not (math.isfinite(truth_rate_hz) and truth_rate_hz > 0.0):
            raise ValueError(f"truth_rate_hz must be finite and > 0, got {truth_rate_hz!r}")
        self.scenario = scenario
        self.dt_s = 1.0 / scenario.physics_rate_hz
        self.step_index = 0
        origin = scenario.origin
        self.frame = LocalFrame(origin.lat_deg, origin.lon_deg, origin.alt_m)
        seed = scenario.seed
        self.wind = _make_wind(scenario, seed)
        self.vehicles: list[VehicleRun] = []
        for spec in scenario.vehicles:
            vehicle = make_vehicle(spec)
            self.vehicles.append(
                VehicleRun(
                    spec=spec,
                    vehicle=vehicle,
                    autopilot=make_autopilot(spec, self.frame, scenario.physics_rate_hz),
                    link=Link(sysid=spec.sysid, compid=MAV.MAV_COMP_ID_AUTOPILOT1),
                    faults=LinkFaults(scenario.faults, component_rng(seed, "link", spec.sysid)),
                    events=EventSchedule(scenario.faults, spec.sysid),
                    truth=vehicle.truth(),
                    vehicle_faults=VehicleFaults(scenario.faults, spec.sysid),
                )
            )
        self.target_motion: TargetMotion | None = None
        self.feed: TargetFeed | None = None
        self._target_link: Link | None = None
        if scenario.target is not None:
            tspec = scenario.target
            self.target_motion = TargetMotion(
                tspec.motion,
                component_rng(seed, "target_motion"),
                scenario.faults.target_teleports,
            )
            self.feed = TargetFeed(
                tspec, scenario.faults, component_rng(seed, "target_feed"), self.target_motion
            )
            self._target_link = Link(sysid=tspec.sysid, compid=tspec.compid)
        self._next_target_hb_s = 0.0
        self.bad_fields = BadFields(scenario.faults)
        self._wind_next: np.ndarray | None = None  # wind at the end of the last step
        self._truth_log: TruthLog | None = None
        if truth_path is not None:
            self.open_truth(truth_path)
        self._truth_every = max(1, round(scenario.physics_rate_hz / truth_rate_hz))
        self.targets_sent = 0

    def open_truth(self, path: str | Path) -> None:
        """Start the truth CSV at ``path`` (replacing a file there)."""
        self._truth_log = TruthLog(path, self.scenario.origin)

    @property
    def t_s(self) -> float:
        return self.step_index * self.dt_s

    def vehicle(self, sysid: int) -> VehicleRun:
        for run in self.vehicles:
            if run.spec.sysid == sysid:
                return run
        raise ValueError(f"no vehicle with sysid {sysid!r}")

    def deliver(self, sysid: int, data: bytes, stream: object = None) -> None:
        """Bytes that arrived on vehicle ``sysid``'s link; applied at the next step."""
        run = self.vehicle(sysid)
        run.inbox.extend(run.link.decode(data, (-1, stream)))

    def target_truth(self) -> TargetTruth | None:
        return None if self.target_motion is None else self.target_motion.truth(self.t_s)

    def step(self) -> dict[int, list[bytes]]:
        """Advance one physics step; frames to send, per vehicle sysid (target frames included)."""
        t0 = self.t_s
        wind = self._wind_next if self._wind_next is not None else self.wind(t0)
        for run in self.vehicles:
            ap = run.autopilot
            if isinstance(run.vehicle, HaleVehicle):
                run.vehicle.set_faults(run.vehicle_faults.active(t0))
            if run.inbox:
                msgs, run.inbox = run.inbox, []
                msgs = run.vehicle_faults.incoming(t0, msgs)
                if run.faults.incoming(t0, len(msgs)):
                    for msg in msgs:
                        try:
                            ap.handle(msg, t0, run.truth)
                        except Exception:  # a message the handlers did not foresee: never fatal
                            ap.counters["internal_errors"] += 1
            modes, reboot = run.events.due(t0)
            for mode in modes:
                ap.pilot_mode(mode, t0, run.truth)
            if reboot:
                ap.reboot(t0, run.truth)
            demand = ap.update(t0, run.truth, self.dt_s)
            actuate(run.vehicle, run.truth, demand, self.dt_s, wind)
        self.step_index += 1
        t1 = self.t_s
        wind1 = self._wind_next = self.wind(t1)
        out: dict[int, list[bytes]] = {}
        target_frames = self._target_frames(t1)
        for run in self.vehicles:
            run.truth = run.vehicle.truth()
            ap = run.autopilot
            ap.telemetry(t1, run.truth, wind1)
            msgs = self.bad_fields.inject(t1, run.vehicle_faults.outgoing(t1, ap.drain()))
            frames = [run.link.pack(m) for m in msgs]
            frames = run.faults.outgoing(t1, frames) if frames else frames
            out[run.spec.sysid] = frames + target_frames
        if self._truth_log is not None and self.step_index % self._truth_every == 0:
            tgt = self.target_truth()
            for run in self.vehicles:
                ap = run.autopilot
                self._truth_log.write(
                    t1, run.spec.sysid, run.truth, ap.mode, ap.armed, tgt, ap.last_command
                )
        return out

    def _target_frames(self, t_s: float) -> list[bytes]:
        if self.feed is None or self._target_link is None:
            return []
        link = self._target_link
        frames: list[bytes] = []
        if t_s >= self._next_target_hb_s:
            self._next_target_hb_s = t_s + 1.0
            hb = MAV.MAVLink_heartbeat_message(
                MAV.MAV_TYPE_GROUND_ROVER, MAV.MAV_AUTOPILOT_INVALID, 0, 0, MAV.MAV_STATE_ACTIVE, 3
            )
            frames.append(link.pack(hb))
        for report in self.feed.due(t_s):
            for msg in self.bad_fields.inject(t_s, [self._target_message(report)]):
                frames.append(link.pack(msg))
            self.targets_sent += 1
        return frames

    def _target_message(self, report: TargetReport) -> Any:
        p, v = report.pos_enu_m, report.vel_enu_m_s
        lat, lon, alt = self.frame.to_geodetic(float(p[0]), float(p[1]), float(p[2]))
        t_ms = int((report.t_meas_s + TARGET_CLOCK_OFFSET_S) * 1000.0)
        assert self.scenario.target is not None
        if self.scenario.target.message == "follow_target":
            return MAV.MAVLink_follow_target_message(
                t_ms,
                0b11,
                round(lat * 1e7),
                round(lon * 1e7),
                alt,
                [float(v[1]), float(v[0]), -float(v[2])],
                [0.0] * 3,
                [1.0, 0.0, 0.0, 0.0],
                [0.0] * 3,
                [0.0] * 3,
                0,
            )
        course = wrap_pi(0.5 * math.pi - math.atan2(float(v[1]), float(v[0])))
        hdg = (
            65535
            if math.hypot(float(v[0]), float(v[1])) < 0.1
            else round(math.degrees(course) * 100.0) % 36000
        )
        return MAV.MAVLink_global_position_int_message(
            t_ms,
            round(lat * 1e7),
            round(lon * 1e7),
            round(alt * 1000.0),
            round((alt - self.frame.alt_m) * 1000.0),
            round(float(v[1]) * 100.0),
            round(float(v[0]) * 100.0),
            round(-float(v[2]) * 100.0),
            hdg,
        )

    def counters(self) -> dict[int, dict[str, int]]:
        """Per vehicle: link and autopilot counters (bad input, drops, duplicates)."""
        out: dict[int, dict[str, int]] = {}
        for run in self.vehicles:
            c = dict(run.autopilot.counters)
            lc = run.link.counters
            c.update(
                bad_frames=lc.bad_frames,
                messages_in=lc.messages_in,
                packets_out=lc.packets_out,
                dropped_in=run.faults.dropped_in,
                dropped_out=run.faults.dropped_out,
                duplicated=run.faults.duplicated,
                reordered=run.faults.reordered,
            )
            out[run.spec.sysid] = c
        return out

    def close(self) -> None:
        if self._truth_log is not None:
            self._truth_log.close()
            self._truth_log = None


def _make_wind(scenario: Scenario, seed: int) -> Callable[[float], np.ndarray]:
    from sitl_stub.wind import Wind

    wind = Wind(scenario.wind, component_rng(seed, "wind"))
    return wind.sample


class Runner:
    """A :class:`Simulation` on real sockets, paced against the wall clock."""

    def __init__(
        self,
        scenario: Scenario,
        *,
        speed: float | None = 1.0,
        masters: Sequence[str] = (),
        outs: Sequence[str] = (),
        truth_path: str | Path | None = None,
        truth_rate_hz: float = 10.0,
    ) -> None:
        if speed is not None and not (math.isfinite(speed) and speed > 0.0):
            raise ValueError(f"speed must be > 0 or None (max), got {speed!r}")
        if len(masters) > len(scenario.vehicles):
            raise ValueError(
                f"masters: {len(masters)} endpoints given for {len(scenario.vehicles)} vehicle(s)"
            )
        self.sim = Simulation(scenario, None, truth_rate_hz)
        self.speed = speed
        self.slips = 0
        self._stop = False
        try:
            for index, run in enumerate(self.sim.vehicles):
                master = masters[index] if index < len(masters) else run.spec.endpoint
                run.link.endpoints.append(open_endpoint(master, "master"))
                for out in outs:
                    run.link.endpoints.append(open_endpoint(out, "out"))
            # Last: a run refused above leaves an earlier truth file as it was.
            if truth_path is not None:
                self.sim.open_truth(truth_path)
        except Exception:
            self.close()
            raise

    def describe(self) -> list[str]:
        return [
            f"vehicle {run.spec.sysid} ({run.spec.profile}/{run.spec.model}): "
            + ", ".join(ep.describe() for ep in run.link.endpoints)
            for run in self.sim.vehicles
        ]

    def stop(self) -> None:
        """Ask the loop to end after the current step (safe from a signal handler)."""
        self._stop = True

    def run(self, duration_s: float | None = None) -> float:
        """Run until ``duration_s`` of simulated time (default: the scenario's) or stop()."""
        sim = self.sim
        end_s = sim.scenario.duration_s if duration_s is None else duration_s
        n_steps = math.ceil(end_s / sim.dt_s - 1e-9)
        start = wall0 = time.monotonic()
        while sim.step_index < n_steps and not self._stop:
            for run in sim.vehicles:
                run.inbox.extend(run.link.poll())
            frames = sim.step()
            for run in sim.vehicles:
                for frame in frames.get(run.spec.sysid, ()):
                    run.link.send_bytes(frame)
            if self.speed is None:
                continue
            deadline = wall0 + sim.t_s / self.speed
            if time.monotonic() - deadline > 0.5:
                # Far behind (a loaded machine): slip the schedule instead of bursting to catch up.
                wall0 = time.monotonic() - sim.t_s / self.speed
                self.slips += 1
            while not self._stop:
                wait_s = deadline - time.monotonic()
                if wait_s <= 0.0:
                    break
                # Asked each time: TCP clients come and go (a new client's commands wake us too).
                wait_readable([s for r in sim.vehicles for s in r.link.sockets()], wait_s)
                for run in sim.vehicles:  # decode now; applied at the next step boundary
                    run.inbox.extend(run.link.poll())
        return time.monotonic() - start

    def close(self) -> None:
        for run in self.sim.vehicles:
            run.link.close()
        self.sim.close()
