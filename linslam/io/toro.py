"""TORO pose-graph files: `VERTEX2 id x y theta`, `EDGE2 i j dx dy dtheta` + information.

The measurement means the same as in g2o (pose of j in the frame of i), but the information
entries come in the order I11 I12 I22 I33 I13 I23.
"""

from __future__ import annotations

from linslam.graph import PoseGraph
from linslam.io._graphfile import TORO, read_graph_file, write_graph_file
from linslam.io._lines import PathLike
from linslam.types import FloatArray


def read_toro(path: PathLike) -> PoseGraph:
    """Read a TORO file; every edge is kept, exact duplicates included."""
    return read_graph_file(path, TORO)


def write_toro(path: PathLike, graph: PoseGraph, poses: FloatArray | None = None) -> None:
    """Write a TORO file: `poses` (else `graph.initial`) as vertices, then the edges."""
    write_graph_file(path, graph, TORO, poses)
