"""GPS fix files: CSV `node,lat,lon,sigma_m` (vertex id, degrees, degrees, metres).

`read_gps_csv` gives (ids, lat, lon, sigma_m) as arrays; the ids are the vertex ids of the
graph file (map them with the graph's `ids` to build `GpsFixes`). The round trip is exact.

`gps_fixes_from_csv(graph, path)` is what `linslam solve --gps` reads: the fixes mapped to
poses (an id that names no pose is an error at its line) and projected to the planar frame of
the first fix (`linslam.geo.LocalProjection`), with three rules:

- a sigma_m outside `SIGMA_RANGE_M` is refused at its line (the file format itself takes any
  positive sigma, but a weight 1/sigma^2 near the limits of a double cannot be used);
- several fixes for one pose are averaged: inverse-variance weights (the maximum-likelihood
  position for independent errors, as two GPS priors on one pose would give), the mean taken
  on the unit sphere so that it is right across the antimeridian, sigma = (sum 1/sigma^2)^-1/2;
  a warning says how many poses had several;
- three or more fixes all within `SAME_POINT_M` of the first are refused: they carry no shape,
  orientation or scale (fewer than three are accepted; the linear back-end skips them, warning).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from linslam.errors import InputError
from linslam.graph import GpsFixes, PoseGraph
from linslam.io._lines import (
    PathLike,
    format_rows,
    id_value_rows,
    source_name,
    write_lines,
)
from linslam.io.atomic import atomic_write
from linslam.types import FloatArray, IntArray

GPS_HEADER = ("node", "lat", "lon", "sigma_m")

#: fixes closer than this (metres, geodesic) to the first one count as one point
SAME_POINT_M = 1e-3

#: accepted sigma_m, metres: the weight 1/sigma^2 stays within 1e-200..1e200, which leaves the
#: back-ends 1e100 of headroom to multiply it by squared residuals (Earth-sized distances are
#: below 1e15 m^2); past it the weight overflows to inf or underflows to 0
SIGMA_RANGE_M = (1e-100, 1e100)


@dataclass(frozen=True)
class GpsRecords:
    """The rows of a GPS CSV with their line numbers."""

    ids: IntArray
    lat: FloatArray
    lon: FloatArray
    sigma_m: FloatArray
    lines: IntArray
    """1-based line of each row in the file."""


def read_gps_csv(
    path: PathLike,
) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """Read (node ids, lat, lon, sigma_m); latitudes within +-90, longitudes within +-180."""
    r = read_gps_records(path)
    return r.ids, r.lat, r.lon, r.sigma_m


def read_gps_records(path: PathLike) -> GpsRecords:
    """`read_gps_csv` with the line number of each row."""
    source = source_name(path)
    nodes, rows, lines_arr = id_value_rows(path, GPS_HEADER, "the GPS fix")
    lat, lon, sigma = rows[:, 0].copy(), rows[:, 1].copy(), rows[:, 2].copy()
    for values, bad, what in (
        (lat, np.abs(lat) > 90, "latitude outside [-90, 90] (got {})"),
        (lon, np.abs(lon) > 180, "longitude outside [-180, 180] (got {})"),
        (sigma, ~(sigma > 0), "sigma_m must be > 0 (got {})"),
    ):
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise InputError(what.format(repr(float(values[row]))), source,
                             int(lines_arr[row]))
    return GpsRecords(nodes, lat, lon, sigma, lines_arr)


def _average_on_sphere(
    group: IntArray, count: int, lat: FloatArray, lon: FloatArray, weight: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Weighted mean direction of the points of each group, as (lat, lon) in degrees."""
    la, lo = np.radians(lat), np.radians(lon)
    xyz = np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], axis=1)
    mean = np.stack([np.bincount(group, weight * xyz[:, c], count) for c in range(3)], axis=1)
    lat_m = np.degrees(np.arctan2(mean[:, 2], np.hypot(mean[:, 0], mean[:, 1])))
    lon_m = np.degrees(np.arctan2(mean[:, 1], mean[:, 0]))
    return lat_m, lon_m


def gps_fixes_from_csv(graph: PoseGraph, path: PathLike) -> tuple[GpsFixes, list[str]]:
    """The fixes of the CSV at `path` for `graph`, and one-line warnings (see the module)."""
    from linslam.geo import LocalProjection, geodesic_distance

    source = source_name(path)
    rec = read_gps_records(path)
    if len(rec.ids) == 0:
        raise InputError("no GPS fixes", source)
    low, high = SIGMA_RANGE_M
    unusable = (rec.sigma_m < low) | (rec.sigma_m > high)
    if unusable.any():
        row = int(np.flatnonzero(unusable)[0])
        raise InputError(
            f"sigma_m {float(rec.sigma_m[row])!r} is outside [{low:g}, {high:g}] m: its weight "
            "1/sigma_m^2 (times the squared residuals the back-ends weigh) would overflow or "
            "underflow", source, int(rec.lines[row]),
        )
    known = graph.ids
    order = np.argsort(known)
    pos = np.clip(np.searchsorted(known[order], rec.ids), 0, len(known) - 1)
    found = known[order][pos] == rec.ids
    if not found.all():
        bad = int(np.flatnonzero(~found)[0])
        raise InputError(f"GPS fix for node {int(rec.ids[bad])}, which is not a pose of the "
                         "graph", source, int(rec.lines[bad]))
    node = order[pos]
    warnings: list[str] = []
    lat, lon, sigma = rec.lat, rec.lon, rec.sigma_m
    uniq, first, group = np.unique(node, return_index=True, return_inverse=True)
    if len(uniq) < len(node):
        # keep the order of first appearance
        rank = np.empty(len(uniq), dtype=np.int64)
        rank[np.argsort(first, kind="stable")] = np.arange(len(uniq))
        group = rank[group]
        k = len(uniq)
        w = 1.0 / sigma**2  # finite and > 0 in SIGMA_RANGE_M
        lat, lon = _average_on_sphere(group, k, lat, lon, w)
        sigma = 1.0 / np.sqrt(np.bincount(group, w, k))
        node = node[np.sort(first)]
        n_multi = int(np.count_nonzero(np.bincount(group, minlength=k) > 1))
        warnings.append(f"{source}: {n_multi} pose(s) have several GPS fixes; each pose's "
                        "fixes averaged with inverse-variance weights")
    if len(node) >= 3:
        spread = geodesic_distance(np.full(len(lat), lat[0]), np.full(len(lon), lon[0]), lat, lon)
        if float(spread.max()) < SAME_POINT_M:
            raise InputError(f"all {len(node)} GPS fixes lie at one point (within "
                             f"{SAME_POINT_M:g} m): they fix no shape, orientation or scale",
                             source)
    proj = LocalProjection.at_first_fix(lat, lon)
    fixes = GpsFixes(node=node, lat=lat, lon=lon, sigma_m=sigma,
                     planar=proj.to_planar(lat, lon))
    return fixes, warnings


def write_gps_csv(path: PathLike, ids: object, lat: object, lon: object, sigma_m: object) -> None:
    """Write `node,lat,lon,sigma_m` rows, atomically, floats exact."""
    ids_arr = np.asarray(ids, dtype=np.int64).reshape(-1)
    flat = [np.asarray(a, dtype=np.float64).reshape(-1) for a in (lat, lon, sigma_m)]
    if any(len(a) != len(ids_arr) for a in flat) or not all(np.isfinite(a).all() for a in flat):
        raise InputError(
            f"cannot write GPS fixes: {len(ids_arr)} nodes need as many finite lat, lon, sigma_m",
            source_name(path),
        )
    with atomic_write(os.fspath(path)) as fh:
        fh.write(",".join(GPS_HEADER) + "\n")
        write_lines(fh, format_rows([ids_arr, *flat], sep=","))
