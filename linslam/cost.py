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
    T_i_j = se2.between(poses[graph.i], poses[graph.j])
    return se2.log(se2.between(graph.measurement, T_i_j))


def edge_costs(graph: PoseGraph, poses: FloatArray) -> FloatArray:
    """0.5 * e^T I e per edge, shape (m,)."""
    e = edge_residuals(graph, poses)
    return 0.5 * np.einsum("mi,mij,mj->m", e, graph.information, e)


def graph_cost(graph: PoseGraph, poses: FloatArray) -> float:
    """Sum of the edge costs: GTSAM's `graph.error` without the anchor prior.

    With the anchor prior at the estimate's own anchor pose (how our GTSAM back-ends fix the
    gauge) the prior adds exactly zero, so this equals GTSAM's figure at the optimum.
    """
    return float(edge_costs(graph, np.asarray(poses, dtype=np.float64)).sum())
