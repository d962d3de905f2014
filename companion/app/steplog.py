"""steps.csv: the daemon's own view, one row per step (docs/architecture.md "Log directory").

Columns are the contract's, in its order; keys the core adds beyond them (seen in the first row)
are appended. Missing values are written empty, never as a made-up number.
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
        if not self._new:
            with self.path.open(newline="", encoding="utf-8") as f:
                self._existing = next(csv.reader(f), None)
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
