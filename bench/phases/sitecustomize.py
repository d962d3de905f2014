"""bench_daemon.py --phases: where the daemon's CPU goes, per 50 Hz step (prints nothing itself).

Put on the daemon's PYTHONPATH with ``COMPANION_PHASES_OUT`` set, Python imports it at start-up.
When the daemon's loop starts (its ``gc.freeze()``), it wraps the loop's parts and the core's,
and at exit writes each part's thread CPU time per step to ``COMPANION_PHASES_OUT``. Nested
parts are indented under the part that calls them and are included in it. The figures are of
the whole run, its warm-up and the young track included. Each wrapper costs two
``thread_time`` calls (a system call each, ~0.7 us here), ~20 wrapped calls a step: the parts
are upper bounds. Wraps only what the tree has, so an older tree runs too. It would hide
another ``sitecustomize`` of the environment (this venv has none).
"""

from __future__ import annotations

import atexit
import collections
import gc
import os
import sys
import time
from collections.abc import Callable
from typing import Any

_OUT = os.environ.get("COMPANION_PHASES_OUT")
_spent: collections.Counter[str] = collections.Counter()
_calls: collections.Counter[str] = collections.Counter()

# (module, class, method, label): the label's indent is its nesting in the daemon's loop.
_PARTS = (
    ("companion.app.daemon", "Daemon", "iterate", "loop iteration"),
    ("companion.app.daemon", "Daemon", "_wait", "  select (waiting)"),
    ("companion.link.connection", "MavConnection", "recv_all", "  receive"),
    ("pymavlink.dialects.v20.ardupilotmega", "MAVLink", "decode", "    pymavlink decode"),
    ("companion.link.decode", "LinkDecoder", "handle", "  our decoder"),
    ("companion.app.daemon", "Daemon", "_dispatch", "  dispatch"),
    ("companion.core", "CompanionCore", "on_target", "    core.on_target (estimator update)"),
    ("companion.app.daemon", "Daemon", "_step", "  step"),
    ("companion.core", "CompanionCore", "step", "    core.step"),
    ("companion.estimation.estimator", "TargetEstimator", "predict", "      target now (predict)"),
    ("companion.tracking", "Tracker", "step", "      tracker (its forecasts ahead too)"),
    ("companion.radius", "RadiusPolicy", "update", "      radius and wind"),
    ("companion.envelope", "EnvelopeMonitor", "check", "      envelope"),
    ("companion.supervisor", "Supervisor", "step", "      supervisor"),
    ("companion.link.encode", "SetpointEncoder", "encode", "    encode"),
    ("companion.app.daemon", "Daemon", "_housekeeping", "  housekeeping"),
    # called from the step (setpoints) and from housekeeping (heartbeats, stream requests)
    ("companion.link.connection", "MavConnection", "send", "  send, wherever (pack, write)"),
)


def _wrap(owner: Any, name: str, label: str) -> None:
    real: Callable[..., Any] = getattr(owner, name)
    clock = time.thread_time

    def timed(*args: Any, **kwargs: Any) -> Any:
        t0 = clock()
        try:
            return real(*args, **kwargs)
        finally:
            _spent[label] += clock() - t0
            _calls[label] += 1

    setattr(owner, name, timed)


def _install() -> None:
    for module, cls, method, label in _PARTS:
        owner = getattr(sys.modules.get(module), cls, None)
        if owner is not None and hasattr(owner, method):
            _wrap(owner, method, label)


def _write() -> None:
    assert _OUT is not None
    steps = _calls["  step"]
    if not steps:
        with open(_OUT, "w", encoding="utf-8") as fh:
            fh.write("no step was timed: this tree's loop has none of the parts wrapped here\n")
        return
    lines = [f"steps {steps}, loop iterations {_calls['loop iteration']}"]
    for _, _, _, label in _PARTS:
        if _calls[label]:
            per = 1e6 * _spent[label] / steps
            lines.append(f"{label:40s} {per:8.1f} us/step  ({_calls[label]} calls)")
    with open(_OUT, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")


if _OUT:
    _freeze = gc.freeze

    def _freeze_and_install() -> None:
        gc.freeze = _freeze  # once: the daemon's loop is about to start
        _install()
        _freeze()

    gc.freeze = _freeze_and_install
    atexit.register(_write)
