"""Local <-> global conversion as PX4 does it, so that vfc places a waypoint where PX4 would.

PX4's `MapProjection` (src/lib/geo/geo.cpp): an azimuthal equidistant projection about the reference
point on a sphere of radius CONSTANTS_RADIUS_OF_EARTH = 6371000 m. A point's local (north, east) has the
length of the great-circle arc from the reference and the arc's initial bearing, so distances and bearings
from home are exact on that sphere at any range. Altitude is plain: up = alt - ref_alt.

The one place in vfc where local and global positions are converted: the autopilot, the ground station,
the mission files and the logs all call these functions.
"""

from __future__ import annotations

import math

EARTH_RADIUS_M = 6371000.0  # PX4 CONSTANTS_RADIUS_OF_EARTH


def project(ref_lat: float, ref_lon: float, lat: float, lon: float) -> tuple[float, float]:
    """(north m, east m) of (lat, lon) degrees about the reference (PX4 MapProjection::project)."""
    rlat, rlon = math.radians(ref_lat), math.radians(ref_lon)
    la, lo = math.radians(lat), math.radians(lon)
    sin_r, cos_r = math.sin(rlat), math.cos(rlat)
    sin_l, cos_l = math.sin(la), math.cos(la)
    cos_dlon = math.cos(lo - rlon)
    # c = acos(sin_r sin_l + cos_r cos_l cos_dlon) as PX4 writes it, computed by the haversine form of the
    # same angle: acos loses half the digits near 0 (1e-8 m at 100 m), this keeps them
    h = math.sin((la - rlat) / 2) ** 2 + cos_r * cos_l * math.sin((lo - rlon) / 2) ** 2
    c = 2.0 * math.asin(min(1.0, math.sqrt(h)))
    k = c / math.sin(c) if abs(c) > 0.0 else 1.0
    north = k * (cos_r * sin_l - sin_r * cos_l * cos_dlon) * EARTH_RADIUS_M
    east = k * cos_l * math.sin(lo - rlon) * EARTH_RADIUS_M
    return north, east


def reproject(ref_lat: float, ref_lon: float, north: float, east: float) -> tuple[float, float]:
    """(lat, lon) degrees of a local (north m, east m) point about the reference (MapProjection::reproject)."""
    rlat, rlon = math.radians(ref_lat), math.radians(ref_lon)
    sin_r, cos_r = math.sin(rlat), math.cos(rlat)
    x, y = north / EARTH_RADIUS_M, east / EARTH_RADIUS_M
    c = math.hypot(x, y)
    if c == 0.0:
        return ref_lat, ref_lon
    sin_c, cos_c = math.sin(c), math.cos(c)
    lat = math.asin(max(-1.0, min(1.0, cos_c * sin_r + x * sin_c * cos_r / c)))
    lon = rlon + math.atan2(y * sin_c, c * cos_r * cos_c - x * sin_r * sin_c)
    lon_deg = math.degrees(lon)
    if not -180.0 <= lon_deg <= 180.0:  # across the antimeridian (wrapping always would cost 1e-8 m)
        lon_deg = (lon_deg + 540.0) % 360.0 - 180.0
    return math.degrees(lat), lon_deg


def local_to_global(home: tuple[float, float, float], north: float, east: float,
                    up: float) -> tuple[float, float, float]:
    """(lat, lon, alt AMSL) of a point (north, east, up metres) from home (lat, lon, alt AMSL)."""
    lat, lon = reproject(home[0], home[1], north, east)
    return lat, lon, home[2] + up


def global_to_local(home: tuple[float, float, float], lat: float, lon: float,
                    alt: float) -> tuple[float, float, float]:
    """(north, east, up metres) of a global point from home; the inverse of local_to_global."""
    north, east = project(home[0], home[1], lat, lon)
    return north, east, alt - home[2]
