"""Geodetic <-> planar conversion for GPS fixes (pyproj).

The planar frame is a local transverse Mercator projection on the WGS84 ellipsoid centred at an
origin (latitude, longitude): x points east, y north, in metres. Near the origin it is
conformal and distance-preserving to better than 1e-6 over tens of kilometres, which is what the
linear back-end's similarity triangles need. Synthesis (`datasets.gps`) and the back-ends use
this same class, so a round trip planar -> lat/lon -> planar is exact to well under 1 mm.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike
from pyproj import Geod, Transformer

from linslam.types import FloatArray

#: default origin of synthesised GPS: Hangzhou
HANGZHOU = (30.27, 120.15)


@dataclass(frozen=True)
class LocalProjection:
    """Local transverse Mercator at (origin_lat, origin_lon) on WGS84."""

    origin_lat: float = HANGZHOU[0]
    """Latitude of the planar frame's origin, degrees."""
    origin_lon: float = HANGZHOU[1]
    """Longitude of the planar frame's origin, degrees."""

    @cached_property
    def _forward(self) -> Transformer:
        proj = (
            f"+proj=tmerc +lat_0={self.origin_lat!r} +lon_0={self.origin_lon!r} "
            "+k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
        )
        return Transformer.from_crs("EPSG:4326", proj, always_xy=True)

    @cached_property
    def _inverse(self) -> Transformer:
        proj = (
            f"+proj=tmerc +lat_0={self.origin_lat!r} +lon_0={self.origin_lon!r} "
            "+k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
        )
        return Transformer.from_crs(proj, "EPSG:4326", always_xy=True)

    def to_planar(self, lat: ArrayLike, lon: ArrayLike) -> FloatArray:
        """(k, 2) east/north metres of geodetic points in degrees."""
        x, y = self._forward.transform(np.asarray(lon, float), np.asarray(lat, float))
        return np.stack([np.asarray(x, float), np.asarray(y, float)], axis=-1)

    def to_geodetic(self, xy: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(lat, lon) in degrees of (k, 2) planar points."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        lon, lat = self._inverse.transform(p[:, 0], p[:, 1])
        return np.asarray(lat, float), np.asarray(lon, float)

    @classmethod
    def at_first_fix(cls, lat: ArrayLike, lon: ArrayLike) -> LocalProjection:
        """The projection centred at the first fix (the back-ends' default)."""
        la, lo = np.asarray(lat, float), np.asarray(lon, float)
        return cls(float(la[0]), float(lo[0]))


def geodesic_distance(lat1: ArrayLike, lon1: ArrayLike, lat2: ArrayLike, lon2: ArrayLike):
    """WGS84 geodesic distances in metres (pyproj.Geod)."""
    geod = Geod(ellps="WGS84")
    _, _, dist = geod.inv(np.asarray(lon1, float), np.asarray(lat1, float),
                          np.asarray(lon2, float), np.asarray(lat2, float))
    return np.asarray(dist, float)
