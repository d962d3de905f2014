"""Log lines on stderr, one line per event, in a form journald keeps well.

Not a terminal (systemd, a pipe, a file): ``<N>logger: message`` where ``<N>`` is the syslog
priority, which journald turns into the entry's PRIORITY (``SyslogLevelPrefix=yes``, its default)
so ``journalctl -p warning`` works; no timestamp (journald adds its own) and no colour codes.
A multi-line message (a traceback) is folded onto its line with `` | `` so it stays one entry.
A terminal: ``HH:MM:SS LEVEL logger: message`` with the level coloured.
"""

from __future__ import annotations

import logging
import sys
import time
from typing import Literal, TextIO

Style = Literal["auto", "journal", "human"]

# syslog(3) priorities for the stdlib levels, as sd-daemon(3) prefixes them.
_PRIORITY = {
    logging.CRITICAL: 2,
    logging.ERROR: 3,
    logging.WARNING: 4,
    logging.INFO: 6,
    logging.DEBUG: 7,
}
_COLOUR = {logging.CRITICAL: "\x1b[1;31m", logging.ERROR: "\x1b[31m", logging.WARNING: "\x1b[33m"}
_LEVELS = ("CRITICAL", "ERROR", "WARNING", "INFO", "DEBUG")


def syslog_priority(levelno: int) -> int:
    """The syslog priority (0 emerg .. 7 debug) of a stdlib level number, custom ones too."""
    for threshold in (logging.CRITICAL, logging.ERROR, logging.WARNING, logging.INFO):
        if levelno >= threshold:
            return _PRIORITY[threshold]
    return 7


class JournalFormatter(logging.Formatter):
    """``<N>name: message``, one line (sd-daemon(3) prefix style)."""

    def format(self, record: logging.LogRecord) -> str:
        text = f"{record.name}: {_message(self, record)}"
        return f"<{syslog_priority(record.levelno)}>" + _one_line(text)


class HumanFormatter(logging.Formatter):
    """``HH:MM:SS LEVEL name: message`` for a terminal; colour optional."""

    def __init__(self, colour: bool) -> None:
        super().__init__()
        self._colour = colour

    def format(self, record: logging.LogRecord) -> str:
        clock = time.strftime("%H:%M:%S", time.localtime(record.created))
        level = f"{record.levelname:<7}"
        if self._colour and record.levelno >= logging.WARNING:
            code = next(c for lv, c in _COLOUR.items() if record.levelno >= lv)
            level = code + level + "\x1b[0m"
        return f"{clock} {level} {record.name}: {_message(self, record)}"


def _message(fmt: logging.Formatter, record: logging.LogRecord) -> str:
    text = record.getMessage()
    if record.exc_info:
        text += "\n" + fmt.formatException(record.exc_info)
    if record.stack_info:
        text += "\n" + fmt.formatStack(record.stack_info)
    return text


def _one_line(text: str) -> str:
    return " | ".join(part for part in text.splitlines() if part.strip())


class _CompanionHandler(logging.StreamHandler):
    """Marks the handler setup_logging installed, so a second call replaces it."""


def setup_logging(level: str = "INFO", stream: TextIO | None = None, style: Style = "auto") -> None:
    """Send the root logger to ``stream`` (stderr) at ``level``; replaces a previous setup.

    ``style="auto"`` picks the terminal format when ``stream`` is a tty, else the journal format.
    """
    name = str(level).upper()
    if name not in _LEVELS:
        raise ValueError(f"level must be one of {', '.join(_LEVELS)}, got {level!r}")
    if style not in ("auto", "journal", "human"):
        raise ValueError(f"style must be 'auto', 'journal' or 'human', got {style!r}")
    out = stream if stream is not None else sys.stderr
    is_tty = bool(getattr(out, "isatty", lambda: False)())
    handler = _CompanionHandler(out)
    if style == "journal" or (style == "auto" and not is_tty):
        handler.setFormatter(JournalFormatter())
    else:
        handler.setFormatter(HumanFormatter(colour=is_tty))
    root = logging.getLogger()
    for old in [h for h in root.handlers if isinstance(h, _CompanionHandler)]:
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(name)
