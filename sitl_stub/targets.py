"""Scripted ground-target motion (issue 5, "Targets and scenarios"; paper §4.2 eq. 4.1).

Each script is a deterministic function of time: a path parametrised by arc length (line,
circle, or a road of waypoints whose corners are rounded by circular arcs) travelled with a
speed profile (constant or stop-and-go), a seeded random walk (Ornstein-Uhlenbeck speed and
heading), or a 3D path (eq. 4.1 with a vertical motion, like the paper's Figure 25).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sitl_stub.scenario import MotionSpec, Teleport
from sitl_stub.wind import OUProcess

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TargetTruth:
    """True target state: ENU position (m), ENU velocity (m/s), heading from East CCW (rad)."""

    t_s: float
    pos_enu_m: FloatArray
    vel_enu_m_s: FloatArray
    heading_rad: float


@dataclass(frozen=True)
class _Line:
    p0: tuple[float, float]
    heading_rad: float
    length_m: float

    def at(self, s: float) -> tuple[float, float, float]:
        c, d = math.cos(self.heading_rad), math.sin(self.heading_rad)
        return self.p0[0] + c * s, self.p0[1] + d * s, self.heading_rad


@dataclass(frozen=True)
class _Arc:
    centre: tuple[float, float]
    radius_m: float
    start_angle_rad: float  # polar angle of the start point about the centre
    sweep_rad: float  # signed: > 0 counter-clockwise (left turn)

    @property
    def length_m(self) -> float:
        return self.radius_m * abs(self.sweep_rad)

    def at(self, s: float) -> tuple[float, float, float]:
        sign = 1.0 if self.sweep_rad > 0 else -1.0
        beta = self.start_angle_rad + sign * s / self.radius_m
        x = self.centre[0] + self.radius_m * math.cos(beta)
        y = self.centre[1] + self.radius_m * math.sin(beta)
        return x, y, beta + sign * 0.5 * math.pi


class Road:
    """Polyline through waypoints, corners rounded with radius ``corner_radius_m`` (0: sharp).

    With ``loop`` the road closes back to the first point and starts halfway along the first
    leg, so that every corner (also the first) is rounded.
    """

    def __init__(
        self, points: tuple[tuple[float, float], ...], corner_radius_m: float, loop: bool
    ) -> None:
        pts = [np.asarray(p, dtype=float) for p in points]
        if len(pts) < 2:
            raise ValueError(f"a road needs >= 2 waypoints, got {len(pts)}")
        if loop:
            if len(pts) < 3:
                raise ValueError("a looped road needs >= 3 waypoints")
            mid = 0.5 * (pts[0] + pts[1])
            pts = [mid, *pts[1:], pts[0], mid]
        self.loop = loop
        self.segments: list[_Line | _Arc] = []
        cursor = pts[0]
        for i in range(1, len(pts)):
            a, b = pts[i - 1], pts[i]
            d_in = (b - a) / np.linalg.norm(b - a)
            end_trim = 0.0
            arc = None
            if i + 1 < len(pts) and corner_radius_m > 0.0:
                c = pts[i + 1]
                d_out = (c - b) / np.linalg.norm(c - b)
                turn = math.atan2(d_in[0] * d_out[1] - d_in[1] * d_out[0], float(d_in @ d_out))
                if abs(turn) > 1e-9:
                    if abs(turn) > math.radians(175.0):
                        raise ValueError(
                            f"corner at waypoint {i} turns back ({math.degrees(turn):.1f} deg)"
                        )
                    end_trim = corner_radius_m * math.tan(0.5 * abs(turn))
                    sign = 1.0 if turn > 0 else -1.0
                    t_in = b - d_in * end_trim
                    normal = sign * np.array([-d_in[1], d_in[0]])
                    centre = t_in + corner_radius_m * normal
                    start = math.atan2(t_in[1] - centre[1], t_in[0] - centre[0])
                    arc = _Arc((float(centre[0]), float(centre[1])), corner_radius_m, start, turn)
            length = float(np.linalg.norm(b - cursor)) - end_trim
            if length < -1e-6:
                raise ValueError(
                    f"leg {i - 1}->{i} is too short for corner_radius_m = {corner_radius_m:g}"
                )
            heading = math.atan2(float(d_in[1]), float(d_in[0]))
            self.segments.append(
                _Line((float(cursor[0]), float(cursor[1])), heading, max(0.0, length))
            )
            if arc is not None:
                self.segments.append(arc)
                cursor = b + (pts[i + 1] - b) / np.linalg.norm(pts[i + 1] - b) * end_trim
            else:
                cursor = b
        self._ends = list(np.cumsum([seg.length_m for seg in self.segments]))
        self.length_m = float(self._ends[-1])

    def at(self, s: float) -> tuple[float, float, float]:
        """(east_m, north_m, heading_rad) at arc length ``s`` (clipped, or wrapped if looped)."""
        s = s % self.length_m if self.loop else min(max(s, 0.0), self.length_m)
        i = min(bisect.bisect_right(self._ends, s), len(self.segments) - 1)
        start = self._ends[i - 1] if i > 0 else 0.0
        return self.segments[i].at(s - start)


def stop_and_go_profile(
    t_s: float, speed_m_s: float, go_s: float, stop_s: float, accel_m_s2: float
) -> tuple[float, float]:
    """(distance_m, speed_m_s) of a periodic trapezoid: accelerate, cruise go_s, brake, stop."""
    ta = speed_m_s / accel_m_s2
    da = 0.5 * speed_m_s * ta
    period = 2.0 * ta + go_s + stop_s
    per_cycle = 2.0 * da + speed_m_s * go_s
    n, tau = divmod(t_s, period)
    base = n * per_cycle
    if tau < ta:
        return base + 0.5 * accel_m_s2 * tau**2, accel_m_s2 * tau
    tau -= ta
    if tau < go_s:
        return base + da + speed_m_s * tau, speed_m_s
    tau -= go_s
    if tau < ta:
        return base + da + speed_m_s * go_s + speed_m_s * tau - 0.5 * accel_m_s2 * tau**2, (
            speed_m_s - accel_m_s2 * tau
        )
    return base + per_cycle, 0.0


class _RandomWalk:
    """OU speed (clipped at 0) and OU heading about the mean, integrated on a fixed grid."""

    def __init__(self, spec: MotionSpec, rng: np.random.Generator) -> None:
        speed_rng, heading_rng = rng.spawn(2)
        self.dt_s = 0.1
        self.speed = OUProcess(
            np.array([spec.speed_m_s]), spec.speed_std_m_s, spec.speed_tau_s, speed_rng, self.dt_s
        )
        self.heading = OUProcess(
            np.array([math.radians(spec.heading_deg)]),
            math.radians(spec.heading_std_deg),
            spec.heading_tau_s,
            heading_rng,
            self.dt_s,
        )
        self._pos = np.array([[spec.start_enu_m[0], spec.start_enu_m[1]]])
        self._vel = np.zeros((0, 2))

    def _grid(self, n: int) -> tuple[FloatArray, FloatArray]:
        if self._pos.shape[0] < n:
            m = max(n, 2 * self._pos.shape[0])
            v = np.clip(self.speed.grid_values(m)[:, 0], 0.0, None)
            h = self.heading.grid_values(m)[:, 0]
            self._vel = np.column_stack([v * np.cos(h), v * np.sin(h)])
            # Trapezoid rule on the grid velocities: position and velocity stay consistent.
            steps = 0.5 * self.dt_s * (self._vel[1:] + self._vel[:-1])
            self._pos = np.vstack([self._pos[:1], self._pos[:1] + np.cumsum(steps, axis=0)])
        return self._pos, self._vel

    def at(self, t_s: float) -> tuple[FloatArray, FloatArray]:
        k = int(t_s // self.dt_s)
        frac = t_s / self.dt_s - k
        pos, vel = self._grid(k + 2)
        v = (1.0 - frac) * vel[k] + frac * vel[k + 1]
        # Exact integral of the linearly interpolated velocity from grid point k.
        p = pos[k] + self.dt_s * (frac * vel[k] + 0.5 * frac**2 * (vel[k + 1] - vel[k]))
        return p, v


class TargetMotion:
    """``truth(t_s)``: the scripted target state at simulated time ``t_s`` >= 0."""

    def __init__(
        self,
        spec: MotionSpec,
        rng: np.random.Generator,
        teleports: Sequence[Teleport] = (),
    ) -> None:
        self.spec = spec
        self._teleports = tuple(teleports)
        self._start = np.array(spec.start_enu_m, dtype=float)
        self._heading0 = math.radians(spec.heading_deg)
        self._road: Road | None = None
        if spec.waypoints_en_m:
            self._road = Road(spec.waypoints_en_m, spec.corner_radius_m, spec.loop)
        self._walk = _RandomWalk(spec, rng) if spec.kind == "random" else None

    def _along(self, s: float, speed: float) -> tuple[FloatArray, FloatArray, float]:
        """Position/velocity/heading after ``s`` metres on the road or the straight line."""
        if self._road is not None:
            e, n, h = self._road.at(s)
            if not self._road.loop and s >= self._road.length_m:
                speed = 0.0
            pos = np.array([e, n, self._start[2]])
        else:
            h = self._heading0
            pos = self._start + s * np.array([math.cos(h), math.sin(h), 0.0])
        return pos, speed * np.array([math.cos(h), math.sin(h), 0.0]), h

    def _circle(self, t_s: float) -> tuple[FloatArray, FloatArray, float]:
        v, w = self.spec.speed_m_s, math.radians(self.spec.turn_rate_deg_s)
        h0 = self._heading0
        if w == 0.0:
            return self._along(v * t_s, v)
        h = h0 + w * t_s
        d = np.array([math.sin(h) - math.sin(h0), math.cos(h0) - math.cos(h), 0.0]) * (v / w)
        return self._start + d, v * np.array([math.cos(h), math.sin(h), 0.0]), h

    def truth(self, t_s: float) -> TargetTruth:
        if not (math.isfinite(t_s) and t_s >= 0.0):
            raise ValueError(f"t_s must be finite and >= 0, got {t_s!r}")
        spec = self.spec
        kind = spec.kind
        if kind == "stationary":
            pos, vel, h = self._start.copy(), np.zeros(3), self._heading0
        elif kind in ("straight", "waypoints"):
            pos, vel, h = self._along(spec.speed_m_s * t_s, spec.speed_m_s)
        elif kind == "turn":
            pos, vel, h = self._circle(t_s)
        elif kind == "stop_and_go":
            s, v = stop_and_go_profile(t_s, spec.speed_m_s, spec.go_s, spec.stop_s, spec.accel_m_s2)
            pos, vel, h = self._along(s, v)
        elif kind == "random":
            assert self._walk is not None
            p2, v2 = self._walk.at(t_s)
            pos = np.array([p2[0], p2[1], self._start[2]])
            vel = np.array([v2[0], v2[1], 0.0])
            h = math.atan2(v2[1], v2[0]) if float(np.hypot(*v2)) > 1e-9 else self._heading0
        elif kind == "path3d":
            pos, vel, h = self._circle(t_s)
            omega = 2.0 * math.pi / spec.climb_period_s
            pos[2] += spec.climb_rate_m_s * t_s + spec.climb_amplitude_m * math.sin(omega * t_s)
            vel[2] = spec.climb_rate_m_s + spec.climb_amplitude_m * omega * math.cos(omega * t_s)
        else:
            raise ValueError(f"spec.kind must be one of the motion kinds, got {kind!r}")
        h = math.atan2(math.sin(h), math.cos(h))
        for jump in self._teleports:
            if t_s >= jump.t_s:
                pos = pos + np.array([jump.east_m, jump.north_m, 0.0])
        return TargetTruth(t_s=t_s, pos_enu_m=pos, vel_enu_m_s=vel, heading_rad=h)
