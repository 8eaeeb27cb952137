"""linslam: a benchmark harness for 2D SLAM back-ends around a linear virtual-coordinate solver.

The shared core lives here: the pose-graph model (`linslam.graph`), the estimate every back-end
returns (`linslam.estimate`), SE(2) geometry (`linslam.se2`), file formats (`linslam.io`),
metrics, the method registry and the command line.
"""

from linslam.errors import GraphError, InputError, LinslamError
from linslam.estimate import Estimate
from linslam.graph import EdgeKind, GpsFixes, PoseGraph

__all__ = [
    "EdgeKind",
    "Estimate",
    "GpsFixes",
    "GraphError",
    "InputError",
    "LinslamError",
    "PoseGraph",
]
__version__ = "0.1.0"
