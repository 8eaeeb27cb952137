"""The pose-graph objective, computed exactly as GTSAM's `graph.error()` in numpy.

For a `BetweenFactorPose2` with full information the error is
`0.5 * e^T I e` with `e = Logmap(z^-1 * (T_w_i^-1 * T_w_j))`; GTSAM 4.3 uses the true SE(2)
logarithm. This module is vectorised and needs no GTSAM, so every back-end's estimate is scored
the same way (tests check it against `gtsam.NonlinearFactorGraph.error`).
"""

from __future__ import annotations

import numpy as np

from linslam import se2
from linslam.graph import PoseGraph
from linslam.types import FloatArray


def edge_residuals(graph: PoseGraph, poses: FloatArray) -> FloatArray:
    """Tangent-space residual of every edge, shape (m, 3)."""
    return se2.edge_residual_at(poses, graph.i, graph.j, graph.measurement)


def edge_costs(graph: PoseGraph, poses: FloatArray) -> FloatArray:
    """0.5 * e^T I e per edge, shape (m,)."""
    return residual_costs(graph.information, edge_residuals(graph, poses))


def residual_costs(information: FloatArray, e: FloatArray) -> FloatArray:
    """0.5 * e^T I e per edge from the residuals e (m, 3) and the information (m, 3, 3) (the
    quadratic form written out over the symmetric information's six entries: a batched einsum
    over (m, 3, 3) costs several times more)."""
    x, y, w = e[:, 0], e[:, 1], e[:, 2]
    info = information.reshape(-1, 9)
    return 0.5 * (info[:, 0] * x * x + info[:, 4] * y * y + info[:, 8] * w * w) + (
        info[:, 1] * x * y + info[:, 2] * x * w + info[:, 5] * y * w
    )


def graph_cost(graph: PoseGraph, poses: FloatArray) -> float:
    """Sum of the edge costs: GTSAM's `graph.error` without the anchor prior.

    With the anchor prior at the estimate's own anchor pose (how our GTSAM back-ends fix the
    gauge) the prior adds exactly zero, so this equals GTSAM's figure at the optimum.
    """
    return float(edge_costs(graph, np.asarray(poses, dtype=np.float64)).sum())
