"""linslam: a benchmark harness for 2D SLAM back-ends around a linear virtual-coordinate solver.

The shared core lives here: the pose-graph model (`linslam.graph`), the estimate every back-end
returns (`linslam.estimate`), SE(2) geometry (`linslam.se2`), file formats (`linslam.io`),
metrics, the method registry and the command line. Importing it sets the C allocator's
policy for large temporaries (`linslam.allocator`), the same for every back-end.
"""

from linslam.allocator import keep_freed_memory

keep_freed_memory()  # before the imports below allocate anything large

from linslam.errors import GraphError, InputError, LinslamError  # noqa: E402
from linslam.estimate import Estimate  # noqa: E402
from linslam.graph import EdgeKind, GpsFixes, PoseGraph  # noqa: E402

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
