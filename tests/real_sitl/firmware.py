"""Real autopilot firmware in SITL, started and flown as a pilot would (the `real_sitl` tier).

ArduPlane: the `arduplane` binary of the user's own build (``ARDUPLANE_SITL``), ``--model
plane`` with ArduPilot's ``Tools/autotest/models/plane.parm`` defaults (``ARDUPLANE_DEFAULTS``,
found beside the binary's source tree when unset), SERIAL0 on TCP 5760 + 10 x instance for the
pilot, SERIAL1 a ``udpclient`` to the daemon's port. PX4: a ``build/px4_sitl_default``
directory (``PX4_SITL_DIR``), the SIH airplane (airframe 10041), its GCS link on UDP 14550 for
the pilot and its onboard link on UDP 14540 for the daemon (fixed ports: one PX4 at a time).

Every process runs in its own process group in a scratch directory and is killed on exit;
every wait is bounded. Only 127.0.0.1 is used.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import signal
import struct
import subprocess
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink import mavutil

ARDUPLANE_MODES = {
    "MANUAL": 0,
    "FBWA": 5,
    "AUTO": 10,
    "RTL": 11,
    "LOITER": 12,
    "TAKEOFF": 13,
    "GUIDED": 15,
    "INITIALISING": 16,
}
PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD, PX4_SUB_LOITER, PX4_SUB_TAKEOFF = 4, 6, 3, 2


def arduplane_binary() -> Path | None:
    p = os.environ.get("ARDUPLANE_SITL")
    return Path(p) if p else None


def px4_dir() -> Path | None:
    p = os.environ.get("PX4_SITL_DIR")
    return Path(p) if p else None


def _kill_group(proc: subprocess.Popen[bytes]) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=10)


@contextlib.contextmanager
def process(
    cmd: list[str], cwd: Path, log: Path, env: dict[str, str] | None = None
) -> Iterator[subprocess.Popen[bytes]]:
    """A child in its own process group, its output in ``log``, killed (group) on exit."""
    with log.open("wb") as out:
        proc = subprocess.Popen(
            cmd,
            cwd=cwd,
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            env={**os.environ, **(env or {})},
        )
        try:
            yield proc
        finally:
            _kill_group(proc)


@dataclass
class Pilot:
    """The pilot's ground-station link: arming, take-off and mode switches, and telemetry."""

    conn: Any
    profile: str
    sysid: int = 1
    last: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        self.last = {}

    def pump(self, timeout_s: float = 0.05, on_msg: Callable[[Any], None] | None = None) -> None:
        """Read what has arrived (at most ``timeout_s`` of waiting), keeping the newest of each."""
        assert self.last is not None
        end = time.monotonic() + timeout_s
        while True:
            m = self.conn.recv_match(blocking=True, timeout=max(0.0, end - time.monotonic()))
            if m is None:
                return
            if m.get_type() == "BAD_DATA" or m.get_srcSystem() != self.sysid:
                continue
            if m.get_srcComponent() != 1:
                continue
            self.last[m.get_type()] = m
            if on_msg is not None:
                on_msg(m)
            if time.monotonic() >= end:
                return

    def wait(
        self,
        what: str,
        pred: Callable[[], bool],
        timeout_s: float,
        every: Callable[[], None] | None = None,
        every_s: float = 2.0,
    ) -> None:
        end = time.monotonic() + timeout_s
        next_every = 0.0
        while time.monotonic() < end:
            if every is not None and time.monotonic() >= next_every:
                every()
                next_every = time.monotonic() + every_s
            self.pump(0.1)
            if pred():
                return
        raise AssertionError(f"{self.profile} SITL: timed out after {timeout_s:.0f} s: {what}")

    # -- state -----------------------------------------------------------------------------
    def heartbeat(self) -> Any:
        assert self.last is not None
        return self.last.get("HEARTBEAT")

    def armed(self) -> bool:
        hb = self.heartbeat()
        return hb is not None and bool(hb.base_mode & 128)

    def mode(self) -> int | None:
        hb = self.heartbeat()
        return None if hb is None else int(hb.custom_mode)

    def rel_alt_m(self) -> float:
        assert self.last is not None
        g = self.last.get("GLOBAL_POSITION_INT")
        return -1e9 if g is None else g.relative_alt * 1e-3

    def time_boot_s(self) -> float | None:
        assert self.last is not None
        stamps = [
            m.time_boot_ms
            for k in ("GLOBAL_POSITION_INT", "ATTITUDE")
            if (m := self.last.get(k)) is not None
        ]
        return max(stamps) / 1000.0 if stamps else None

    # -- commands --------------------------------------------------------------------------
    def command_long(self, cmd: int, *p: float) -> None:
        params = list(p) + [0.0] * (7 - len(p))
        self.conn.mav.command_long_send(self.sysid, 1, cmd, 0, *params)

    def set_param(self, name: str, value: float, *, integer: bool = False) -> None:
        if integer:
            # PX4 takes int parameters byte-wise: the int32's bytes in the float field.
            raw = struct.unpack("<f", struct.pack("<i", int(value)))[0]
            self.conn.mav.param_set_send(
                self.sysid, 1, name.encode(), raw, mavutil.mavlink.MAV_PARAM_TYPE_INT32
            )
        else:
            self.conn.mav.param_set_send(
                self.sysid, 1, name.encode(), float(value), mavutil.mavlink.MAV_PARAM_TYPE_REAL32
            )

    def request_streams(self, rate_hz: float = 10.0) -> None:
        for msg_id in (33, 30, 74, 2, 1):  # GLOBAL_POSITION_INT, ATTITUDE, VFR_HUD, SYSTEM_TIME
            self.command_long(511, msg_id, 1e6 / rate_hz)

    def arm(self) -> None:
        self.command_long(400, 1.0)

    def set_mode_arduplane(self, name: str) -> None:
        self.command_long(176, 1.0, float(ARDUPLANE_MODES[name]))

    def set_mode_px4(self, main: int, sub: int = 0) -> None:
        self.command_long(176, 1.0, float(main), float(sub))


def connect_pilot(spec: str, profile: str, timeout_s: float = 60.0) -> Pilot:
    conn = mavutil.mavlink_connection(
        spec, source_system=250, source_component=190, autoreconnect=True
    )
    pilot = Pilot(conn, profile)
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if spec.startswith("udpin"):
            conn.mav.heartbeat_send(6, 8, 0, 0, 0)  # a GCS heartbeat: PX4 then talks to us
        pilot.pump(0.5)
        if pilot.heartbeat() is not None:
            return pilot
    raise AssertionError(f"{profile} SITL: no HEARTBEAT on {spec} within {timeout_s:.0f} s")


# ------------------------------------------------------------------------------------------
# ArduPlane


def arduplane_defaults(binary: Path) -> Path:
    env = os.environ.get("ARDUPLANE_DEFAULTS")
    if env:
        return Path(env)
    # build/sitl/bin/arduplane -> <source>/Tools/autotest/models/plane.parm
    return binary.resolve().parents[3] / "Tools" / "autotest" / "models" / "plane.parm"


@contextlib.contextmanager
def arduplane(
    workdir: Path, daemon_port: int, speedup: float, instance: int = 0
) -> Iterator[tuple[subprocess.Popen[bytes], Pilot]]:
    """ArduPlane SITL with the pilot on TCP 5760 + 10 x instance, flying and armed on exit of
    :func:`takeoff_arduplane`; SERIAL1 sends to the daemon's UDP port."""
    binary = arduplane_binary()
    assert binary is not None
    workdir.mkdir(parents=True, exist_ok=True)
    cmd = [
        str(binary),
        "--model",
        "plane",
        "--speedup",
        f"{speedup:g}",
        "-I",
        str(instance),
        "--defaults",
        str(arduplane_defaults(binary)),
        "--serial1",
        f"udpclient:127.0.0.1:{daemon_port}",
    ]
    with process(cmd, workdir, workdir / "arduplane.log") as proc:
        time.sleep(1.0)
        pilot = connect_pilot(f"tcp:127.0.0.1:{5760 + 10 * instance}", "arduplane")
        yield proc, pilot


def takeoff_arduplane(pilot: Pilot, alt_m: float = 100.0) -> None:
    """TAKEOFF mode to ``alt_m`` once out of INITIALISING; arming is refused while the EKF
    settles (about 20 s), so it is retried."""
    pilot.request_streams()
    pilot.wait(
        "leave INITIALISING",
        lambda: pilot.mode() not in (None, 16),
        120.0,
        every=pilot.request_streams,
        every_s=5.0,
    )
    pilot.set_param("TKOFF_ALT", alt_m)
    pilot.set_param("TKOFF_THR_MINACC", 0.0)
    pilot.set_mode_arduplane("TAKEOFF")
    pilot.wait(
        "TAKEOFF mode",
        lambda: pilot.mode() == 13,
        30.0,
        every=lambda: pilot.set_mode_arduplane("TAKEOFF"),
    )
    pilot.wait("armed", pilot.armed, 180.0, every=pilot.arm, every_s=3.0)
    pilot.wait(
        f"climb to {alt_m - 5:.0f} m",
        lambda: pilot.rel_alt_m() > alt_m - 5.0,
        240.0,
        every=pilot.request_streams,
        every_s=10.0,
    )


# ------------------------------------------------------------------------------------------
# PX4


@contextlib.contextmanager
def px4(workdir: Path) -> Iterator[tuple[subprocess.Popen[bytes], Pilot]]:
    """PX4 SITL, SIH airplane (10041), in a fresh scratch rootfs (parameters start clean)."""
    build = px4_dir()
    assert build is not None
    workdir.mkdir(parents=True, exist_ok=True)
    root = workdir / "rootfs"
    if root.exists():
        shutil.rmtree(root)
    root.mkdir()
    (root / "etc").symlink_to(build / "etc")  # as `cd rootfs && ../bin/px4 -d` has it
    with contextlib.suppress(FileNotFoundError):
        Path("/tmp/px4-sock-0").unlink()  # instance 0's server socket, left by a killed px4
    env = {"PX4_SYS_AUTOSTART": "10041", "PX4_SIMULATOR": "sihsim"}
    cmd = [str(build / "bin" / "px4"), "-d"]
    with process(cmd, root, workdir / "px4.log", env=env) as proc:
        time.sleep(2.0)
        pilot = connect_pilot("udpin:127.0.0.1:14550", "px4")
        yield proc, pilot


def takeoff_px4(pilot: Pilot, alt_m: float = 100.0) -> None:
    """NAV_DLL_ACT 0, arm (refused for ~2 s after boot: retried), NAV_TAKEOFF to home AMSL +
    ``alt_m``; PX4 then loiters in HOLD at that height."""
    pilot.request_streams()
    pilot.wait(
        "a position",
        lambda: pilot.rel_alt_m() > -1e8,
        60.0,
        every=pilot.request_streams,
        every_s=3.0,
    )
    pilot.set_param("NAV_DLL_ACT", 0, integer=True)
    assert pilot.last is not None
    gpi = pilot.last["GLOBAL_POSITION_INT"]
    home_amsl = (gpi.alt - gpi.relative_alt) * 1e-3
    pilot.wait("armed", pilot.armed, 60.0, every=pilot.arm, every_s=2.0)
    # MAV_CMD_NAV_TAKEOFF: param7 = the altitude AMSL; PX4 holds there (HOLD) afterwards.
    pilot.command_long(22, 0, 0, 0, math.nan, math.nan, math.nan, home_amsl + alt_m)
    pilot.wait(
        f"climb to {alt_m - 5:.0f} m",
        lambda: pilot.rel_alt_m() > alt_m - 5.0,
        120.0,
        every=pilot.request_streams,
        every_s=10.0,
    )
