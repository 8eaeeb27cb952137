"""g2o pose-graph files: `VERTEX_SE2 id x y theta`, `EDGE_SE2 i j dx dy dtheta` + information.

The information matrix is written as its upper triangle row by row (I11 I12 I13 I22 I23 I33).
Files with edges only (like manhattan.g2o) are accepted: the poses are then the ids the edges
use. `FIX id ...` marks fixed poses (the first is the default anchor). Vertex ids that are not
0..n-1 are remapped in sorted order and written back as they were.
"""

from __future__ import annotations

from linslam.graph import PoseGraph
from linslam.io._graphfile import G2O, read_graph_file, write_graph_file
from linslam.io._lines import PathLike
from linslam.types import FloatArray


def read_g2o(path: PathLike) -> PoseGraph:
    """Read a g2o file; `initial` holds the VERTEX_SE2 poses (None when there are none)."""
    return read_graph_file(path, G2O)


def write_g2o(path: PathLike, graph: PoseGraph, poses: FloatArray | None = None) -> None:
    """Write a g2o file: `poses` (else `graph.initial`) as vertices, FIX, then the edges."""
    write_graph_file(path, graph, G2O, poses)
