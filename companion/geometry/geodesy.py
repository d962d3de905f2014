"""One local tangent plane (ENU) per mission on the WGS84 ellipsoid (docs/design.md "Geodesy").

A flat-earth sphere is off by metres per kilometre; pymap3d's geodetic2enu / enu2geodetic are
exact on the ellipsoid, so an orbit far from home is still round.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymap3d
from numpy.typing import ArrayLike, NDArray

from companion.validation import finite, finite_array

_WGS84 = pymap3d.Ellipsoid.from_name("wgs84")
_SEMI_MAJOR_M = float(_WGS84.semimajor_axis)
_SEMI_MINOR_M = float(_WGS84.semiminor_axis)


@dataclass(frozen=True)
class LocalFrame:
    """ENU tangent plane at (origin_lat_deg, origin_lon_deg, origin_alt_m), WGS84 heights (m)."""

    origin_lat_deg: float
    origin_lon_deg: float
    origin_alt_m: float
    _origin_ecef: tuple[float, float, float] = field(init=False, repr=False, compare=False)
    # sin and cos of the origin's latitude and longitude, for to_enu's rotation
    _origin_trig: tuple[float, float, float, float] = field(init=False, repr=False, compare=False)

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
        phi, lam = math.radians(lat), math.radians(lon)
        trig = (math.sin(phi), math.cos(phi), math.sin(lam), math.cos(lam))
        object.__setattr__(self, "_origin_trig", trig)

    def to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> NDArray[np.float64]:
        """Geodetic (deg, deg, m) -> ENU metres relative to the origin.

        pymap3d.geodetic2enu's own steps (geodetic2ecef of both points, uvw2enu of the
        difference) in scalar floats, with the origin's ECEF and trigonometry computed once:
        within 4e-9 m (an ulp at 1e7 m) of pymap3d (tests/link/test_frames.py), 1.3 us a call
        against 5.8 us through pymap3d's functions (this runs for every vehicle sample).
        """
        phi = math.radians(finite("lat_deg", lat_deg))
        lam = math.radians(finite("lon_deg", lon_deg))
        h = finite("alt_m", alt_m)
        a, b = _SEMI_MAJOR_M, _SEMI_MINOR_M
        sin_phi, cos_phi = math.sin(phi), math.cos(phi)
        # pymap3d.geodetic2ecef: N, the prime vertical's radius of curvature
        n_m = a * a / math.hypot(a * cos_phi, b * sin_phi)
        x0, y0, z0 = self._origin_ecef
        u = (n_m + h) * cos_phi * math.cos(lam) - x0
        v = (n_m + h) * cos_phi * math.sin(lam) - y0
        w = (n_m * (b / a) ** 2 + h) * sin_phi - z0
        # pymap3d.uvw2enu
        s0, c0, sl0, cl0 = self._origin_trig
        t = cl0 * u + sl0 * v
        return np.array([-sl0 * u + cl0 * v, -s0 * t + c0 * w, c0 * t + s0 * w])

    def to_geodetic(self, pos_enu_m: ArrayLike) -> tuple[float, float, float]:
        """ENU metres relative to the origin -> geodetic (lat_deg, lon_deg, alt_m)."""
        p = finite_array("pos_enu_m", pos_enu_m, (3,))
        lat, lon, alt = pymap3d.enu2geodetic(
            p[0], p[1], p[2], self.origin_lat_deg, self.origin_lon_deg, self.origin_alt_m
        )
        return float(lat), float(lon), float(alt)
