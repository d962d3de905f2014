"""Scalar WGS84 ENU <-> geodetic for the telemetry hot path.

``sitl_stub.geo`` (pymap3d) is the reference; it costs ~80 us a call, too slow for 50 Hz
telemetry at 200x real time. This is the same exact transform (ENU -> ECEF rotation, then
Bowring's iteration for latitude) in plain floats; tests check it against ``sitl_stub.geo``.
"""

from __future__ import annotations

import math

_A_M = 6378137.0
_F = 1.0 / 298.257223563
_E2 = _F * (2.0 - _F)
_B_M = _A_M * (1.0 - _F)
_EP2 = (_A_M * _A_M - _B_M * _B_M) / (_B_M * _B_M)


def _geodetic_to_ecef(lat_rad: float, lon_rad: float, alt_m: float) -> tuple[float, float, float]:
    s, c = math.sin(lat_rad), math.cos(lat_rad)
    n = _A_M / math.sqrt(1.0 - _E2 * s * s)
    return (
        (n + alt_m) * c * math.cos(lon_rad),
        (n + alt_m) * c * math.sin(lon_rad),
        (n * (1.0 - _E2) + alt_m) * s,
    )


class LocalFrame:
    """East-North-Up tangent plane at a geodetic origin (degrees, metres above the ellipsoid)."""

    def __init__(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        self.lat_deg, self.lon_deg, self.alt_m = lat_deg, lon_deg, alt_m
        lat, lon = math.radians(lat_deg), math.radians(lon_deg)
        self._ecef0 = _geodetic_to_ecef(lat, lon, alt_m)
        sl, cl = math.sin(lat), math.cos(lat)
        so, co = math.sin(lon), math.cos(lon)
        self._e = (-so, co, 0.0)
        self._n = (-sl * co, -sl * so, cl)
        self._u = (cl * co, cl * so, sl)

    def to_geodetic(self, e_m: float, n_m: float, u_m: float) -> tuple[float, float, float]:
        """ENU metres -> (lat_deg, lon_deg, alt_m)."""
        ex, ey, ez = self._e
        nx, ny, nz = self._n
        ux, uy, uz = self._u
        x = self._ecef0[0] + e_m * ex + n_m * nx + u_m * ux
        y = self._ecef0[1] + e_m * ey + n_m * ny + u_m * uy
        z = self._ecef0[2] + e_m * ez + n_m * nz + u_m * uz
        p = math.hypot(x, y)
        lon = math.atan2(y, x)
        # Bowring: two passes reach sub-millimetre accuracy at aircraft altitudes.
        beta = math.atan2(z, (1.0 - _F) * p)
        lat = 0.0
        for _ in range(2):
            sb, cb = math.sin(beta), math.cos(beta)
            lat = math.atan2(z + _EP2 * _B_M * sb**3, p - _E2 * _A_M * cb**3)
            beta = math.atan2((1.0 - _F) * math.sin(lat), math.cos(lat))
        s = math.sin(lat)
        n = _A_M / math.sqrt(1.0 - _E2 * s * s)
        alt = p / math.cos(lat) - n if abs(math.cos(lat)) > 1e-09 else abs(z) - _B_M
        return math.degrees(lat), math.degrees(lon), alt

    def to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m) -> ENU metres."""
        x, y, z = _geodetic_to_ecef(math.radians(lat_deg), math.radians(lon_deg), alt_m)
        dx, dy, dz = x - self._ecef0[0], y - self._ecef0[1], z - self._ecef0[2]
        e = self._e[0] * dx + self._e[1] * dy + self._e[2] * dz
        n = self._n[0] * dx + self._n[1] * dy + self._n[2] * dz
        u = self._u[0] * dx + self._u[1] * dy + self._u[2] * dz
        return e, n, u
