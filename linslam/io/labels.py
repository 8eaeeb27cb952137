"""Edge label files: CSV `edge,kind` with kind odometry, loop or outlier (`EdgeKind`).

`edge` is the 0-based index of the edge in its graph file's edge order.
"""

from __future__ import annotations

import os

import numpy as np
from numpy.typing import NDArray

from linslam.errors import InputError
from linslam.graph import EdgeKind
from linslam.io._lines import PathLike, csv_rows, first_repeat, parse_int, source_name, write_lines
from linslam.io.atomic import atomic_write
from linslam.types import IntArray

LABELS_HEADER = ("edge", "kind")
_LABELS = tuple(k.label for k in EdgeKind)


def read_labels_csv(path: PathLike) -> tuple[IntArray, NDArray[np.int8]]:
    """Read (edge indices, `EdgeKind` codes); indices must be distinct and >= 0."""
    source = source_name(path)
    edges: list[int] = []
    kinds: list[int] = []
    lines: list[int] = []
    for line, fields in csv_rows(path, LABELS_HEADER):
        edges.append(parse_int(fields[0], "edge index", source, line))
        try:
            kinds.append(int(EdgeKind.parse(fields[1])))
        except ValueError as err:
            raise InputError(str(err), source, line) from None
        lines.append(line)
    edge_arr = np.array(edges, dtype=np.int64)
    lines_arr = np.array(lines, dtype=np.int64)
    if np.any(edge_arr < 0):
        k = int(np.flatnonzero(edge_arr < 0)[0])
        raise InputError(f"edge index {edge_arr[k]} is negative", source, int(lines_arr[k]))
    rep = first_repeat(edge_arr)
    if rep is not None:
        raise InputError(f"edge {edge_arr[rep]} is labelled twice", source, int(lines_arr[rep]))
    return edge_arr, np.array(kinds, dtype=np.int8)


def write_labels_csv(path: PathLike, kind: object) -> None:
    """Write one `edge,kind` row per edge (index 0..m-1), atomically."""
    codes = np.asarray(kind).reshape(-1)
    if codes.size and (
        not np.issubdtype(codes.dtype, np.integer) or codes.min() < 0 or codes.max() > 2
    ):
        raise InputError(
            "cannot write edge labels: codes must be 0 (odometry), 1 (loop) or 2 (outlier)",
            source_name(path),
        )
    with atomic_write(os.fspath(path)) as fh:
        fh.write(",".join(LABELS_HEADER) + "\n")
        write_lines(fh, (f"{e},{_LABELS[c]}\n" for e, c in enumerate(codes.tolist())))
