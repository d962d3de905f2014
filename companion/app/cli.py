"""`companion` command line: run, check-config, demo, plot (issue 6, issue 4).

Exit codes: 0 success; 1 runtime failure; 2 bad usage or a refused configuration.
`demo` and `plot` are imported only when asked for, so the daemon never loads matplotlib.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from companion.app.daemon import Notifier

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("companion")
    except Exception:  # running from a source tree that was never installed
        return "unknown"


def _summary(cfg: object) -> str:
    from companion.config import Config

    assert isinstance(cfg, Config)
    radius = cfg.guidance.radius
    radius_text = f"{radius:g} m" if isinstance(radius, float | int) else str(radius)
    origin = (
        f"{cfg.origin.lat_deg:.6f} {cfg.origin.lon_deg:.6f} {cfg.origin.alt_m:.1f} m"
        if cfg.origin is not None
        else "autopilot HOME_POSITION"
    )
    sysid = cfg.link.autopilot_sysid
    target_link = cfg.target.link or "(autopilot link)"
    return "\n".join(
        [
            f"autopilot: {cfg.link.autopilot} (sysid {sysid if sysid else 'latched'}, "
            f"compid {cfg.link.autopilot_compid}); we are component {cfg.link.source_compid}",
            f"vehicle:   {cfg.vehicle.profile}, {cfg.vehicle.model}, "
            f"V = {cfg.vehicle.airspeed_m_s:g} m/s, r_min = {cfg.vehicle.r_min_m:g} m",
            f"target:    {cfg.target.source} from sysid {cfg.target.sysid} via {target_link}",
            f"guidance:  {cfg.guidance.law}, radius {radius_text}, {cfg.guidance.direction}",
            f"output:    {cfg.output.style} at {cfg.output.rate_hz:g} Hz",
            f"origin:    {origin}",
            f"envelope:  {_envelope_text(cfg)}",
        ]
    )


def _envelope_text(cfg: object) -> str:
    from companion.config import Config

    assert isinstance(cfg, Config)
    e = cfg.envelope
    if not e.enabled:
        return "off"
    lo, hi = e.airspeed_limits_m_s(cfg.vehicle.airspeed_m_s)
    return (
        f"height +-{e.height_band_m:g} m, airspeed {lo:g}..{hi:g} m/s for {e.airspeed_time_s:g} s, "
        f"turn >= {e.response_fraction:g} x for {e.response_time_s:g} s, progress "
        f"{e.progress_margin_s:g} s, orbit {e.orbit_error_fraction:g} R for "
        f"{e.orbit_error_time_s:g} s, telemetry {e.stale_telemetry_s:g} s"
    )


def _cmd_check_config(args: argparse.Namespace) -> int:
    from companion.config import ConfigError, config_warnings, load_config

    try:
        cfg = load_config(args.file)
    except ConfigError as exc:
        print(f"companion: {exc}", file=sys.stderr)
        return EXIT_USAGE
    print(f"{args.file}: valid")
    print(_summary(cfg))
    for warning in config_warnings(cfg):
        print(f"warning: {warning}", file=sys.stderr)
    return EXIT_OK


def _single_threaded_blas() -> None:
    """One BLAS/OpenMP thread: the core's matrices are 4x4, and idle OpenBLAS workers spin,
    which cost the daemon 35 % of a core at 50 Hz (bench/bench_daemon.py). Set before numpy
    is imported; an operator's explicit setting wins."""
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def _cmd_run(args: argparse.Namespace) -> int:
    _single_threaded_blas()
    from companion.app.daemon import run
    from companion.config import ConfigError, config_warnings, load_config

    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        print(f"companion: {exc}", file=sys.stderr)
        return EXIT_USAGE
    _setup_logging(args.log_level or cfg.log.level)
    for warning in config_warnings(cfg):
        logging.getLogger("companion").warning("config: %s", warning)
    notifier = _notifier()
    return run(cfg, log_dir=args.log_dir, notifier=notifier)


def _setup_logging(level: str) -> None:
    try:
        from companion.app.logsetup import setup_logging
    except ImportError:
        logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
        return
    setup_logging(level)


def _notifier() -> Notifier | None:
    try:
        from companion.app.sdnotify import SystemdNotifier
    except ImportError:
        return None
    n: Notifier = SystemdNotifier.from_environ(os.environ)
    return n


def _dispatch(module: str, argv: Sequence[str]) -> int:
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        print(
            f"companion: {module} is not available ({exc}); "
            "reinstall the package (pip install -e '.[plot]')",
            file=sys.stderr,
        )
        return EXIT_FAILURE
    main = getattr(mod, "main", None)
    if main is None:
        print(f"companion: {module} has no main(argv)", file=sys.stderr)
        return EXIT_FAILURE
    return int(main(list(argv)) or 0)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="companion",
        description="MAVLink flight companion: reach and orbit a minimum-radius circle "
        "around a (moving) target.",
    )
    p.add_argument("--version", action="version", version=f"companion {_version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    r = sub.add_parser("run", help="run the daemon against an autopilot")
    r.add_argument("--config", required=True, help="YAML configuration file")
    r.add_argument("--log-dir", default=None, help="write companion.tlog and steps.csv here")
    r.add_argument(
        "--log-level",
        default=None,
        choices=["DEBUG", "INFO", "WARNING", "ERROR"],
        help="overrides log.level of the config",
    )
    c = sub.add_parser("check-config", help="validate a configuration file and summarise it")
    c.add_argument("file")
    sub.add_parser("demo", help="run the simulator demo (companion demo --help)", add_help=False)
    sub.add_parser("plot", help="plot a log directory (companion plot --help)", add_help=False)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``companion`` console script."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    # demo and plot own their arguments entirely.
    if args_list and args_list[0] == "demo":
        return _dispatch("companion.app.demo", args_list[1:])
    if args_list and args_list[0] == "plot":
        return _dispatch("companion.app.plot", args_list[1:])
    parser = _parser()
    try:
        args = parser.parse_args(args_list)
    except SystemExit as exc:
        return int(exc.code) if isinstance(exc.code, int) else EXIT_USAGE
    if args.command == "run":
        return _cmd_run(args)
    if args.command == "check-config":
        return _cmd_check_config(args)
    parser.print_help(sys.stderr)
    return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
