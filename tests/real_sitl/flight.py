"""One real-firmware flight: the daemon, a scripted target on its own link, and the score.

The target is a path in the autopilot's own time (its time_boot_ms as the pilot link sees it,
so a ``--speedup`` SITL drives it at the right rate), published as GLOBAL_POSITION_INT from
system 2 at 5 Hz. The score comes from the autopilot's own GLOBAL_POSITION_INT and VFR_HUD on
the pilot link, never from the daemon's view.
"""

from __future__ import annotations

import contextlib
import csv
import itertools
import math
import os
import select
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
import yaml
from pymavlink import mavutil

from tests.real_sitl.firmware import Pilot, process

REPO = Path(__file__).resolve().parents[2]
TARGET_SYSID = 2


# ------------------------------------------------------------------------------------------
# Scripted targets: ENU metres from home as a function of seconds since the engagement.


@dataclass(frozen=True)
class Polyline:
    """Constant speed along straight legs through ``points_en_m``; ``turn_radius_m`` > 0
    rounds a 180-degree reversal (a U-turn) into a half circle of that radius."""

    points_en_m: tuple[tuple[float, float], ...]
    speed_m_s: float
    start_delay_s: float = 0.0

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        s = max(0.0, t_s - self.start_delay_s) * self.speed_m_s
        pts = [np.array(p, dtype=float) for p in self.points_en_m]
        for a, b in itertools.pairwise(pts):
            leg = float(np.linalg.norm(b - a))
            if s <= leg or b is pts[-1]:
                u = (b - a) / leg
                moving = s <= leg and t_s >= self.start_delay_s
                p = a + min(s, leg) * u
                return p, (u * self.speed_m_s if moving else np.zeros(2))
            s -= leg
        return pts[-1], np.zeros(2)


def u_turn_road(speed_m_s: float, north_m: float = 700.0, turn_radius_m: float = 12.0) -> Polyline:
    """East 900 m, a U-turn on a half circle of ``turn_radius_m`` (0.3 g at 6 m/s), back west."""
    n, r = north_m, turn_radius_m
    arc = tuple(
        (600.0 + r * math.sin(math.pi * k / 12), n + r - r * math.cos(math.pi * k / 12))
        for k in range(1, 12)
    )
    return Polyline(
        ((-300.0, n), (600.0, n), *arc, (600.0, n + 2 * r), (-400.0, n + 2 * r)), speed_m_s
    )


def _rounded(points: list[tuple[float, float]], radius_m: float) -> tuple[tuple[float, float], ...]:
    """The polyline with each corner replaced by an arc of ``radius_m`` (12 chords), as a road
    vehicle turns: its velocity turns over seconds, not at once."""
    out = [points[0]]
    for p0, p1, p2 in zip(points, points[1:], points[2:], strict=False):
        a, b, c = (np.array(q, dtype=float) for q in (p0, p1, p2))
        u, w = (b - a) / np.linalg.norm(b - a), (c - b) / np.linalg.norm(c - b)
        turn = math.atan2(u[0] * w[1] - u[1] * w[0], float(u @ w))
        cut = radius_m * math.tan(abs(turn) / 2.0)
        start = b - cut * u
        left = np.array([-u[1], u[0]]) * math.copysign(1.0, turn)
        centre = start + radius_m * left
        h0 = math.atan2(start[1] - centre[1], start[0] - centre[0])
        for k in range(13):
            h = h0 + turn * k / 12
            out.append((centre[0] + radius_m * math.cos(h), centre[1] + radius_m * math.sin(h)))
    out.append(points[-1])
    return tuple(out)


def convoy_corners(
    speed_m_s: float, north_m: float = 700.0, turn_radius_m: float = 15.0
) -> Polyline:
    """A road with three right-angle corners, each rounded to ``turn_radius_m``."""
    n = north_m
    pts = [(-300.0, n), (300.0, n), (300.0, n + 500.0), (-200.0, n + 500.0), (-200.0, n + 1100.0)]
    return Polyline(_rounded(pts, turn_radius_m), speed_m_s)


def still(north_m: float = 700.0) -> Polyline:
    return Polyline(((0.0, north_m), (0.0, north_m + 1.0)), 0.0)


# ------------------------------------------------------------------------------------------


@dataclass
class Record:
    """The autopilot's own telemetry during the flight (vehicle time, ENU from home)."""

    t_s: list[float] = field(default_factory=list)
    pos: list[tuple[float, float, float]] = field(default_factory=list)
    tgt: list[tuple[float, float]] = field(default_factory=list)
    mode: list[int] = field(default_factory=list)
    airspeed_t_s: list[float] = field(default_factory=list)
    airspeed_m_s: list[float] = field(default_factory=list)
    engaged_t_s: float | None = None
    # the firmware's own airspeed in its own mode before the engagement (its real trim)
    airspeed_before_m_s: list[float] = field(default_factory=list)

    @property
    def own_airspeed_m_s(self) -> float:
        """Median airspeed the autopilot flew on its own before the engagement."""
        return float(np.median(self.airspeed_before_m_s[-50:]))

    def save(self, path: Path) -> None:
        """The whole record as JSON, for re-scoring and the stub's fidelity table."""
        import dataclasses
        import json

        path.write_text(json.dumps(dataclasses.asdict(self)))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.array(self.t_s), np.array(self.pos), np.array(self.tgt)


def daemon_config(base: str, daemon_link: str, target_port: int, **over: dict[str, Any]) -> dict:
    cfg = yaml.safe_load((REPO / "configs" / base).read_text())
    cfg["link"]["autopilot"] = daemon_link
    cfg.setdefault("target", {})
    cfg["target"].update(
        source="global_position_int", sysid=TARGET_SYSID, link=f"udpin:127.0.0.1:{target_port}"
    )
    for section, values in over.items():
        cfg.setdefault(section, {}).update(values)
    return cfg


@contextlib.contextmanager
def daemon(workdir: Path, cfg: dict[str, Any]) -> Iterator[subprocess.Popen[bytes]]:
    path = workdir / "companion.yaml"
    path.write_text(yaml.safe_dump(cfg))
    cmd = [
        sys.executable,
        "-m",
        "companion.app.cli",
        "run",
        "--config",
        str(path),
        "--log-dir",
        str(workdir / "log"),
    ]
    with process(cmd, REPO, workdir / "daemon.log") as proc:
        yield proc


class LinkCut:
    """A UDP relay on 127.0.0.1 between the autopilot (which sends to ``port``) and the daemon
    that drops every datagram, both ways, while ``cut`` is set: a telemetry link's dropout.
    ``dropped`` counts them."""

    def __init__(self) -> None:
        self._outer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._outer.bind(("127.0.0.1", 0))
        self.port: int = self._outer.getsockname()[1]
        self._inner = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # Non-blocking: a send can consume the ICMP error that made select call a socket
        # readable, and a blocking read would then wait for ever.
        self._outer.setblocking(False)
        self._inner.setblocking(False)
        self.cut = False
        self.dropped = 0
        self._autopilot: tuple[str, int] | None = None  # its address, once it has sent
        self._stop = threading.Event()

    def setter(self, cut: bool) -> Callable[[], None]:
        """An event for :func:`fly`: cut the link, or restore it."""
        return lambda: setattr(self, "cut", cut)

    @contextlib.contextmanager
    def relaying(self, daemon_port: int) -> Iterator[LinkCut]:
        """Relay to the daemon listening on ``daemon_port`` until exit, then close."""
        self._inner.connect(("127.0.0.1", daemon_port))
        thread = threading.Thread(target=self._run, daemon=True)
        thread.start()
        try:
            yield self
        finally:
            self._stop.set()
            thread.join(5.0)
            self._outer.close()
            self._inner.close()

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._outer, self._inner], [], [], 0.1)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65536)
                except OSError:  # nothing after all, or ICMP unreachable (no daemon yet)
                    continue
                if sock is self._outer:
                    self._autopilot = addr
                if self.cut:
                    self.dropped += 1
                elif sock is self._outer:
                    with contextlib.suppress(OSError):
                        self._inner.send(data)
                elif self._autopilot is not None:
                    with contextlib.suppress(OSError):  # a full buffer: lost, as on a radio
                        self._outer.sendto(data, self._autopilot)


def fly(
    pilot: Pilot,
    target: Polyline,
    target_port: int,
    *,
    engage: Callable[[], None],
    engage_mode: int,
    duration_s: float,
    daemon_proc: subprocess.Popen[bytes],
    engage_after_s: float = 10.0,
    events: dict[float, Callable[[], None]] | None = None,
    wall_limit_s: float = 1800.0,
) -> Record:
    """Publish the target, engage as the pilot after ``engage_after_s`` of vehicle time, and
    record ``duration_s`` of vehicle time after the engagement; ``events`` run at vehicle
    seconds after the engagement (e.g. a pilot mode change)."""
    assert pilot.last is not None
    home = pilot.last.get("HOME_POSITION")
    gpi = pilot.last["GLOBAL_POSITION_INT"]
    if home is not None:
        lat0, lon0, alt0 = home.latitude * 1e-7, home.longitude * 1e-7, home.altitude * 1e-3
    else:
        lat0, lon0 = gpi.lat * 1e-7, gpi.lon * 1e-7
        alt0 = (gpi.alt - gpi.relative_alt) * 1e-3
    tgt_link = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{target_port}", source_system=TARGET_SYSID, source_component=1
    )
    tgt_link.mav.WIRE_PROTOCOL_VERSION = "2.0"
    rec = Record()
    t0 = pilot.time_boot_s()
    assert t0 is not None
    engage_at = t0 + engage_after_s
    pending = dict(sorted((events or {}).items()))
    last_pub = -math.inf
    last_engage_try = -math.inf
    wall_end = time.monotonic() + wall_limit_s

    def on_msg(m: Any) -> None:
        kind = m.get_type()
        if kind == "GLOBAL_POSITION_INT" and rec.engaged_t_s is not None:
            t = m.time_boot_ms / 1000.0
            e, n, u = pymap3d.geodetic2enu(
                m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3, lat0, lon0, alt0
            )
            p, _ = target.at(t - rec.engaged_t_s)
            rec.t_s.append(t)
            rec.pos.append((float(e), float(n), float(u)))
            rec.tgt.append((float(p[0]), float(p[1])))
            rec.mode.append(pilot.mode() or -1)
        elif kind == "VFR_HUD" and rec.engaged_t_s is None:
            rec.airspeed_before_m_s.append(float(m.airspeed))
        elif kind == "VFR_HUD" and rec.engaged_t_s is not None:
            t = pilot.time_boot_s()
            if t is not None:
                rec.airspeed_t_s.append(t)
                rec.airspeed_m_s.append(float(m.airspeed))

    while time.monotonic() < wall_end:
        if daemon_proc.poll() is not None:
            raise AssertionError(f"the daemon exited with {daemon_proc.returncode}")
        pilot.pump(0.02, on_msg)
        t = pilot.time_boot_s()
        if t is None:
            continue
        since = t - (rec.engaged_t_s if rec.engaged_t_s is not None else engage_at)
        if t - last_pub >= 0.2:
            last_pub = t
            if rec.engaged_t_s is not None:
                p, v = target.at(max(0.0, since))
            else:  # held at its start until the engagement: standing, so no velocity either
                p, v = target.at(0.0)[0], np.zeros(2)
            lat, lon, alt = pymap3d.enu2geodetic(p[0], p[1], 0.0, lat0, lon0, alt0)
            tgt_link.mav.global_position_int_send(
                int(t * 1000) & 0xFFFFFFFF,
                round(lat * 1e7),
                round(lon * 1e7),
                round(alt * 1000),
                0,
                round(v[1] * 100),
                round(v[0] * 100),
                0,
                65535,
            )
        if rec.engaged_t_s is None:
            if t >= engage_at and t - last_engage_try >= 2.0:
                last_engage_try = t
                engage()
            if pilot.mode() == engage_mode and t >= engage_at:
                rec.engaged_t_s = t
            continue
        while pending and since >= next(iter(pending)):
            pending.pop(next(iter(pending)))()
        if since >= duration_s:
            return rec
    raise AssertionError(f"flight not done within {wall_limit_s:.0f} s of wall time")


# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Score:
    capture_s: float  # first entry into the band that is then kept (inf: never)
    steady_rms_m: float
    steady_max_m: float
    height_min_m: float
    height_max_m: float
    airspeed_min_m_s: float
    airspeed_max_m_s: float
    flown_radius_m: float

    def line(self) -> str:
        return (
            f"capture {self.capture_s:.1f} s, steady RMS {self.steady_rms_m:.2f} m, max "
            f"{self.steady_max_m:.2f} m, flown radius {self.flown_radius_m:.1f} m, height "
            f"{self.height_min_m:.1f}..{self.height_max_m:.1f} m, airspeed "
            f"{self.airspeed_min_m_s:.1f}..{self.airspeed_max_m_s:.1f} m/s"
        )


def planned_time_s(log_dir: Path) -> float:
    """The planner's minimum time t* at the daemon's first TRACKING step (§3, §4.2 STEP 1-2)."""
    with (log_dir / "steps.csv").open(newline="") as f:
        for r in csv.DictReader(f):
            if r["state"] == "TRACKING" and r["t_star_s"] not in ("", "inf"):
                return float(r["t_star_s"])
    raise AssertionError("no TRACKING step with a finite t* in steps.csv")


def radius_series(log_dir: Path) -> Callable[[np.ndarray], np.ndarray]:
    """The daemon's own orbit radius over vehicle time (steps.csv), for ``radius: auto``."""
    with (log_dir / "steps.csv").open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["circle_radius_m"]]
    t = np.array([float(r["t_s"]) for r in rows])
    r = np.array([float(r["circle_radius_m"]) for r in rows])
    return lambda ts: np.interp(ts, t, r)


def score(
    rec: Record,
    radius_m: float | Callable[[np.ndarray], np.ndarray],
    band_fraction: float = 0.05,
    steady_after_s: float = 0.0,
    hold_s: float = 20.0,
) -> Score:
    """Radial error |d - R| to the target's true position; capture = the first entry into
    ``band_fraction`` R that stays inside for ``hold_s``; steady figures (target manoeuvres
    included) from capture + ``steady_after_s`` to the end."""
    t, pos, tgt = rec.arrays()
    assert rec.engaged_t_s is not None and t.size
    d = np.hypot(pos[:, 0] - tgt[:, 0], pos[:, 1] - tgt[:, 1])
    big_r = radius_m(t) if callable(radius_m) else np.full_like(t, radius_m)
    err = np.abs(d - big_r)
    inside = err <= band_fraction * big_r
    k = err.size  # never captured
    for i in np.flatnonzero(inside & ~np.r_[False, inside[:-1]]):  # each entry into the band
        j = np.searchsorted(t, t[i] + hold_s)
        if j < t.size and inside[i:j].all():
            k = int(i)
            break
    captured = k < err.size
    capture_s = float(t[k] - rec.engaged_t_s) if captured else math.inf
    start = (t[k] + steady_after_s) if captured else t[-1] - 60.0
    sel = t >= start
    if not sel.any():
        sel = t >= t[-1] - 10.0
    h = pos[sel, 2]
    a_t, a = np.array(rec.airspeed_t_s), np.array(rec.airspeed_m_s)
    a_sel = a[a_t >= t[0] + 20.0] if a.size else np.array([math.nan])
    return Score(
        capture_s=capture_s,
        steady_rms_m=float(np.sqrt(np.mean(err[sel] ** 2))),
        steady_max_m=float(err[sel].max()),
        height_min_m=float(h.min()),
        height_max_m=float(h.max()),
        airspeed_min_m_s=float(a_sel.min()) if a_sel.size else math.nan,
        airspeed_max_m_s=float(a_sel.max()) if a_sel.size else math.nan,
        flown_radius_m=float(np.mean(d[sel])),
    )


def hold_roll_jitter_deg(
    log_dir: Path,
    after_t_s: float,
    airspeed_m_s: float,
    turn_efficiency: float,
    window_s: float = 5.0,
) -> float:
    """The fast part of the roll the daemon commanded in its circle hold after ``after_t_s``
    (steps.csv, bank atan(V w / (eta g))): the std of the roll minus its ``window_s`` running
    mean (a lap's slow change, a moving centre's, is the mean's). A hold that limit-cycles
    against the roll loop's delay shows here (15 deg at 0.8 Hz on ArduPlane SITL without the
    hold's lead); nan without hold steps."""
    import csv

    with (log_dir / "steps.csv").open(newline="") as f:
        rows = [
            r for r in csv.DictReader(f)
            if r["cmd_kind"] == "rates:circle-hold" and float(r["t_s"]) >= after_t_s
        ]  # fmt: skip
    if len(rows) < 10:
        return math.nan
    t = np.array([float(r["t_s"]) for r in rows])
    w = np.array([float(r["cmd_turn_rate_rad_s"]) for r in rows])
    roll = np.degrees(np.arctan(airspeed_m_s * w / (turn_efficiency * 9.80665)))
    n = max(1, round(window_s / float(np.median(np.diff(t)))))
    mean = np.convolve(roll, np.ones(n) / n, mode="same")
    inner = slice(n // 2, len(roll) - n // 2)  # where the running mean has a full window
    return float(np.std(roll[inner] - mean[inner]))


def bank_reversals(turn_rates_rad_s: list[float], turn_rate_max_rad_s: float) -> int:
    """Swings of a commanded turn rate from beyond +u_max / 2 to beyond -u_max / 2 or back."""
    count, last = 0, 0
    half = 0.5 * turn_rate_max_rad_s
    for w in turn_rates_rad_s:
        side = 1 if w > half else (-1 if w < -half else 0)
        if side and last and side != last:
            count += 1
        last = side or last
    return count


def approach_reversals(log_dir: Path, turn_rate_max_rad_s: float) -> tuple[int, float]:
    """(reversals, seconds) of the daemon's commanded turn rate on its approach (steps.csv:
    the TRACKING steps before its first circle-hold; ``bank_reversals``). The time-optimal
    plan has at most 2 (turn, straight, turn); the capture's straight leg flown as
    alternating full bank had 23 in 20 s (real ArduPlane SITL, 2026-12-25)."""
    with (log_dir / "steps.csv").open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["state"] == "TRACKING"]
    t, w = [], []
    for r in rows:
        if r["cmd_kind"].endswith("circle-hold"):
            break
        t.append(float(r["t_s"]))
        w.append(float(r["cmd_turn_rate_rad_s"]))
    return bank_reversals(w, turn_rate_max_rad_s), (t[-1] - t[0] if t else 0.0)


def report(name: str, text: str) -> None:
    """Print, and append to ``REAL_SITL_REPORT`` when set (for docs/real_sitl.md)."""
    print(f"\nREAL_SITL {name}: {text}")
    out = os.environ.get("REAL_SITL_REPORT")
    if out:
        with open(out, "a", encoding="utf-8") as f:
            f.write(f"{name}: {text}\n")
