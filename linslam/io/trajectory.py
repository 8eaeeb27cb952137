"""Trajectory files: the CSV `id,x,y,theta` and TUM `t x y z qx qy qz qw` (for evo).

A trajectory is a pair (ids (n,) int64, poses (n, 3) float64). The CSV round trip is exact
(floats written with repr). TUM stores the heading as a quaternion about z with z = 0; reading
it back gives the heading wrapped to (-pi, pi] and equal to the written one up to rounding.
A g2o or TORO file's vertices also serve as a trajectory (`read_trajectory`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from linslam.errors import InputError
from linslam.io._lines import (
    PathLike,
    first_repeat,
    format_rows,
    id_value_rows,
    parse_floats,
    records,
    require_finite,
    source_name,
    write_lines,
)
from linslam.io.atomic import atomic_write
from linslam.io.graphs import read_graph
from linslam.types import FloatArray, IntArray

TRAJECTORY_HEADER = ("id", "x", "y", "theta")
TUM_COMMENT = "# timestamp x y z qx qy qz qw\n"


def _check_shapes(source: str, ids: object, poses: object) -> tuple[IntArray, FloatArray]:
    ids_arr = np.asarray(ids, dtype=np.int64).reshape(-1)
    poses_arr = np.asarray(poses, dtype=np.float64)
    if poses_arr.shape != (len(ids_arr), 3):
        raise InputError(
            f"cannot write poses of shape {poses_arr.shape} with {len(ids_arr)} ids", source
        )
    bad = ~np.isfinite(poses_arr).all(axis=1)
    if bad.any():
        raise InputError(f"cannot write non-finite pose {ids_arr[np.flatnonzero(bad)[0]]}", source)
    return ids_arr, poses_arr


def _check_unique_ids(source: str, ids: IntArray, lines: IntArray) -> None:
    rep = first_repeat(ids)
    if rep is not None:
        raise InputError(f"duplicate id {ids[rep]}", source, int(lines[rep]))


def write_trajectory_csv(path: PathLike, ids: object, poses: object) -> None:
    """Write `id,x,y,theta` rows (header first), atomically, floats exact."""
    ids_arr, poses_arr = _check_shapes(source_name(path), ids, poses)
    with atomic_write(os.fspath(path)) as fh:
        fh.write(",".join(TRAJECTORY_HEADER) + "\n")
        write_lines(fh, format_rows([ids_arr, poses_arr], sep=","))


def read_trajectory_csv(path: PathLike) -> tuple[IntArray, FloatArray]:
    """Read an `id,x,y,theta` CSV into (ids, poses); ids must be distinct."""
    source = source_name(path)
    ids_arr, poses, lines_arr = id_value_rows(path, TRAJECTORY_HEADER, "pose")
    _check_unique_ids(source, ids_arr, lines_arr)
    return ids_arr, poses


def write_tum(path: PathLike, ids: object, poses: object, stamps: object = None) -> None:
    """Write TUM `t x y z qx qy qz qw` lines (z = 0, rotation about z); t defaults to the ids."""
    source = source_name(path)
    ids_arr, poses_arr = _check_shapes(source, ids, poses)
    if stamps is None:
        t = ids_arr.astype(np.float64)
    else:
        t = np.asarray(stamps, dtype=np.float64).reshape(-1)
        if t.shape != ids_arr.shape or not np.isfinite(t).all():
            raise InputError(f"cannot write {t.shape[0]} stamps (finite, one per pose)", source)
    half = 0.5 * poses_arr[:, 2]
    n = len(ids_arr)
    columns = np.column_stack(
        [t, poses_arr[:, 0], poses_arr[:, 1], np.zeros(n), np.zeros(n), np.zeros(n)]
        + [np.sin(half), np.cos(half)]
    )
    with atomic_write(os.fspath(path)) as fh:
        fh.write(TUM_COMMENT)
        write_lines(fh, format_rows([columns]))


def read_tum(path: PathLike) -> tuple[FloatArray, FloatArray]:
    """Read a TUM file into (stamps, poses); the heading is the yaw of each quaternion.

    3D trajectories are projected to the plane (z dropped, yaw of the rotation kept).
    """
    source = source_name(path)
    values: list[float] = []
    lines: list[int] = []
    for line, fields in records(path):
        if len(fields) != 8:
            raise InputError(f"a TUM line expects 8 fields, got {len(fields)}", source, line)
        values.extend(parse_floats(fields, "the TUM line", source, line))
        lines.append(line)
    lines_arr = np.array(lines, dtype=np.int64)
    rows = np.array(values, dtype=np.float64).reshape(-1, 8)
    require_finite(rows, lines_arr, "the TUM line", source)
    qx, qy, qz, qw = rows[:, 4], rows[:, 5], rows[:, 6], rows[:, 7]
    zero = (qx == 0) & (qy == 0) & (qz == 0) & (qw == 0)
    if zero.any():
        raise InputError("zero quaternion", source, int(lines_arr[np.flatnonzero(zero)[0]]))
    # yaw of any (not necessarily unit) quaternion: both arguments scale with |q|^2
    with np.errstate(over="ignore", invalid="ignore"):
        yaw = np.arctan2(2.0 * (qw * qz + qx * qy), qw * qw + qx * qx - qy * qy - qz * qz)
    poses = np.column_stack([rows[:, 1], rows[:, 2], yaw])
    require_finite(poses, lines_arr, "the TUM pose (quaternion overflows)", source)
    return rows[:, 0].copy(), poses


def read_trajectory(path: PathLike) -> tuple[IntArray, FloatArray]:
    """(ids, poses) from a CSV (.csv), a TUM file (.tum, .txt) or a graph's vertices.

    TUM stamps become the ids when they are all integers, else the ids are 0..n-1.
    """
    source = source_name(path)
    suffix = Path(source).suffix.lower()
    if suffix == ".csv":
        return read_trajectory_csv(path)
    if suffix in (".tum", ".txt"):
        stamps, poses = read_tum(path)
        if np.all(stamps == np.round(stamps)) and np.all(np.abs(stamps) < 2.0**53):
            ids = stamps.astype(np.int64)
            if first_repeat(ids) is None:
                return ids, poses
        return np.arange(len(poses), dtype=np.int64), poses
    graph = read_graph(path)
    if graph.initial is None:
        raise InputError("the graph file has no vertex poses to read as a trajectory", source)
    return graph.ids.copy(), graph.initial
