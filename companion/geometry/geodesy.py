"""One local tangent plane (ENU) per mission on the WGS84 ellipsoid (docs/design.md "Geodesy").

A flat-earth sphere is off by metres per kilometre; pymap3d's geodetic2enu / enu2geodetic are
exact on the ellipsoid, so an orbit far from home is still round.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pymap3d
from numpy.typing import ArrayLike, NDArray

from companion.validation import finite, finite_array

_WGS84 = pymap3d.Ellipsoid.from_name("wgs84")


@dataclass(frozen=True)
class LocalFrame:
    """ENU tangent plane at (origin_lat_deg, origin_lon_deg, origin_alt_m), WGS84 heights (m)."""

    origin_lat_deg: float
    origin_lon_deg: float
    origin_alt_m: float
    _origin_ecef: tuple[float, float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lat = finite("origin_lat_deg", self.origin_lat_deg)
        lon = finite("origin_lon_deg", self.origin_lon_deg)
        finite("origin_alt_m", self.origin_alt_m)
        if not -90.0 < lat < 90.0:
            raise ValueError(f"origin_lat_deg must be in (-90, 90), got {self.origin_lat_deg!r}")
        if not -180.0 <= lon <= 180.0:
            raise ValueError(f"origin_lon_deg must be in [-180, 180], got {self.origin_lon_deg!r}")
        origin = pymap3d.geodetic2ecef(lat, lon, float(self.origin_alt_m), _WGS84)
        object.__setattr__(self, "_origin_ecef", tuple(float(c) for c in origin))

    def to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> NDArray[np.float64]:
        """Geodetic (deg, deg, m) -> ENU metres relative to the origin.

        pymap3d.geodetic2enu's own steps (geodetic2ecef of both points, uvw2enu of the
        difference), with the origin's ECEF and the ellipsoid computed once: the same floats,
        at half the cost per call (it runs for every vehicle sample, 50 Hz).
        """
        x1, y1, z1 = pymap3d.geodetic2ecef(
            finite("lat_deg", lat_deg), finite("lon_deg", lon_deg), finite("alt_m", alt_m), _WGS84
        )
        x0, y0, z0 = self._origin_ecef
        lat0, lon0 = self.origin_lat_deg, self.origin_lon_deg
        e, n, u = pymap3d.uvw2enu(x1 - x0, y1 - y0, z1 - z0, lat0, lon0)
        return np.array([float(e), float(n), float(u)])

    def to_geodetic(self, pos_enu_m: ArrayLike) -> tuple[float, float, float]:
        """ENU metres relative to the origin -> geodetic (lat_deg, lon_deg, alt_m)."""
        p = finite_array("pos_enu_m", pos_enu_m, (3,))
        lat, lon, alt = pymap3d.enu2geodetic(
            p[0], p[1], p[2], self.origin_lat_deg, self.origin_lon_deg, self.origin_alt_m
        )
        return float(lat), float(lon), float(alt)
