"""WGS84 local tangent plane (ENU) for the simulator, written apart from companion/ on purpose.

One origin per scenario; positions inside the stub are ENU metres from it (docs/design.md, Geodesy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymap3d


@dataclass(frozen=True)
class Origin:
    """Scenario origin: geodetic latitude/longitude (deg, WGS84) and altitude (m, ellipsoid)."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        for name in ("lat_deg", "lon_deg", "alt_m"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"Origin.{name} must be finite, got {value!r}")
        if not -90.0 < self.lat_deg < 90.0:
            raise ValueError(f"Origin.lat_deg must be in (-90, 90), got {self.lat_deg!r}")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"Origin.lon_deg must be in [-180, 180], got {self.lon_deg!r}")


def enu_to_geodetic(
    e_m: float, n_m: float, u_m: float, origin: Origin
) -> tuple[float, float, float]:
    """ENU metres from ``origin`` -> (lat_deg, lon_deg, alt_m), WGS84 (pymap3d.enu2geodetic)."""
    lat, lon, alt = pymap3d.enu2geodetic(
        e_m, n_m, u_m, origin.lat_deg, origin.lon_deg, origin.alt_m, deg=True
    )
    return float(lat), float(lon), float(alt)


def geodetic_to_enu(
    lat_deg: float, lon_deg: float, alt_m: float, origin: Origin
) -> tuple[float, float, float]:
    """(lat_deg, lon_deg, alt_m), WGS84 -> ENU metres from ``origin`` (pymap3d.geodetic2enu)."""
    e, n, u = pymap3d.geodetic2enu(
        lat_deg, lon_deg, alt_m, origin.lat_deg, origin.lon_deg, origin.alt_m, deg=True
    )
    return float(e), float(n), float(u)
