"""``companion demo``: fly the shipped convoy scenario against the bundled simulator, then score it.

Starts the daemon (``companion run``) and ``python -m sitl_stub`` with the same interpreter on a
free 127.0.0.1 port, faster than real time, shows progress from the daemon's steps.csv, and ends
with the scorecard (companion/app/scorecard.py), a plot and the paths it wrote. The pilot's
switch to GUIDED is scripted into the copy of the scenario it writes (the companion never changes
modes itself). Exit status: 0 mission passed, 1 failed (not captured, steady error too large, a
process crashed or hung), 2 bad arguments or missing files, 130 interrupted. Both children are
stopped on every path, Ctrl-C included.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, TextIO

import yaml

from companion import yaml_strict

DEFAULT_SCENARIO = "configs/scenarios/demo_convoy.yaml"
DEFAULT_CONFIG = "configs/demo.yaml"
DEFAULT_SPEED = 4.0
DEFAULT_DURATION_S = 200.0
ENGAGE_AT_S = 10.0  # scripted pilot switch to the engage mode, simulated seconds
WATCHDOG_S = 10.0  # the daemon pings every 5 s (WATCHDOG_USEC / 2); silence this long = hung
READY_TIMEOUT_S = 30.0  # wall seconds from simulator start to the daemon's READY=1
STOP_TIMEOUT_S = 10.0
PROGRESS_EVERY_S = 30.0  # simulated seconds between progress lines when not on a terminal
ENGAGE_MODE = {"ardupilot": "GUIDED", "px4": "OFFBOARD"}


class DemoError(Exception):
    """A problem with the demo's inputs (exit status 2)."""


def find_file(relative: str) -> Path:
    """``relative`` in the source tree holding this package, else in the working directory."""
    candidates = [Path(__file__).resolve().parents[2] / relative, Path.cwd() / relative]
    for c in candidates:
        if c.is_file():
            return c
    raise DemoError(
        f"cannot find {relative} (looked in {', '.join(str(c.parent) for c in candidates)}); "
        "run the demo from a clone of the repository, installed with pip install -e ."
    )


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def udp_port_in_use(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return True
        return False


def _load_yaml(path: Path) -> dict[str, Any]:
    try:
        data = yaml_strict.load_yaml_text(yaml_strict.read_text(path))
    except ValueError as exc:  # not UTF-8
        raise DemoError(f"{path}: {exc}") from None
    except yaml.YAMLError as exc:
        raise DemoError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise DemoError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    return data


def _section(data: dict[str, Any], key: str, src: Path) -> dict[str, Any]:
    """``data[key]``, a mapping the demo adds keys to (absent or null: a new one)."""
    value = data.get(key)
    if value is None:
        value = data[key] = {}
    if not isinstance(value, dict):
        raise DemoError(f"{src}: {key} must be a mapping of keys, got {value!r}")
    return value


@dataclass(frozen=True)
class Prepared:
    scenario: Path
    config: Path
    sysid: int
    profile: str


def prepare(
    out_dir: Path,
    scenario_src: Path,
    config_src: Path,
    duration_s: float,
    port: int,
    engage_at_s: float = ENGAGE_AT_S,
    speed: float = 1.0,
) -> Prepared:
    """Write the run's scenario and daemon config into ``out_dir`` (a record of what was flown).

    Scenario: first vehicle pushes MAVLink to the daemon on ``port`` (``udpout``), lasts
    ``duration_s``, and its pilot selects the engage mode at ``engage_at_s``. Config: the daemon
    listens on ``port``, uses the scenario's origin (so steps.csv and truth.csv share one
    frame), believes vehicle time up to 2 x ``speed`` x real time (``link.time_rate_max``) and
    writes its logs to ``out_dir``.
    """
    scenario = _load_yaml(scenario_src)
    vehicles = scenario.get("vehicles")
    if not isinstance(vehicles, list) or not vehicles or not isinstance(vehicles[0], dict):
        raise DemoError(f"{scenario_src}: vehicles must be a non-empty list of mappings")
    vehicle = vehicles[0]
    sysid_value = vehicle.get("sysid", 1)
    if isinstance(sysid_value, bool) or not isinstance(sysid_value, int):
        raise DemoError(f"{scenario_src}: vehicles[0].sysid = {sysid_value!r} is not an integer")
    sysid = sysid_value
    profile = str(vehicle.get("profile", "ardupilot"))
    vehicle["endpoint"] = f"udpout:127.0.0.1:{port}"
    scenario["duration_s"] = float(duration_s)
    mode = ENGAGE_MODE.get(profile)
    if mode is None:
        raise DemoError(f"{scenario_src}: vehicles[0].profile {profile!r} is not ardupilot or px4")
    if vehicle.get("mode") != mode and engage_at_s < duration_s:
        faults = _section(scenario, "faults", scenario_src)
        changes = list(faults.get("mode_changes") or [])
        changes.append({"t_s": float(engage_at_s), "sysid": sysid, "mode": mode})
        faults["mode_changes"] = changes
    config = _load_yaml(config_src)
    link = _section(config, "link", config_src)
    link["autopilot"] = f"udpin:127.0.0.1:{port}"
    link["autopilot_sysid"] = sysid
    rate_max = link.get("time_rate_max", 20.0)
    if isinstance(rate_max, (int, float)) and not isinstance(rate_max, bool):
        link["time_rate_max"] = max(float(rate_max), 2.0 * speed)  # else the config refuses it
    origin = {
        k_out: scenario[k_in]
        for k_in, k_out in (
            ("origin_lat_deg", "lat_deg"),
            ("origin_lon_deg", "lon_deg"),
            ("origin_alt_m", "alt_m"),
        )
        if k_in in scenario
    }
    if origin:
        _section(config, "origin", config_src).update(origin)
    _section(config, "log", config_src)["dir"] = str(out_dir)
    scenario_out, config_out = out_dir / "scenario.yaml", out_dir / "companion.yaml"
    header = "# Written by `companion demo` from {src}; what this run flew.\n"
    scenario_out.write_text(
        header.format(src=scenario_src) + yaml.safe_dump(scenario, sort_keys=False)
    )
    config_out.write_text(header.format(src=config_src) + yaml.safe_dump(config, sort_keys=False))
    try:
        from companion.config import load_config

        load_config(config_out)
    except ImportError:  # the schema is E1's; without it the daemon reports the problem itself
        pass
    except ValueError as exc:
        raise DemoError(f"{config_src}: {exc}") from exc
    return Prepared(scenario_out, config_out, sysid, profile)


class StepTail:
    """Read the rows appended to steps.csv since the last call (complete lines only)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._offset = 0
        self._header: list[str] | None = None
        self._partial = ""

    def rows(self) -> list[dict[str, str]]:
        try:
            with open(self.path, encoding="utf-8", newline="") as f:
                f.seek(self._offset)
                chunk = f.read()
                self._offset = f.tell()
        except FileNotFoundError:
            return []
        text = self._partial + chunk
        lines = text.split("\n")
        self._partial = lines.pop()  # "" when the chunk ended with a newline
        out = []
        for line in lines:
            fields = line.rstrip("\r").split(",")
            if self._header is None:
                self._header = fields
            elif len(fields) == len(self._header):
                out.append(dict(zip(self._header, fields, strict=True)))
        return out


class NotifyListener:
    """A NOTIFY_SOCKET for the daemon: the demo sees READY=1 and WATCHDOG=1 as systemd would."""

    def __init__(self) -> None:
        self._dir = tempfile.mkdtemp(prefix="companion-demo-")  # short path: AF_UNIX limit
        self.path = os.path.join(self._dir, "notify")
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._sock.bind(self.path)
        self._sock.setblocking(False)
        self.ready_at: float | None = None
        self.last_watchdog: float | None = None
        self.status = ""

    def poll(self) -> None:
        while True:
            try:
                data = self._sock.recv(4096).decode(errors="replace")
            except (BlockingIOError, OSError):
                return
            now = time.monotonic()
            for line in data.split("\n"):
                if line == "READY=1" and self.ready_at is None:
                    self.ready_at = now
                elif line == "WATCHDOG=1":
                    self.last_watchdog = now
                elif line.startswith("STATUS="):
                    self.status = line[len("STATUS=") :]

    def close(self) -> None:
        self._sock.close()
        shutil.rmtree(self._dir, ignore_errors=True)


@dataclass
class Children:
    """The processes this demo started; :meth:`stop_all` ends exactly these, by pid."""

    procs: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)
    logs: list[TextIO] = field(default_factory=list)

    def start(self, name: str, argv: list[str], log_path: Path, env: dict[str, str]) -> None:
        log = open(log_path, "w", encoding="utf-8")  # noqa: SIM115 - closed in stop_all
        self.logs.append(log)
        # Own session: a Ctrl-C reaches only the demo, which then stops the children in order.
        self.procs[name] = subprocess.Popen(
            argv, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True
        )

    def stop(self, name: str, timeout_s: float = STOP_TIMEOUT_S) -> int | None:
        p = self.procs.get(name)
        if p is None:
            return None
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    p.kill()
                p.wait()
        return p.returncode

    def stop_all(self) -> None:
        for name in ("daemon", "sitl"):  # stop streaming setpoints first, then the simulator
            self.stop(name)
        for log in self.logs:
            log.close()
        self.logs.clear()


def _child_env(extra: dict[str, str]) -> dict[str, str]:
    env = dict(os.environ)
    for k in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID"):
        env.pop(k, None)
    env.update(extra)
    return env


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM and SIGINT to the demo behave like Ctrl-C, so the finally blocks stop the children.

    SIGINT is set explicitly: a shell without job control starts background jobs with SIGINT
    ignored, and the demo would then not stop on ``kill -INT``.
    """

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous_term = signal.signal(signal.SIGTERM, handler)
    previous_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous_term)
        signal.signal(signal.SIGINT, previous_int)


class Progress:
    """One updating line on a terminal, else a line every PROGRESS_EVERY_S simulated seconds."""

    def __init__(self, stream: TextIO, radius_hint_m: float | None = None) -> None:
        self.stream = stream
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self._last_t = -1e9
        self._radius_m = radius_hint_m

    def show(self, row: dict[str, str], final: bool = False) -> None:
        t = _num(row.get("t_s"))
        if t is None:
            return
        if not self.tty and not final and t - self._last_t < PROGRESS_EVERY_S:
            return
        self._last_t = t
        r = _num(row.get("circle_radius_m"))
        if r is not None and r > 0:
            self._radius_m = r
        err = _num(row.get("radial_error_m"))
        state = row.get("state", "?")
        kind = row.get("cmd_kind", "")
        if state == "TRACKING" and err is not None and self._radius_m:
            phase = "on the circle" if err <= 0.1 * self._radius_m else "approaching"
            if ":" in kind:  # the plan the core is flying, e.g. "rates:bang-bang"
                phase += " (" + kind.split(":", 1)[1] + ")"
        else:
            phase = {"DISENGAGED": "waiting for the pilot"}.get(state, "-")
        err_text = f"{err:7.1f} m" if err is not None else "      - "
        r_text = f"R {self._radius_m:.0f} m" if self._radius_m else ""
        line = f"t = {t:6.1f} s  {state:<10} {phase:<32} radial error {err_text}  {r_text}"
        if self.tty:
            self.stream.write("\r" + line.ljust(110))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def done(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _num(text: str | None) -> float | None:
    if text is None or text == "":
        return None
    try:
        return float(text)
    except ValueError:
        return None


def _parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="companion demo",
        description="Fly the shipped convoy-protection demo against the bundled simulator.",
    )
    p.add_argument("--speed", type=float, default=DEFAULT_SPEED, help="simulation speed-up")
    p.add_argument(
        "--duration",
        type=float,
        default=DEFAULT_DURATION_S,
        metavar="S",
        help="simulated seconds to fly (default %(default)s)",
    )
    p.add_argument(
        "--out-dir",
        type=Path,
        help="where to write logs and plot (default ./companion-demo-YYYYmmdd-HHMMSS)",
    )
    p.add_argument("--scenario", type=Path, help=f"simulator scenario (default {DEFAULT_SCENARIO})")
    p.add_argument("--config", type=Path, help=f"daemon config (default {DEFAULT_CONFIG})")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG")
    args = p.parse_args(argv)
    if not 0.1 <= args.speed <= 100.0:
        p.error(f"--speed must be in [0.1, 100], got {args.speed!r}")
    if not 30.0 <= args.duration <= 86400.0:
        p.error(f"--duration must be in [30, 86400] s, got {args.duration!r}")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``companion demo``."""
    args = _parse_args(argv)
    out = sys.stdout
    try:
        scenario_src = args.scenario or find_file(DEFAULT_SCENARIO)
        config_src = args.config or find_file(DEFAULT_CONFIG)
        for path in (scenario_src, config_src):
            if not Path(path).is_file():
                raise DemoError(f"no such file: {path}")
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        if args.out_dir is not None:
            out_dir = args.out_dir.resolve()
            out_dir.mkdir(parents=True, exist_ok=True)
        else:
            out_dir = _fresh_dir(Path.cwd() / f"companion-demo-{stamp}")
        port = free_udp_port()
        prep = prepare(
            out_dir, Path(scenario_src), Path(config_src), args.duration, port, speed=args.speed
        )
    except (DemoError, OSError, yaml.YAMLError) as exc:
        print(f"companion demo: {exc}", file=sys.stderr)
        return 2

    print(f"companion demo: {args.duration:.0f} s of {Path(scenario_src).name} at {args.speed:g}x")
    print(f"  writing to {out_dir}")
    print(f"  the pilot selects {ENGAGE_MODE[prep.profile]} at t = {ENGAGE_AT_S:.0f} s")
    children = Children()
    notify = NotifyListener()
    failures: list[str] = []
    try:
        with _sigterm_as_interrupt():
            failures = _fly(args, out_dir, prep, port, children, notify, out)
    except KeyboardInterrupt:
        print("\ncompanion demo: interrupted; simulator and daemon stopped", file=sys.stderr)
        return 130
    finally:
        children.stop_all()
        notify.close()
    return _report(out_dir, prep, failures, args.no_plot, out)


def _fly(
    args: argparse.Namespace,
    out_dir: Path,
    prep: Prepared,
    port: int,
    children: Children,
    notify: NotifyListener,
    out: TextIO,
) -> list[str]:
    """Run both processes until the simulated duration is over; return what went wrong."""
    failures: list[str] = []
    env = _child_env(
        {
            "NOTIFY_SOCKET": notify.path,
            "WATCHDOG_USEC": str(int(WATCHDOG_S * 1e6)),
            "PYTHONUNBUFFERED": "1",
        }
    )
    daemon_argv = [
        sys.executable,
        "-c",
        "import sys; from companion.app.cli import main; sys.exit(main(sys.argv[1:]))",
        "run",
        "--config",
        str(prep.config),
        "--log-dir",
        str(out_dir),
    ]
    children.start("daemon", daemon_argv, out_dir / "daemon.log", env)
    deadline = time.monotonic() + 30.0
    while not udp_port_in_use(port):  # the daemon listens before the simulator pushes to it
        if children.procs["daemon"].poll() is not None or time.monotonic() > deadline:
            return [f"the daemon did not start (see {out_dir / 'daemon.log'})"]
        time.sleep(0.05)
    sitl_argv = [
        sys.executable,
        "-m",
        "sitl_stub",
        "--scenario",
        str(prep.scenario),
        "--speed",
        f"{args.speed:g}",
        "--truth",
        str(out_dir / "truth.csv"),
    ]
    children.start("sitl", sitl_argv, out_dir / "sitl.log", _child_env({"PYTHONUNBUFFERED": "1"}))
    started = time.monotonic()
    wall_limit_s = args.duration / args.speed * 2.0 + 60.0
    tail = StepTail(out_dir / "steps.csv")
    progress = Progress(out)
    last_row: dict[str, str] | None = None
    sitl, daemon = children.procs["sitl"], children.procs["daemon"]
    while True:
        time.sleep(0.2)
        notify.poll()
        rows = tail.rows()
        for row in rows[-1:] if progress.tty else rows:  # a terminal: redraw once per poll
            progress.show(row)
        if rows:
            last_row = rows[-1]
        now = time.monotonic()
        if sitl.poll() is not None:
            break
        if daemon.poll() is not None:
            failures.append(f"the daemon exited with status {daemon.returncode} mid-flight")
            break
        if notify.ready_at is None and now - started > READY_TIMEOUT_S:
            failures.append(f"the daemon never reported READY=1 within {READY_TIMEOUT_S:.0f} s")
            break
        if notify.last_watchdog is not None and now - notify.last_watchdog > WATCHDOG_S:
            failures.append(f"the daemon's watchdog pings stopped for {WATCHDOG_S:.0f} s (hung)")
            break
        if now - started > wall_limit_s:
            failures.append(f"the simulator did not finish within {wall_limit_s:.0f} s wall time")
            break
    for row in tail.rows():
        last_row = row
    if last_row is not None:
        progress.show(last_row, final=True)
    progress.done()
    if sitl.poll() is not None and sitl.returncode != 0:
        failures.append(f"the simulator exited with status {sitl.returncode}")
    daemon_rc = children.stop("daemon")
    if daemon_rc not in (0, None) and not any("daemon" in f for f in failures):
        failures.append(f"the daemon exited with status {daemon_rc} on SIGTERM")
    children.stop("sitl")
    print(f"  wall time {time.monotonic() - started:.1f} s", file=out)
    return failures


def _report(out_dir: Path, prep: Prepared, failures: list[str], no_plot: bool, out: TextIO) -> int:
    """Scorecard, plot and paths; 0 when the mission passed."""
    from companion.app.scorecard import evaluate, read_columns

    truth_path, steps_path = out_dir / "truth.csv", out_dir / "steps.csv"
    capture: float | None = None
    print("\nscorecard", file=out)
    if truth_path.exists() and steps_path.exists():
        try:
            card = evaluate(read_columns(truth_path), read_columns(steps_path), sysid=prep.sysid)
        except ValueError as exc:
            failures.append(f"cannot score the run: {exc}")
        else:
            capture = card.capture_time_s
            for line in card.lines():
                print("  " + line, file=out)
            failures.extend(card.failures)
    else:
        failures.append("no truth.csv / steps.csv to score")
    print("\nwrote", file=out)
    if not no_plot and steps_path.exists():
        from companion.app.plot import PlotUnavailable, render

        try:
            png = render(out_dir, out_dir / "plot.png", "companion demo", capture_time_s=capture)
            print(f"  plot            {png}", file=out)
        except PlotUnavailable as exc:
            print(f"  plot            skipped: {exc}", file=out)
        except (ValueError, OSError) as exc:
            print(f"  plot            failed: {exc}", file=out)
    for name, label in [
        ("steps.csv", "daemon's view"),
        ("companion.tlog", "MAVLink log"),
        ("truth.csv", "ground truth"),
        ("daemon.log", "daemon stderr"),
        ("sitl.log", "simulator out"),
        ("companion.yaml", "daemon config"),
        ("scenario.yaml", "scenario"),
    ]:
        p = out_dir / name
        if p.exists():
            print(f"  {label:<15} {p}", file=out)
    if failures:
        crashed = [f for f in failures if "daemon" in f or "simulator" in f]
        for name in ("daemon.log", "sitl.log") if crashed else ():
            tail = _tail(out_dir / name, 6)
            if tail:
                print(f"\nlast lines of {name}:", file=out)
                for line in tail:
                    print("  " + line, file=out)
        print("\nMISSION FAILED: " + "; ".join(dict.fromkeys(failures)), file=out)
        return 1
    print("\nmission passed", file=out)
    return 0


def _fresh_dir(base: Path) -> Path:
    """``base``, or ``base-2``, ``base-3`` ... : a directory no earlier run wrote into."""
    for i in range(1, 1000):
        candidate = base if i == 1 else base.with_name(f"{base.name}-{i}")
        try:
            candidate.mkdir(parents=True)
        except FileExistsError:
            continue
        return candidate.resolve()
    raise DemoError(f"cannot create a fresh output directory next to {base}")


def _tail(path: Path, n: int) -> list[str]:
    try:
        return path.read_text(errors="replace").splitlines()[-n:]
    except OSError:
        return []


if __name__ == "__main__":
    raise SystemExit(main())
