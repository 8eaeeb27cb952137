"""Pose-graph files by suffix or first tag: g2o (`.g2o`) or TORO (`.graph`)."""

from __future__ import annotations

from linslam.errors import InputError
from linslam.graph import PoseGraph
from linslam.io._graphfile import G2O, TORO
from linslam.io._lines import PathLike, records, source_name
from linslam.io.g2o import read_g2o, write_g2o
from linslam.io.toro import read_toro, write_toro
from linslam.types import FloatArray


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



def write_graph(path: PathLike, graph: PoseGraph, poses: FloatArray | None = None) -> None:
    """Write a pose graph, TORO for `.graph` and g2o otherwise.

    With `poses` (for example an estimate) those are written as the vertices, followed by the
    graph's edges; without, `graph.initial` when the graph has one.
    """
    if source_name(path).lower().endswith(".graph"):
        write_toro(path, graph, poses)
    else:
        write_g2o(path, graph, poses)
