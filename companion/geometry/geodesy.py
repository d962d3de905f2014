"""One local tangent plane (ENU) per mission on the WGS84 ellipsoid (docs/design.md "Geodesy").

A flat-earth sphere is off by metres per kilometre; pymap3d's geodetic2enu / enu2geodetic are
exact on the ellipsoid, so an orbit far from home is still round.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d
from numpy.typing import ArrayLike, NDArray

from companion.validation import finite, finite_array


@dataclass(frozen=True)
class LocalFrame:
    """ENU tangent plane at (origin_lat_deg, origin_lon_deg, origin_alt_m), WGS84 heights (m)."""

    origin_lat_deg: float
    origin_lon_deg: float
    origin_alt_m: float

    def __post_init__(self) -> None:
        lat = finite("origin_lat_deg", self.origin_lat_deg)
        lon = finite("origin_lon_deg", self.origin_lon_deg)
        finite("origin_alt_m", self.origin_alt_m)
        if not -90.0 < lat < 90.0:
            raise ValueError(f"origin_lat_deg must be in (-90, 90), got {self.origin_lat_deg!r}")
        if not -180.0 <= lon <= 180.0:
            raise ValueError(f"origin_lon_deg must be in [-180, 180], got {self.origin_lon_deg!r}")

    def to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> NDArray[np.float64]:
        """Geodetic (deg, deg, m) -> ENU metres relative to the origin."""
        e, n, u = pymap3d.geodetic2enu(
            finite("lat_deg", lat_deg),
            finite("lon_deg", lon_deg),
            finite("alt_m", alt_m),
            self.origin_lat_deg,
            self.origin_lon_deg,
            self.origin_alt_m,
        )
        return np.array([float(e), float(n), float(u)])

    def to_geodetic(self, pos_enu_m: ArrayLike) -> tuple[float, float, float]:
        """ENU metres relative to the origin -> geodetic (lat_deg, lon_deg, alt_m)."""
        p = finite_array("pos_enu_m", pos_enu_m, (3,))
        lat, lon, alt = pymap3d.enu2geodetic(
            p[0], p[1], p[2], self.origin_lat_deg, self.origin_lon_deg, self.origin_alt_m
        )
        return float(lat), float(lon), float(alt)
