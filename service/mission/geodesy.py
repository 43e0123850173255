"""Geodetic <-> local NED around a home origin (flat-earth tangent plane).

x north and y east use the WGS-84 meridian and prime-vertical radii of
curvature at the home latitude; z down is the depth below home:
z = -(alt - alt_home). Against an exact geodetic->ENU conversion the
horizontal error is bounded by about d^2 tan|lat0| / R + d^3 / R^2 for a
point at distance d from home (R ~ 6.37e6 m): under 0.16 m at 1 km and
45 deg latitude, under 2 mm at 100 m. Depth is taken from the altitude
difference, not from the tangent plane, because depth sensors and ground
stations report altitude relative to the surface, not to a tangent plane.
AUV missions span a few km at most; beyond ~10 km use a proper projection.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import cos, radians, sin, sqrt

__all__ = ["Home", "geodetic_to_ned", "ned_to_geodetic"]

_A = 6378137.0  # WGS-84 semi-major axis, m
_E2 = 6.69437999014e-3  # first eccentricity squared


@dataclass(frozen=True)
class Home:
    """Origin of the local NED frame: latitude, longitude (deg), altitude AMSL (m)."""

    lat: float
    lon: float
    alt: float = 0.0

    def __post_init__(self):
        for name, v in (("lat", self.lat), ("lon", self.lon), ("alt", self.alt)):
            if v != v or v in (float("inf"), float("-inf")):
                raise ValueError(f"home {name} must be finite, got {v}")
        if not -90.0 < self.lat < 90.0:
            raise ValueError(f"home latitude {self.lat} out of range (-90, 90)")
        if not -180.0 <= self.lon <= 180.0:
            raise ValueError(f"home longitude {self.lon} out of range [-180, 180]")

    def radii(self) -> tuple[float, float]:
        """(meridian radius M, prime-vertical radius N) at the home latitude."""
        s = sin(radians(self.lat))
        w = sqrt(1.0 - _E2 * s * s)
        return _A * (1.0 - _E2) / w**3, _A / w


def geodetic_to_ned(home: Home, lat: float, lon: float, alt: float) -> tuple[float, float, float]:
    m, n = home.radii()
    dlon = (lon - home.lon + 180.0) % 360.0 - 180.0  # across the antimeridian
    return (radians(lat - home.lat) * (m + home.alt), radians(dlon) * (n + home.alt) * cos(radians(home.lat)),
            -(alt - home.alt))


def ned_to_geodetic(home: Home, x: float, y: float, z: float) -> tuple[float, float, float]:
    m, n = home.radii()
    lat = home.lat + x / (m + home.alt) * 180.0 / 3.141592653589793
    lon = home.lon + y / ((n + home.alt) * cos(radians(home.lat))) * 180.0 / 3.141592653589793
    lon = (lon + 180.0) % 360.0 - 180.0
    return lat, lon, home.alt - z
