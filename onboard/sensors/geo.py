"""Local test-field coordinates <-> WGS-84 latitude/longitude (tangent plane at an origin).

Good to millimetres within a few kilometres of the origin, which is all a test field needs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

WGS84_A_M = 6_378_137.0
WGS84_E2 = 6.694_379_990_14e-3


@dataclass(frozen=True, slots=True)
class GeoOrigin:
    """Where the course origin is, and which way its x axis points.

    Default: PX4 SITL's home (Zurich), the robot's forward axis to true north.
    ``altitude_msl_m`` is the height above mean sea level of the course datum ``z = 0``.
    """

    lat_deg: float = 47.397742
    lon_deg: float = 8.545594
    altitude_msl_m: float = 488.0
    geoid_separation_m: float = 47.4
    heading_deg: float = 0.0  # course +x, clockwise from true north

    def __post_init__(self) -> None:
        if not (abs(self.lat_deg) < 89.0 and abs(self.lon_deg) <= 180.0):
            raise ValueError(f"origin {self.lat_deg}, {self.lon_deg} out of range (|lat| < 89)")

    def radii_m(self) -> tuple[float, float]:
        """Meridian and prime-vertical radii of curvature at the origin."""
        s = math.sin(math.radians(self.lat_deg))
        w = math.sqrt(1.0 - WGS84_E2 * s * s)
        return WGS84_A_M * (1.0 - WGS84_E2) / w**3, WGS84_A_M / w

    def to_north_east(self, forward_m: float, left_m: float) -> tuple[float, float]:
        """Course (forward, left) -> local (north, east) metres."""
        h = math.radians(self.heading_deg)
        ch, sh = math.cos(h), math.sin(h)
        return forward_m * ch + left_m * sh, forward_m * sh - left_m * ch

    def to_lat_lon(self, north_m: float, east_m: float) -> tuple[float, float]:
        """Local (north, east) metres -> (lat_deg, lon_deg)."""
        rm, rn = self.radii_m()
        lat = self.lat_deg + math.degrees(north_m / rm)
        lon = self.lon_deg + math.degrees(east_m / (rn * math.cos(math.radians(self.lat_deg))))
        return lat, math.remainder(lon, 360.0) if abs(lon) > 180.0 else lon

    def from_lat_lon(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """(lat_deg, lon_deg) -> local (north, east) metres (inverse of :meth:`to_lat_lon`)."""
        rm, rn = self.radii_m()
        north = math.radians(lat_deg - self.lat_deg) * rm
        dlon = math.remainder(lon_deg - self.lon_deg, 360.0)
        return north, math.radians(dlon) * rn * math.cos(math.radians(self.lat_deg))
