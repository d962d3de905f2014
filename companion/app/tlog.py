"""MAVLink telemetry log (``.tlog``) as pymavlink, MAVProxy and MAVExplorer write and read it.

Each record is an 8-byte big-endian unsigned count of microseconds since the Unix epoch followed
by one raw MAVLink packet (v1 or v2, as sent on the wire); there is no file header. Files are
opened for append, so a restarted daemon continues the same log.
"""

from __future__ import annotations

import struct
import time
from pathlib import Path
from types import TracebackType
from typing import BinaryIO

_STAMP = struct.Struct(">Q")


class TlogWriter:
    """Append timestamped raw packets; a crash loses at most ``flush_interval_s`` of records.

    Records are buffered and flushed to the OS when a write comes ``flush_interval_s`` (monotonic
    clock) after the previous flush, and on :meth:`flush` / :meth:`close`. The daemon's heartbeat
    alone writes a packet every second, so the buffer never holds much more than that interval.
    """

    def __init__(self, path: str | Path, flush_interval_s: float = 1.0) -> None:
        if not flush_interval_s >= 0.0:
            raise ValueError(f"flush_interval_s must be >= 0, got {flush_interval_s!r}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO | None = open(self.path, "ab")  # noqa: SIM115 - closed in close()
        self._flush_interval_s = flush_interval_s
        self._last_flush_s = time.monotonic()
        self.records = 0

    def write(self, raw_packet: bytes, t_unix_us: int | None = None) -> None:
        """Append one packet stamped ``t_unix_us`` (microseconds since the epoch; now if None)."""
        if self._file is None:
            raise ValueError(f"TlogWriter for {str(self.path)!r} is closed")
        if not raw_packet:
            raise ValueError("raw_packet must be a non-empty MAVLink packet, got b''")
        if t_unix_us is None:
            t_unix_us = time.time_ns() // 1000
        if not 0 <= t_unix_us < 2**64:
            raise ValueError(f"t_unix_us must be in [0, 2**64), got {t_unix_us!r}")
        self._file.write(_STAMP.pack(int(t_unix_us)) + bytes(raw_packet))
        self.records += 1
        now_s = time.monotonic()
        if now_s - self._last_flush_s >= self._flush_interval_s:
            self._file.flush()
            self._last_flush_s = now_s

    def flush(self) -> None:
        """Hand buffered records to the OS."""
        if self._file is not None:
            self._file.flush()
            self._last_flush_s = time.monotonic()

    def close(self) -> None:
        """Flush and close; further writes raise, a second close is a no-op."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
