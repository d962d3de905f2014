"""setup_logging: journald-friendly lines when not a tty, readable ones on a terminal."""

from __future__ import annotations

import io
import logging
import re
from collections.abc import Iterator

import pytest

from companion.app.logsetup import setup_logging, syslog_priority


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture(autouse=True)
def _restore_root() -> Iterator[None]:
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    yield
    root.handlers[:] = handlers
    root.setLevel(level)


def test_journal_lines_carry_syslog_priority_and_no_timestamp_or_colour() -> None:
    out = io.StringIO()
    setup_logging("DEBUG", stream=out)
    log = logging.getLogger("companion.test")
    log.debug("d")
    log.info("engaged on target %d", 2)
    log.warning("target lost")
    log.error("link lost")
    log.critical("bye")
    assert out.getvalue().splitlines() == [
        "<7>companion.test: d",
        "<6>companion.test: engaged on target 2",
        "<4>companion.test: target lost",
        "<3>companion.test: link lost",
        "<2>companion.test: bye",
    ]


def test_a_traceback_stays_one_line() -> None:
    out = io.StringIO()
    setup_logging("INFO", stream=out)
    try:
        raise RuntimeError("boom")
    except RuntimeError:
        logging.getLogger("companion.test").exception("loop failed")
    lines = out.getvalue().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("<3>companion.test: loop failed | Traceback")
    assert lines[0].endswith("RuntimeError: boom")


def test_terminal_lines_are_human_readable() -> None:
    out = _Tty()
    setup_logging("INFO", stream=out)
    logging.getLogger("companion.test").info("engaged")
    logging.getLogger("companion.test").warning("lost")
    info, warn = out.getvalue().splitlines()
    assert re.fullmatch(r"\d\d:\d\d:\d\d INFO    companion\.test: engaged", info)
    assert "\x1b[33m" in warn and warn.endswith("companion.test: lost")


def test_level_filters_and_second_setup_replaces_first() -> None:
    first, second = io.StringIO(), io.StringIO()
    setup_logging("INFO", stream=first)
    setup_logging("warning", stream=second)
    logging.getLogger("companion.test").info("quiet")
    logging.getLogger("companion.test").warning("loud")
    assert first.getvalue() == ""
    assert second.getvalue() == "<4>companion.test: loud\n"


def test_bad_arguments_are_named() -> None:
    with pytest.raises(ValueError, match=r"level.*'LOUD'"):
        setup_logging("LOUD", stream=io.StringIO())
    with pytest.raises(ValueError, match="style"):
        setup_logging("INFO", stream=io.StringIO(), style="fancy")  # type: ignore[arg-type]


def test_custom_levels_map_to_the_nearest_priority_below() -> None:
    assert syslog_priority(25) == 6
    assert syslog_priority(35) == 4
    assert syslog_priority(5) == 7
    assert syslog_priority(60) == 2
