"""File formats: pose graphs (g2o, TORO), trajectories (CSV, TUM), GPS fixes and edge labels.

Every reader streams its file line by line and reports problems as an `InputError` naming the
file and the 1-based line; every writer writes atomically with repr-exact floats, so a
read-write-read round trip gives identical numbers.
"""

from __future__ import annotations

from linslam.errors import InputError
from linslam.graph import PoseGraph
from linslam.io._graphfile import G2O, TORO
from linslam.io._lines import PathLike, numbered_lines, records, source_name
from linslam.io.atomic import atomic_write
from linslam.io.g2o import read_g2o, write_g2o
from linslam.io.gps import read_gps_csv, write_gps_csv
from linslam.io.labels import read_labels_csv, write_labels_csv
from linslam.io.toro import read_toro, write_toro
from linslam.io.trajectory import (
    read_trajectory,
    read_trajectory_csv,
    read_tum,
    write_trajectory_csv,
    write_tum,
)
from linslam.types import FloatArray

__all__ = [
    "atomic_write",
    "line_of_id",
    "read_g2o",
    "read_gps_csv",
    "read_graph",
    "read_labels_csv",
    "read_toro",
    "read_trajectory",
    "read_trajectory_csv",
    "read_tum",
    "write_g2o",
    "write_gps_csv",
    "write_graph",
    "write_labels_csv",
    "write_toro",
    "write_trajectory_csv",
    "write_tum",
]


def _is_toro(path: PathLike) -> bool:
    """True for `.graph` files; for other suffixes, whether the first tag is a TORO tag."""
    name = source_name(path).lower()
    if name.endswith(".graph"):
        return True
    if name.endswith(".g2o"):
        return False
    for line, fields in records(path):
        if fields[0] in TORO.tags[:2]:
            return True
        if fields[0] in G2O.tags:
            return False
        raise InputError(
            f"unknown tag {fields[0][:40]!r} (expected a g2o or TORO file)",
            source_name(path),
            line,
        )
    return False  # only blank/comment lines: read_g2o reports it


def read_graph(path: PathLike) -> PoseGraph:
    """Read a pose graph: `.g2o` as g2o, `.graph` as TORO, otherwise by its first tag."""
    return read_toro(path) if _is_toro(path) else read_g2o(path)


def line_of_id(path: PathLike, node_id: int) -> int | None:
    """The first line of `path` naming `node_id`: the first column of a CSV (`.csv`: GPS,
    trajectory), the id of a vertex line of a graph file; None when there is none.

    For error messages: it reads the file again, so call it only when something is wrong.
    """
    wanted = str(int(node_id))
    csv = source_name(path).lower().endswith(".csv")
    vertex_tags = {G2O.vertex_tag, TORO.vertex_tag}
    try:
        if csv:
            seen_header = False
            for line, text in numbered_lines(path):
                head = text.split(",", 1)[0].strip()
                if not head or head.startswith("#"):
                    continue
                if seen_header and _same_int(head, wanted):
                    return line
                seen_header = True
            return None
        for line, fields in records(path):
            if fields[0] in vertex_tags and len(fields) > 1 and _same_int(fields[1], wanted):
                return line
    except InputError:
        return None
    return None


def _same_int(text: str, wanted: str) -> bool:
    try:
        return str(int(text)) == wanted
    except ValueError:
        return False


def write_graph(path: PathLike, graph: PoseGraph, poses: FloatArray | None = None) -> None:
    """Write a pose graph, TORO for `.graph` and g2o otherwise.

    With `poses` (for example an estimate) those are written as the vertices, followed by the
    graph's edges; without, `graph.initial` when the graph has one.
    """
    if source_name(path).lower().endswith(".graph"):
        write_toro(path, graph, poses)
    else:
        write_g2o(path, graph, poses)
