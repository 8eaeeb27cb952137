"""File formats: pose graphs (g2o, TORO), trajectories (CSV, TUM), GPS fixes and edge labels.

Every reader streams its file line by line and reports problems as an `InputError` naming the
file and the 1-based line; every writer writes atomically with repr-exact floats, so a
read-write-read round trip gives identical numbers.
"""

from __future__ import annotations

from linslam.errors import InputError
from linslam.io._graphfile import G2O, TORO
from linslam.io._lines import PathLike, numbered_lines, records, source_name
from linslam.io.atomic import atomic_write
from linslam.io.g2o import read_g2o, write_g2o
from linslam.io.gps import read_gps_csv, write_gps_csv
from linslam.io.graphs import read_graph, write_graph
from linslam.io.labels import read_labels_csv, write_labels_csv
from linslam.io.toro import read_toro, write_toro
from linslam.io.trajectory import (
    read_trajectory,
    read_trajectory_csv,
    read_tum,
    write_trajectory_csv,
    write_tum,
)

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
