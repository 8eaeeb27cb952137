"""Georeferenced output of `linslam solve ... --gps FIXES.csv -o OUT.csv --latlon`.

OUT.csv has the header `id,lat,lon,heading` and one row per pose: the vertex id, WGS84
latitude and longitude in degrees, and the heading in degrees clockwise from true north in
[0, 360) (the compass/NMEA course convention: 0 north, 90 east). The heading is the pose's
yaw in the planar frame turned by the meridian convergence at the pose, so it is true north,
not grid north.

Which planar estimate is georeferenced:

- the linear back-end with GPS equations gives its estimate in the GPS planar frame itself
  (`diagnostics["poses_gps"]`, in the frame named by `diagnostics["gps_frame"]`: directly with
  absolute equations, through the similarity fitted to the fixes with triangles);
- any other estimate is put on the fixes' planar frame (`GpsFixes.planar`, the transverse
  Mercator at the first fix) by the weighted rigid motion that fits it to the fixes best. For
  back-ends that already estimate in that frame (GTSAM with GPS priors, the EKF) this is the
  identity at their optimum: the GPS terms' gradient with respect to a global translation and
  rotation vanishes there, which is exactly the condition of that fit.

The rigid fit needs fixes at two distinct points at least (the similarity is only fitted to
three or more, which `linslam.io.gps` refuses when they coincide): one point (a single fix, or
fixes that all coincide) fixes the map's position but not its orientation, so the output is
refused (`require_determined_fit`) instead of picking a heading or, for coincident fixes,
collapsing every pose onto the fix.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from linslam.errors import InputError
from linslam.estimate import Estimate
from linslam.geo import LocalProjection, Projection, heading_degrees, projection_from_crs
from linslam.graph import GpsFixes, PoseGraph
from linslam.io._lines import format_rows, write_lines
from linslam.io.atomic import atomic_write
from linslam.io.gps import SAME_POINT_M
from linslam.types import FloatArray

LATLON_HEADER = ("id", "lat", "lon", "heading")


def print_gps_warnings(est: Estimate) -> None:
    """One line on stderr when the back-end skipped the GPS fixes (e.g. fewer than three)."""
    warning = est.diagnostics.get("gps_warning")
    if warning:
        print(f"linslam: warning: {est.method}: {warning}", file=sys.stderr)


def require_determined_fit(graph: PoseGraph, source: str | None = None) -> GpsFixes:
    """The graph's GPS fixes, or an `InputError` (naming their file `source`) when they leave
    the fit of an estimate to them undetermined: none, or all within `SAME_POINT_M` of one
    point."""
    gps = graph.gps
    if gps is None or len(gps) == 0:
        raise InputError("--latlon needs GPS fixes (--gps FIXES.csv)", source)
    proj = LocalProjection.at_first_fix(gps.lat, gps.lon)
    xy = gps.planar if gps.planar is not None else proj.to_planar(gps.lat, gps.lon)
    spread = float(np.hypot(*(xy - xy[0]).T).max())
    if spread < SAME_POINT_M:
        what = ("one GPS fix fixes" if len(gps) == 1 else
                f"all {len(gps)} GPS fixes lie within {SAME_POINT_M:g} m of one point: they fix")
        raise InputError(
            f"--latlon: {what} the map's position but not its orientation; the georeferenced "
            "output needs fixes at two distinct points", source,
        )
    return gps


def georeferenced_poses(graph: PoseGraph, est: Estimate) -> tuple[FloatArray, Projection]:
    """The estimate in a GPS planar frame and that frame (see the module docstring)."""
    gps = require_determined_fit(graph)
    diag = est.diagnostics
    if "poses_gps" in diag and "gps_frame" in diag:
        return np.asarray(diag["poses_gps"], dtype=np.float64), projection_from_crs(
            str(diag["gps_frame"])
        )
    from linslam.linear.gps import PlanarFixes, apply_similarity, similarity_to_fixes

    proj = LocalProjection.at_first_fix(gps.lat, gps.lon)
    xy = gps.planar if gps.planar is not None else proj.to_planar(gps.lat, gps.lon)
    fixes = PlanarFixes(gps.node, xy[:, 0] + 1j * xy[:, 1], gps.sigma_m, gps.lat, gps.lon, proj)
    fixed_at = est.poses[gps.node, :2]
    if float(np.hypot(*(fixed_at - fixed_at[0]).T).max()) < SAME_POINT_M:
        raise InputError(
            f"--latlon: the {est.method} estimate puts all {len(gps)} poses with GPS fixes within "
            f"{SAME_POINT_M:g} m of one point: the fixes cannot orient it"
        )
    a, b = similarity_to_fixes(est.poses[:, 0] + 1j * est.poses[:, 1], fixes, rigid=True)
    return apply_similarity(est.poses, a, b), proj


def write_latlon(path: str | Path, graph: PoseGraph, est: Estimate) -> None:
    """Write `id,lat,lon,heading` per pose, atomically."""
    poses, proj = georeferenced_poses(graph, est)
    lat, lon = proj.to_geodetic(poses[:, :2])
    heading = heading_degrees(proj.north_angle(lat, lon), poses[:, 2])
    with atomic_write(str(path)) as fh:
        fh.write(",".join(LATLON_HEADER) + "\n")
        write_lines(fh, format_rows([graph.ids, lat, lon, heading], sep=","))
