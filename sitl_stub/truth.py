"""Ground-truth CSV for scoring: vehicle and target true states, mode, last command.

One row per (time, vehicle). Floats are written with ``repr`` so that reading them back gives
the same numbers; an absent target leaves its columns empty (read back as None).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import IO, Any

from sitl_stub.geo import Origin, enu_to_geodetic
from sitl_stub.targets import TargetTruth
from sitl_stub.vehicles import VehicleTruth

COLUMNS = (
    "t_s",
    "sysid",
    "e_m",
    "n_m",
    "u_m",
    "lat_deg",
    "lon_deg",
    "alt_m",
    "heading_rad",
    "roll_rad",
    "pitch_rad",
    "airspeed_m_s",
    "ground_speed_m_s",
    "mode",
    "armed",
    "tgt_e_m",
    "tgt_n_m",
    "tgt_u_m",
    "tgt_lat_deg",
    "tgt_lon_deg",
    "tgt_alt_m",
    "tgt_vel_e_m_s",
    "tgt_vel_n_m_s",
    "last_command",
    # Extra columns (after the contract's) for scoring without differentiating positions.
    "vel_e_m_s",
    "vel_n_m_s",
    "vel_u_m_s",
    "turn_rate_rad_s",
    "tgt_vel_u_m_s",
    "tgt_heading_rad",
)
_TEXT = frozenset({"mode", "last_command"})
_INT = frozenset({"sysid"})
_BOOL = frozenset({"armed"})


def _num(x: float) -> str:
    if not math.isfinite(x):
        raise ValueError(f"truth values must be finite, got {x!r}")
    return repr(float(x))


class TruthLog:
    """Writes the truth CSV. ``origin`` fills the geodetic columns (left empty without it)."""

    def __init__(self, path: str | Path, origin: Origin | None = None) -> None:
        self.path = Path(path)
        self.origin = origin
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[str] | None = self.path.open("w", newline="", encoding="utf-8")
        self._writer = csv.writer(self._file)
        self._writer.writerow(COLUMNS)

    def write(
        self,
        t_s: float,
        vehicle_sysid: int,
        truth: VehicleTruth,
        mode: str,
        armed: bool,
        target: TargetTruth | None,
        last_command: str,
    ) -> None:
        if self._file is None:
            raise ValueError(f"TruthLog {self.path} is closed")
        p, v = truth.pos_enu_m, truth.vel_enu_m_s
        row: dict[str, str] = {
            "t_s": _num(t_s),
            "sysid": str(int(vehicle_sysid)),
            "e_m": _num(p[0]),
            "n_m": _num(p[1]),
            "u_m": _num(p[2]),
            "heading_rad": _num(truth.heading_rad),
            "roll_rad": _num(truth.roll_rad),
            "pitch_rad": _num(truth.pitch_rad),
            "airspeed_m_s": _num(truth.airspeed_m_s),
            "ground_speed_m_s": _num(truth.ground_speed_m_s),
            "mode": mode,
            "armed": "1" if armed else "0",
            "last_command": last_command,
            "vel_e_m_s": _num(v[0]),
            "vel_n_m_s": _num(v[1]),
            "vel_u_m_s": _num(v[2]),
            "turn_rate_rad_s": _num(truth.turn_rate_rad_s),
        }
        if self.origin is not None:
            lat, lon, alt = enu_to_geodetic(float(p[0]), float(p[1]), float(p[2]), self.origin)
            row.update(lat_deg=_num(lat), lon_deg=_num(lon), alt_m=_num(alt))
        if target is not None:
            tp, tv = target.pos_enu_m, target.vel_enu_m_s
            row.update(
                tgt_e_m=_num(tp[0]),
                tgt_n_m=_num(tp[1]),
                tgt_u_m=_num(tp[2]),
                tgt_vel_e_m_s=_num(tv[0]),
                tgt_vel_n_m_s=_num(tv[1]),
                tgt_vel_u_m_s=_num(tv[2]),
                tgt_heading_rad=_num(target.heading_rad),
            )
            if self.origin is not None:
                lat, lon, alt = enu_to_geodetic(
                    float(tp[0]), float(tp[1]), float(tp[2]), self.origin
                )
                row.update(tgt_lat_deg=_num(lat), tgt_lon_deg=_num(lon), tgt_alt_m=_num(alt))
        self._writer.writerow([row.get(c, "") for c in COLUMNS])

    def flush(self) -> None:
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> TruthLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_truth(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a truth CSV as dicts: floats, int sysid, bool armed, str texts, None if empty."""
    rows: list[dict[str, Any]] = []
    with Path(path).open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames is None or tuple(reader.fieldnames) != COLUMNS:
            raise ValueError(f"{path}: header {reader.fieldnames!r} is not the truth CSV header")
        for raw in reader:
            row: dict[str, Any] = {}
            for key, text in raw.items():
                if key in _TEXT:
                    row[key] = text
                elif text == "":
                    row[key] = None
                elif key in _INT:
                    row[key] = int(text)
                elif key in _BOOL:
                    row[key] = text == "1"
                else:
                    row[key] = float(text)
            rows.append(row)
    return rows
