"""Map frame <-> WGS84 latitude/longitude/altitude, exactly as CARLA's GNSS sensor converts.

CARLA (LibCarla ``carla/geom/GeoLocation.cpp``) places its world on a spherical Mercator
projection anchored at the OpenDRIVE ``<geoReference>``'s ``lat_0``/``lon_0``::

    scale      = cos(lat_0)
    (mx0, my0) = mercator(lat_0, lon_0, scale)
    mercator(lat, lon, s) = (s * R * lon_rad,  s * R * ln(tan((90 + lat_deg) * pi / 360)))
    lat/lon of a CARLA location (xc, yc, zc) = inverse_mercator(mx0 + xc, my0 - yc, scale)
    altitude = alt_0 + zc

with R = 6378137 m (WGS84 equatorial radius).  CARLA's frame is our map frame with y flipped
(`paas.maps`, FRAMES.md), so a map-frame point (x, y, z) is the CARLA location (x, -y, z): east is
+x, north is +y, and ``my0 - yc = my0 + y``.  :func:`to_map` is the exact algebraic inverse (the
round trip is limited only by float64 rounding: well below a millimetre over a town).
Every shared CARLA town has ``lat_0 = lon_0 = 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

EARTH_RADIUS_EQUA = 6378137.0
"""m, the radius CARLA's conversion uses."""


@dataclass(frozen=True)
class GeoReference:
    """The anchor of the map frame's origin: latitude and longitude in degrees, altitude in m."""

    lat_0: float = 0.0
    lon_0: float = 0.0
    alt_0: float = 0.0

    @classmethod
    def of(cls, road_map) -> GeoReference:
        """The geoReference of a RoadMap (or OpenDrive / Header); (0, 0) where the header has none."""
        header = getattr(road_map, "header", road_map)
        header = getattr(header, "header", header)  # RoadMap.odr.header or RoadMap.header
        lat = getattr(header, "lat_0", None)
        lon = getattr(header, "lon_0", None)
        return cls(float(lat or 0.0), float(lon or 0.0))

    @property
    def scale(self) -> float:
        return math.cos(math.radians(self.lat_0))

    @property
    def origin_mercator(self) -> tuple[float, float]:
        s = self.scale
        mx = s * math.radians(self.lon_0) * EARTH_RADIUS_EQUA
        my = s * EARTH_RADIUS_EQUA * math.log(math.tan((90.0 + self.lat_0) * math.pi / 360.0))
        return mx, my


def to_geodetic(ref: GeoReference, x, y, z=0.0):
    """Map-frame (x east, y north, z up; m) -> (latitude deg, longitude deg, altitude m). Arrays or floats."""
    s = ref.scale
    mx0, my0 = ref.origin_mercator
    mx = mx0 + np.asarray(x, dtype=float)
    my = my0 + np.asarray(y, dtype=float)  # CARLA: my0 - y_carla, y_carla = -y
    lon = mx * 180.0 / (math.pi * EARTH_RADIUS_EQUA * s)
    lat = 360.0 * np.arctan(np.exp(my / (EARTH_RADIUS_EQUA * s))) / math.pi - 90.0
    alt = ref.alt_0 + np.asarray(z, dtype=float)
    if np.ndim(lat) == 0:
        return float(lat), float(lon), float(alt)
    return lat, lon, alt


def to_map(ref: GeoReference, lat, lon, alt=0.0):
    """(latitude deg, longitude deg, altitude m) -> map-frame (x, y, z) in m: the inverse of :func:`to_geodetic`."""
    s = ref.scale
    mx0, my0 = ref.origin_mercator
    lat = np.asarray(lat, dtype=float)
    lon = np.asarray(lon, dtype=float)
    x = s * np.radians(lon) * EARTH_RADIUS_EQUA - mx0
    y = s * EARTH_RADIUS_EQUA * np.log(np.tan((90.0 + lat) * math.pi / 360.0)) - my0
    z = np.asarray(alt, dtype=float) - ref.alt_0
    if np.ndim(x) == 0:
        return float(x), float(y), float(z)
    return x, y, z
