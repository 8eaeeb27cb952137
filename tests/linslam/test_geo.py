"""Projections and geodesy: round trips within 1 mm, zone-straddling fixes in the local frame,
frames rebuilt from their CRS strings, true north and headings."""

from __future__ import annotations

import numpy as np
import pytest

from linslam.geo import (
    LocalProjection,
    UtmProjection,
    geodesic_distance,
    heading_degrees,
    projection_for,
    projection_from_crs,
)

#: (lat, lon) origins: the equator, 60 N, on the UTM zone 31/32 boundary (6 E), 33 S
ORIGINS = [(0.0, 10.0), (60.0, 25.0), (45.0, 6.0), (-33.9, 18.4)]


def scatter(lat0: float, lon0: float, radius_m: float, k: int = 200, seed: int = 0):
    """k points within about radius_m of (lat0, lon0), as (lat, lon)."""
    rng = np.random.default_rng(seed)
    d = rng.uniform(-radius_m, radius_m, size=(k, 2))
    dlat = d[:, 1] / 111_320.0
    dlon = d[:, 0] / (111_320.0 * np.cos(np.radians(lat0)))
    return lat0 + dlat, lon0 + dlon


@pytest.mark.parametrize("kind", ["local", "utm"])
@pytest.mark.parametrize("origin", ORIGINS, ids=["equator", "60N", "zone-edge", "33S"])
def test_round_trip_within_a_millimetre(kind, origin):
    lat, lon = scatter(*origin, radius_m=50_000.0)
    proj = projection_for(kind, lat, lon)
    xy = proj.to_planar(lat, lon)
    lat2, lon2 = proj.to_geodetic(xy)
    assert geodesic_distance(lat, lon, lat2, lon2).max() < 1e-3
    # and planar -> geodetic -> planar
    assert np.abs(proj.to_planar(lat2, lon2) - xy).max() < 1e-3


def test_zone_straddling_fixes_work_in_the_local_frame():
    """Fixes on both sides of 6 E (UTM zones 31 and 32): per-fix UTM zones would jump by
    hundreds of km; the local frame at the first fix is continuous and keeps distances."""
    lat, lon = scatter(48.0, 6.0, radius_m=5_000.0, k=100, seed=1)
    assert (lon < 6).any() and (lon > 6).any()
    zones = {UtmProjection.at(a, b).zone for a, b in zip(lat, lon, strict=True)}
    assert zones == {31, 32}
    proj = projection_for("local", lat, lon)
    xy = proj.to_planar(lat, lon)
    a, b = np.triu_indices(len(lat), 1)
    planar = np.hypot(*(xy[a] - xy[b]).T)
    geodesic = geodesic_distance(lat[a], lon[a], lat[b], lon[b])
    assert np.abs(planar - geodesic).max() < 1e-6 * geodesic.max() + 1e-6
    # the first fix is the origin of the local frame
    assert np.abs(xy[0]).max() < 1e-6


def test_utm_zone_and_scale_factor():
    assert UtmProjection.at(30.27, 120.15).crs == "EPSG:32651"
    assert UtmProjection.at(-33.9, 18.4).crs == "EPSG:32734"
    assert UtmProjection.at(10.0, 180.0).zone == 1
    # UTM metres: 0.9996 on the central meridian (123 E for zone 51)
    p = UtmProjection(51)
    xy = p.to_planar([30.0, 30.0], [123.0, 123.0 + 0.01])
    d = geodesic_distance(30.0, 123.0, 30.0, 123.01)
    assert abs(np.hypot(*(xy[1] - xy[0])) / d - 0.9996) < 1e-6
    with pytest.raises(ValueError):
        UtmProjection(61)


@pytest.mark.parametrize("proj", [LocalProjection(60.0, 5.99), UtmProjection(32, False),
                                  UtmProjection(34, True)])
def test_frames_are_rebuilt_from_their_crs(proj):
    assert projection_from_crs(proj.crs) == proj
    with pytest.raises(ValueError):
        projection_from_crs("EPSG:4326")


def test_true_north_and_headings():
    proj = LocalProjection(60.0, 25.0)
    # on the central meridian grid north is true north
    assert abs(proj.north_angle([60.0], [25.0])[0] - np.pi / 2) < 1e-9
    # east of it, the convergence is about dlon * sin(lat): north turns west (counter-clockwise)
    conv = proj.north_angle([60.0], [26.0])[0] - np.pi / 2
    assert abs(conv - np.radians(1.0) * np.sin(np.radians(60.0))) < 1e-3 * abs(conv)
    # compass headings: facing grid north at the origin is 0, east 90, west 270
    n = np.full(3, np.pi / 2)
    np.testing.assert_allclose(heading_degrees(n, [np.pi / 2, 0.0, np.pi]), [0.0, 90.0, 270.0],
                               atol=1e-12)
    assert np.all(heading_degrees(n[:2], np.pi / 2 + np.array([1e-17, -1e-15])) < 360.0)
