"""steps.csv: the daemon's own view, one row per step (docs/architecture.md "Log directory").

Columns are the contract's, in its order; keys the core adds beyond them (seen in the first row)
are appended. Missing values are written empty, never as a made-up number. A restart appends to
its own file; a file whose header is not the contract's is renamed ``steps.csv.N``, kept whole.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path
from typing import TextIO

from companion.core import STEPS_CSV_COLUMNS


class StepLog:
    """Append rows to ``path`` (a new file gets the header); flushed every ``flush_interval_s``."""

    def __init__(self, path: str | Path, flush_interval_s: float = 1.0) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._new = not self.path.exists() or self.path.stat().st_size == 0
        # Appending to an earlier run's file: keep its columns, whatever this run's keys are.
        self._existing: list[str] | None = None
        self.set_aside: Path | None = None  # a file we could not append to, renamed
        if not self._new:
            self._existing = _header(self.path)
            if self._existing is None or not _ours(self._existing):
                # Not a steps.csv of these columns (another program's, an older version's,
                # not text): appending would write rows under a header they do not fit.
                self.set_aside = _free_name(self.path)
                self.path.rename(self.set_aside)
                self._new, self._existing = True, None
        self._file: TextIO | None = open(self.path, "a", newline="", encoding="utf-8")  # noqa: SIM115
        self._writer: csv.DictWriter[str] | None = None
        self._flush_interval_s = flush_interval_s
        self._last_flush_s = time.monotonic()
        self.rows = 0

    def write(self, row: dict[str, float | str]) -> None:
        if self._file is None:
            raise ValueError(f"StepLog for {str(self.path)!r} is closed")
        if self._writer is None:
            extra = [k for k in row if k not in STEPS_CSV_COLUMNS]
            self._writer = csv.DictWriter(
                self._file,
                fieldnames=self._existing or [*STEPS_CSV_COLUMNS, *extra],
                restval="",
                extrasaction="ignore",
            )
            if self._new:
                self._writer.writeheader()
        self._writer.writerow(row)
        self.rows += 1
        now = time.monotonic()
        if now - self._last_flush_s >= self._flush_interval_s:
            self._file.flush()
            self._last_flush_s = now

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def _header(path: Path) -> list[str] | None:
    """The first row of ``path``, or None when it is not UTF-8 CSV."""
    try:
        with path.open(newline="", encoding="utf-8") as f:
            return next(csv.reader(f), None)
    except (UnicodeDecodeError, csv.Error):
        return None


def _ours(header: list[str]) -> bool:
    """The contract's columns first, in order (extra keys may follow)."""
    return header[: len(STEPS_CSV_COLUMNS)] == list(STEPS_CSV_COLUMNS)


def _free_name(path: Path) -> Path:
    """``steps.csv.1``, ``.2``, ...: the first that does not exist."""
    n = 1
    while path.with_name(f"{path.name}.{n}").exists():
        n += 1
    return path.with_name(f"{path.name}.{n}")
