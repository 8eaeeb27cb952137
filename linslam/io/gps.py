"""GPS fix files: CSV `node,lat,lon,sigma_m` (vertex id, degrees, degrees, metres).

`read_gps_csv` gives (ids, lat, lon, sigma_m) as arrays; the ids are the vertex ids of the
graph file (map them with the graph's `ids` to build `GpsFixes`). The round trip is exact.
"""

from __future__ import annotations

import os

import numpy as np

from linslam.errors import InputError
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


def read_gps_csv(
    path: PathLike,
) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """Read (node ids, lat, lon, sigma_m); latitudes within +-90, longitudes within +-180."""
    source = source_name(path)
    nodes, rows, lines_arr = id_value_rows(path, GPS_HEADER, "the GPS fix")
    lat, lon, sigma = rows[:, 0].copy(), rows[:, 1].copy(), rows[:, 2].copy()
    for bad, what in (
        (np.abs(lat) > 90, "latitude outside [-90, 90]"),
        (np.abs(lon) > 180, "longitude outside [-180, 180]"),
        (~(sigma > 0), "sigma_m must be > 0"),
    ):
        if bad.any():
            raise InputError(what, source, int(lines_arr[np.flatnonzero(bad)[0]]))
    return nodes, lat, lon, sigma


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
