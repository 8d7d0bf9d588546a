"""Local NED ↔ geodetic through the home point (PX4's azimuthal-equidistant map projection)."""

from __future__ import annotations

import math
from typing import NamedTuple

EARTH_RADIUS_M = 6371000.0


class Home(NamedTuple):
    lat_deg: float
    lon_deg: float
    alt_m: float  # above mean sea level

    @classmethod
    def parse(cls, text: str) -> Home:
        """`LAT,LON,ALT` in degrees and metres, as `--home` takes it."""
        try:
            lat, lon, alt = (float(v) for v in text.split(","))
        except ValueError:
            raise ValueError(f"home must be LAT,LON,ALT (degrees, degrees, metres), got {text!r}") from None
        if not (-90.0 < lat < 90.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt)):
            raise ValueError(f"home {text!r} is outside lat (−90, 90), lon [−180, 180] or has a non-finite altitude")
        return cls(lat, lon, alt)


DEFAULT_HOME = Home(47.397742, 8.545594, 488.0)  # PX4 SITL's default home (Zürich)


def ned_to_geodetic(home: Home, north_m: float, east_m: float, down_m: float) -> tuple[float, float, float]:
    """Local NED metres → (lat°, lon°, alt m MSL)."""
    lat0, lon0 = math.radians(home.lat_deg), math.radians(home.lon_deg)
    x, y = north_m / EARTH_RADIUS_M, east_m / EARTH_RADIUS_M
    c = math.hypot(x, y)
    if c == 0.0:
        return home.lat_deg, home.lon_deg, home.alt_m - down_m
    sin_c, cos_c = math.sin(c), math.cos(c)
    lat = math.asin(cos_c * math.sin(lat0) + x * sin_c * math.cos(lat0) / c)
    lon = lon0 + math.atan2(y * sin_c, c * math.cos(lat0) * cos_c - x * math.sin(lat0) * sin_c)
    return math.degrees(lat), math.degrees(lon), home.alt_m - down_m


def geodetic_to_ned(home: Home, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
    """(lat°, lon°, alt m MSL) → local NED metres."""
    lat0, lon0 = math.radians(home.lat_deg), math.radians(home.lon_deg)
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    cos_d = math.cos(lon - lon0)
    arg = max(-1.0, min(1.0, math.sin(lat0) * math.sin(lat) + math.cos(lat0) * math.cos(lat) * cos_d))
    c = math.acos(arg)
    k = c / math.sin(c) if c != 0.0 else 1.0
    north = k * (math.cos(lat0) * math.sin(lat) - math.sin(lat0) * math.cos(lat) * cos_d) * EARTH_RADIUS_M
    east = k * math.cos(lat) * math.sin(lon - lon0) * EARTH_RADIUS_M
    return north, east, home.alt_m - alt_m
