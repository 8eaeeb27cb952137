"""Reading and writing pose-graph files of the vertex/edge/FIX kind (g2o and TORO share it).

Both formats are one record a line: `VERTEX id x y theta`, `EDGE i j dx dy dtheta` followed by
the six distinct entries of the information matrix (in an order that differs between the
formats), and `FIX id ...`. A `GraphFormat` names the tags and the information order;
`read_graph_file`/`write_graph_file` do the rest. Reading streams the file once, collects the
fields in flat lists and converts them to arrays once; every problem is an `InputError` with
the file and line.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from linslam.errors import GraphError, InputError
from linslam.graph import PoseGraph
from linslam.io._lines import (
    PathLike,
    first_repeat,
    format_rows,
    parse_floats,
    parse_int,
    records,
    require_finite,
    shown,
    source_name,
    write_lines,
)
from linslam.io.atomic import atomic_write
from linslam.types import BoolArray, FloatArray, IntArray

FIX_TAG = "FIX"


@dataclass(frozen=True)
class GraphFormat:
    """The tags and information layout of one pose-graph file format."""

    name: str
    """Format name for messages ("g2o", "TORO")."""
    vertex_tag: str
    """Tag of a pose line `TAG id x y theta`."""
    edge_tag: str
    """Tag of an edge line `TAG i j dx dy dtheta` + six information entries."""
    info_order: tuple[tuple[int, int], ...]
    """(row, column) of each of the six information entries, in file order (upper triangle)."""

    @property
    def tags(self) -> tuple[str, ...]:
        return (self.vertex_tag, self.edge_tag, FIX_TAG)


G2O = GraphFormat("g2o", "VERTEX_SE2", "EDGE_SE2", ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)))
TORO = GraphFormat("TORO", "VERTEX2", "EDGE2", ((0, 0), (0, 1), (1, 1), (2, 2), (0, 2), (1, 2)))


def _locate(
    wanted: IntArray, ids_sorted: IntArray
) -> tuple[IntArray, BoolArray]:
    """Index of each wanted id in the sorted ids, and whether it is there at all."""
    idx = np.searchsorted(ids_sorted, wanted)
    clipped = np.minimum(idx, max(len(ids_sorted) - 1, 0))
    found = (idx < len(ids_sorted)) & (ids_sorted[clipped] == wanted)
    return clipped.astype(np.int64), found


def read_graph_file(path: PathLike, fmt: GraphFormat) -> PoseGraph:
    """Read a pose graph; vertex ids are remapped to 0..n-1 (sorted) and kept in vertex_ids."""
    source = source_name(path)
    v_ids: list[int] = []
    v_vals: list[float] = []
    v_lines: list[int] = []
    e_ends: list[int] = []
    e_vals: list[float] = []
    e_lines: list[int] = []
    fix_ids: list[int] = []
    fix_lines: list[int] = []
    vtag, etag = fmt.vertex_tag, fmt.edge_tag
    last = 0
    for line, fields in records(path):
        last = line
        tag = fields[0]
        if tag == etag:
            if len(fields) != 12:
                raise InputError(f"{etag} expects 11 fields, got {len(fields) - 1}", source, line)
            e_ends.append(parse_int(fields[1], f"{etag} vertex id", source, line))
            e_ends.append(parse_int(fields[2], f"{etag} vertex id", source, line))
            e_vals.extend(parse_floats(fields[3:], etag, source, line, first=3))
            e_lines.append(line)
        elif tag == vtag:
            if len(fields) != 5:
                raise InputError(f"{vtag} expects 4 fields, got {len(fields) - 1}", source, line)
            v_ids.append(parse_int(fields[1], f"{vtag} id", source, line))
            v_vals.extend(parse_floats(fields[2:], vtag, source, line, first=2))
            v_lines.append(line)
        elif tag == FIX_TAG:
            if len(fields) < 2:
                raise InputError(f"{FIX_TAG} expects at least 1 field, got 0", source, line)
            for text in fields[1:]:
                fix_ids.append(parse_int(text, f"{FIX_TAG} id", source, line))
                fix_lines.append(line)
        else:
            raise InputError(
                f"unknown tag {shown(tag)} (a {fmt.name} file has {', '.join(fmt.tags)})",
                source,
                line,
            )
    if not v_ids and not e_lines:
        raise InputError(f"no {vtag} or {etag} lines", source, max(last, 1))

    edge_lines = np.array(e_lines, dtype=np.int64)
    ends = np.array(e_ends, dtype=np.int64).reshape(-1, 2)
    values = np.array(e_vals, dtype=np.float64).reshape(-1, 9)
    require_finite(values, edge_lines, etag, source)
    vertex_lines = np.array(v_lines, dtype=np.int64)
    vertex_ids = np.array(v_ids, dtype=np.int64)
    vertex_poses = np.array(v_vals, dtype=np.float64).reshape(-1, 3)
    require_finite(vertex_poses, vertex_lines, vtag, source)
    fixed_ids = np.array(fix_ids, dtype=np.int64)

    initial: FloatArray | None
    if len(vertex_ids):
        rep = first_repeat(vertex_ids)
        if rep is not None:
            first = int(vertex_lines[np.flatnonzero(vertex_ids == vertex_ids[rep])[0]])
            raise InputError(
                f"duplicate {vtag} id {vertex_ids[rep]} (first on line {first})",
                source,
                int(vertex_lines[rep]),
            )
        order = np.argsort(vertex_ids, kind="stable")
        ids_sorted = vertex_ids[order]
        initial = vertex_poses[order]
        missing_why = f"which has no {vtag} line"
    else:
        ids_sorted = np.unique(ends)
        initial = None
        missing_why = f"which no {etag} line uses"

    index, found = _locate(ends, ids_sorted)
    if not found.all():
        flat = int(np.flatnonzero(~found.reshape(-1))[0])
        edge = flat // 2
        raise InputError(
            f"{etag} {ends[edge, 0]} {ends[edge, 1]} names vertex {ends.reshape(-1)[flat]}, "
            f"which has no {vtag} line",
            source,
            int(edge_lines[edge]),
        )
    fixed: IntArray | None = None
    if len(fixed_ids):
        fixed, fix_found = _locate(fixed_ids, ids_sorted)
        if not fix_found.all():
            k = int(np.flatnonzero(~fix_found)[0])
            raise InputError(
                f"{FIX_TAG} names vertex {fixed_ids[k]}, {missing_why}", source, fix_lines[k]
            )

    n = len(ids_sorted)
    m = len(edge_lines)
    information = np.empty((m, 3, 3), dtype=np.float64)
    rows = np.array([r for r, _ in fmt.info_order])
    cols = np.array([c for _, c in fmt.info_order])
    information[:, rows, cols] = values[:, 3:]
    information[:, cols, rows] = values[:, 3:]
    contiguous = n > 0 and ids_sorted[0] == 0 and ids_sorted[-1] == n - 1
    try:
        graph = PoseGraph(
            n_poses=n,
            i=index[:, 0],
            j=index[:, 1],
            measurement=values[:, :3],
            information=information,
            vertex_ids=None if contiguous else ids_sorted,
            initial=initial,
            fixed=fixed,
            name=Path(source).name,
        )
    except GraphError as err:
        if err.edge is None:
            raise err.located(source) from None
        e = err.edge
        if not contiguous:  # the model names poses by index; also give the file's ids
            a, b = ends[e]
            err = GraphError(f"{err.message} (ids {a} {b} in the file)", edge=e)
        raise err.located(source, int(edge_lines[e])) from None
    graph.remember_edge_lines(edge_lines)
    return graph


def graph_lines(graph: PoseGraph, fmt: GraphFormat, poses: FloatArray | None):
    """The lines of the file: vertices (when there are poses), FIX, then edges."""
    ids = graph.ids
    if poses is not None:
        yield from format_rows([ids, poses], fmt.vertex_tag)
    if graph.fixed is not None and len(graph.fixed):
        yield " ".join([FIX_TAG, *map(str, ids[graph.fixed].tolist())]) + "\n"
    rows = [r for r, _ in fmt.info_order]
    cols = [c for _, c in fmt.info_order]
    yield from format_rows(
        [ids[graph.i], ids[graph.j], graph.measurement, graph.information[:, rows, cols]],
        fmt.edge_tag,
    )


def write_graph_file(
    path: PathLike,
    graph: PoseGraph,
    fmt: GraphFormat,
    poses: FloatArray | None = None,
) -> None:
    """Write `graph` with its original vertex ids, atomically.

    The vertices are `poses` when given (an estimate), else `graph.initial`, else none (an
    edges-only file: poses that no edge uses are then not represented).
    """
    source = source_name(path)
    vertices = graph.initial if poses is None else np.asarray(poses, dtype=np.float64)
    if vertices is not None:
        if vertices.shape != (graph.n_poses, 3):
            raise InputError(
                f"cannot write poses of shape {vertices.shape} for a graph of "
                f"{graph.n_poses} poses",
                source,
            )
        bad = ~np.isfinite(vertices).all(axis=1)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise InputError(f"cannot write non-finite pose {graph.ids[k]}", source)
    with atomic_write(os.fspath(path)) as fh:
        write_lines(fh, graph_lines(graph, fmt, vertices))
