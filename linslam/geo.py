"""Geodetic <-> planar conversion for GPS fixes (pyproj), and geodesic distances.

Two planar frames, both x east and y north (grid), in metres on the WGS84 ellipsoid:

- `LocalProjection`: a transverse Mercator projection centred at an origin (scale 1 on its
  central meridian). Near the origin it is conformal and distance-preserving to better than
  1e-6 over tens of kilometres, and it is continuous wherever the fixes are, so a set of fixes
  that straddles a UTM zone boundary is no problem in it.
- `UtmProjection`: the UTM zone (EPSG:326zz north, 327zz south) of a point, the paper's
  "UTM planar coordinate system". Its scale factor is 0.9996 on the central meridian and up to
  about 1.001 at a zone's edge, so UTM metres differ from ground metres by up to 0.1 %
  (irrelevant to similarity triangles, visible in absolute equations). The standard 6-degree
  zones are used (no Norway/Svalbard exceptions); a zone is used as is beyond its edges.

`projection_for(kind, lat, lon)` builds either at the first fix (what the linear back-end's
`gps_projection` knob picks); `projection_from_crs` rebuilds one from its `crs` string (as
recorded in an estimate's diagnostics). `geodesic_distance` is `pyproj.Geod` on WGS84, the
paper's "spherical distance formula" done exactly. Synthesis (`datasets.gps`) and the
back-ends use these same classes, so a round trip planar -> lat/lon -> planar is exact to well
under 1 mm.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cached_property
from typing import Literal, get_args

import numpy as np
from numpy.typing import ArrayLike
from pyproj import Geod, Transformer

from linslam.types import FloatArray

#: default origin of synthesised GPS: Hangzhou
HANGZHOU = (30.27, 120.15)

ProjectionKind = Literal["local", "utm"]

#: step (degrees of latitude) of the finite difference that finds true north in the plane
_NORTH_STEP_DEG = 1e-6


class _Planar:
    """Forward/inverse transforms of a planar CRS given by `crs` (set by the subclass)."""

    @property
    def crs(self) -> str:  # pragma: no cover - overridden
        raise NotImplementedError

    @cached_property
    def _forward(self) -> Transformer:
        return Transformer.from_crs("EPSG:4326", self.crs, always_xy=True)

    @cached_property
    def _inverse(self) -> Transformer:
        return Transformer.from_crs(self.crs, "EPSG:4326", always_xy=True)

    def to_planar(self, lat: ArrayLike, lon: ArrayLike) -> FloatArray:
        """(k, 2) east/north metres of geodetic points in degrees."""
        x, y = self._forward.transform(np.asarray(lon, float), np.asarray(lat, float))
        return np.stack([np.asarray(x, float), np.asarray(y, float)], axis=-1)

    def to_geodetic(self, xy: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(lat, lon) in degrees of (k, 2) planar points."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        lon, lat = self._inverse.transform(p[:, 0], p[:, 1])
        return np.asarray(lat, float), np.asarray(lon, float)

    def north_angle(self, lat: ArrayLike, lon: ArrayLike) -> FloatArray:
        """Direction of true north at each point, radians counter-clockwise from the planar
        +x (grid east) axis: pi/2 minus the meridian convergence, by a finite difference."""
        la = np.asarray(lat, float).reshape(-1)
        lo = np.asarray(lon, float).reshape(-1)
        step = np.where(la > 90 - 2 * _NORTH_STEP_DEG, -_NORTH_STEP_DEG, _NORTH_STEP_DEG)
        a = self.to_planar(la, lo)
        b = self.to_planar(la + step, lo)
        d = (b - a) * np.sign(step)[:, None]
        return np.asarray(np.arctan2(d[:, 1], d[:, 0]), float)


@dataclass(frozen=True)
class LocalProjection(_Planar):
    """Local transverse Mercator at (origin_lat, origin_lon) on WGS84 (scale 1 at the origin)."""

    origin_lat: float = HANGZHOU[0]
    """Latitude of the planar frame's origin, degrees."""
    origin_lon: float = HANGZHOU[1]
    """Longitude of the planar frame's origin (the central meridian), degrees."""

    @property
    def crs(self) -> str:
        return (
            f"+proj=tmerc +lat_0={self.origin_lat!r} +lon_0={self.origin_lon!r} "
            "+k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
        )

    @classmethod
    def at_first_fix(cls, lat: ArrayLike, lon: ArrayLike) -> LocalProjection:
        """The projection centred at the first fix (the back-ends' default)."""
        la, lo = np.asarray(lat, float).reshape(-1), np.asarray(lon, float).reshape(-1)
        return cls(float(la[0]), float(lo[0]))


@dataclass(frozen=True)
class UtmProjection(_Planar):
    """One UTM zone on WGS84 (EPSG:326zz, or 327zz in the southern hemisphere)."""

    zone: int
    """UTM zone number, 1..60 (zone z spans longitudes -180 + 6 (z - 1) to -180 + 6 z)."""
    south: bool = False
    """The southern-hemisphere variant (false northing 10,000 km)."""

    def __post_init__(self) -> None:
        if not 1 <= self.zone <= 60:
            raise ValueError(f"UTM zone must be in 1..60, got {self.zone!r}")

    @property
    def crs(self) -> str:
        return f"EPSG:{(32700 if self.south else 32600) + self.zone}"

    @classmethod
    def at(cls, lat: float, lon: float) -> UtmProjection:
        """The standard zone containing (lat, lon)."""
        zone = int(np.floor((float(lon) + 180.0) / 6.0)) % 60 + 1
        return cls(zone, float(lat) < 0)


Projection = LocalProjection | UtmProjection


def projection_for(kind: ProjectionKind, lat: ArrayLike, lon: ArrayLike) -> Projection:
    """The planar frame of `kind` at the first of the fixes (lat, lon)."""
    la, lo = np.asarray(lat, float).reshape(-1), np.asarray(lon, float).reshape(-1)
    if kind == "local":
        return LocalProjection(float(la[0]), float(lo[0]))
    if kind == "utm":
        return UtmProjection.at(float(la[0]), float(lo[0]))
    raise ValueError(f"gps_projection {kind!r}: expected one of {get_args(ProjectionKind)}")


_TMERC = re.compile(r"\+proj=tmerc \+lat_0=(\S+) \+lon_0=(\S+) \+k=1 \+x_0=0 \+y_0=0 ")
_UTM = re.compile(r"EPSG:32([67])(\d\d)$")


def projection_from_crs(crs: str) -> Projection:
    """The projection whose `crs` string is `crs` (the inverse of `.crs`)."""
    m = _TMERC.match(crs)
    if m:
        return LocalProjection(float(m.group(1)), float(m.group(2)))
    m = _UTM.match(crs)
    if m:
        return UtmProjection(int(m.group(2)), m.group(1) == "7")
    raise ValueError(f"not a linslam planar frame: {crs!r}")


def geodesic_distance(
    lat1: ArrayLike, lon1: ArrayLike, lat2: ArrayLike, lon2: ArrayLike
) -> FloatArray:
    """WGS84 geodesic distances in metres (pyproj.Geod)."""
    geod = Geod(ellps="WGS84")
    _, _, dist = geod.inv(np.asarray(lon1, float), np.asarray(lat1, float),
                          np.asarray(lon2, float), np.asarray(lat2, float))
    return np.asarray(dist, float)


def heading_degrees(north_angle: ArrayLike, yaw: ArrayLike) -> FloatArray:
    """Compass heading in degrees clockwise from true north, in [0, 360), of a pose whose yaw
    (radians, counter-clockwise from planar +x) is `yaw`, where true north points at
    `north_angle` (`_Planar.north_angle`)."""
    h = np.mod(np.degrees(np.asarray(north_angle, float) - np.asarray(yaw, float)), 360.0)
    return np.asarray(np.where(h >= 360.0, 0.0, h), float)
