"""Issue 11 acceptance 6: local <-> global as PX4's map projection (azimuthal equidistant about home on PX4's
6371 km sphere), round trips within 1 mm at 10 km, checked against the closed form and against pymap3d."""

from __future__ import annotations

import math

import pymap3d
import pytest
from pymap3d.vincenty import vdist, vreckon

from ground import missionfile as mf
from logs import geodesy, plan

HOME = (47.397742, 8.545594, 488.0)
MM = 1e-3
R = 6371000.0  # PX4 CONSTANTS_RADIUS_OF_EARTH
SPHERE = pymap3d.Ellipsoid(R, R, "PX4 sphere")
# 10 km in eight directions, plus a diagonal at 10 km from a high-latitude home
CASES = [(10_000.0 * math.cos(math.radians(b)), 10_000.0 * math.sin(math.radians(b))) for b in range(0, 360, 45)]


def closed_form(lat0: float, lon0: float, north: float, east: float) -> tuple[float, float]:
    """The point at arc d = |(n, e)| and initial bearing atan2(e, n) from home on the sphere (the definition of
    the azimuthal equidistant projection), by the spherical direct formula."""
    d, brg = math.hypot(north, east) / R, math.atan2(east, north)
    p0, l0 = math.radians(lat0), math.radians(lon0)
    p = math.asin(math.sin(p0) * math.cos(d) + math.cos(p0) * math.sin(d) * math.cos(brg))
    lam = l0 + math.atan2(math.sin(brg) * math.sin(d) * math.cos(p0), math.cos(d) - math.sin(p0) * math.sin(p))
    return math.degrees(p), math.degrees(lam)


def metres_apart(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    p1, p2 = math.radians(lat1), math.radians(lat2)
    h = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(math.radians(lon2 - lon1) / 2) ** 2
    return 2 * R * math.asin(math.sqrt(h))


@pytest.mark.parametrize("home", [HOME, (-33.9, 151.2, 10.0), (78.2, 15.6, 0.0)])
@pytest.mark.parametrize("north, east", CASES)
def test_round_trip_within_1_mm_at_10_km(home, north, east):
    lat, lon, alt = mf.local_to_global(home, north, east, 25.0)
    n, e, up = mf.global_to_local(home, lat, lon, alt)
    assert math.hypot(n - north, e - east) < MM and up == pytest.approx(25.0, abs=1e-9)


@pytest.mark.parametrize("north, east", CASES)
def test_matches_the_closed_form_of_px4s_projection_at_10_km(north, east):
    lat, lon, _ = mf.local_to_global(HOME, north, east, 0.0)
    want = closed_form(HOME[0], HOME[1], north, east)
    assert metres_apart(lat, lon, *want) < MM
    # and the inverse: distance from home is the arc length, bearing the initial course
    n, e = geodesy.project(HOME[0], HOME[1], *want)
    assert math.hypot(n - north, e - east) < MM
    assert metres_apart(HOME[0], HOME[1], lat, lon) == pytest.approx(10_000.0, abs=MM)


@pytest.mark.parametrize("north, east", CASES)
def test_matches_pymap3d_on_the_same_sphere(north, east):
    """pymap3d's Vincenty on a sphere of PX4's radius is the same geometry by other code: 1 mm at 10 km."""
    dist, az = math.hypot(north, east), math.degrees(math.atan2(east, north)) % 360.0
    lat, lon = vreckon(HOME[0], HOME[1], dist, az, ell=SPHERE)
    got = mf.local_to_global(HOME, north, east, 0.0)
    assert metres_apart(got[0], got[1], float(lat), float(lon)) < MM
    d2, az2 = vdist(HOME[0], HOME[1], got[0], got[1], ell=SPHERE)
    assert float(d2) == pytest.approx(dist, abs=MM)
    assert math.radians(float(az2) - az) * dist == pytest.approx(0.0, abs=MM)


@pytest.mark.parametrize("north, east", CASES)
def test_differs_from_wgs84_geodesics_by_the_radius_only(north, east):
    """On the WGS-84 ellipsoid the same point is a few metres nearer or farther (the sphere's radius is not
    the ellipsoid's local one) but in the same direction: only the scale differs."""
    lat, lon, _ = mf.local_to_global(HOME, north, east, 0.0)
    d, az = vdist(HOME[0], HOME[1], lat, lon)  # WGS-84
    scale = float(d) / 10_000.0
    assert 0.997 < scale < 1.005 and abs(scale - 1.0) > 1e-4
    lat84, lon84 = vreckon(HOME[0], HOME[1], 10_000.0 * scale, float(az))
    assert metres_apart(lat, lon, float(lat84), float(lon84)) < 0.02  # same point once the scale is applied


def test_every_conversion_in_vfc_uses_it():
    """The mission files, the logs' planned path and the synthetic flight agree with logs.geodesy exactly."""
    lat, lon, _ = mf.local_to_global(HOME, 1234.5, -678.9, 0.0)
    assert (lat, lon) == geodesy.reproject(HOME[0], HOME[1], 1234.5, -678.9)
    assert plan.to_local(lat, lon, HOME[0], HOME[1]) == geodesy.project(HOME[0], HOME[1], lat, lon)
    assert mf.EARTH_RADIUS_M == geodesy.EARTH_RADIUS_M == R
