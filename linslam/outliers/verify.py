"""Unsupported loop closures tested against the verified graph's estimate (beyond the paper).

A loop closure on no cycle of at most `outlier_max_length` edges has no alternative transform,
so the IQR fences (`linslam.outliers.detect`) cannot judge it: "keep" lets every false closure
between unrelated places through, "drop" removes the genuine unsupported closures with them.
`outlier_unsupported="verify"` judges them by the whole graph instead of a neighbourhood:

1. the verified graph (odometry and the supported edges inside their fences, made connected
   by `detect._restore_bridges`) is solved as `linear-best` solves it: the linear back-end
   with L = 300, propagated variances and the linear position refinement, then one
   Gauss-Newton step on the edges (its normal matrix H at the linear estimate, factored once,
   serves the step and step 2);
2. each unsupported loop closure (i, j, z) gives its residual r = Log(z^-1 T_i^-1 T_j) at that
   estimate and the residual's predicted covariance S = Sigma_z + J H^-1 J^T, J = dr/d(T_i, T_j)
   (`se2.residual_jacobians`), the marginal covariance of the relative pose in the verified
   graph with the anchor held (the relative pose does not depend on the gauge);
3. it is accepted when r^T S^-1 r is at most the (1 - `outlier_verify_alpha`) quantile of
   chi2(3), and rejected otherwise.

A genuine closure's statistic then follows chi2(3) whatever the distance between i and j: on
the generator's Manhattan graphs (3500 poses, 10 % random false closures, seeds 0-2) the 557
genuine unsupported closures had median 2.3 (chi2(3): 2.37) and maximum 12.5, the 678 false
ones minimum 97. The test trusts the information matrices of the file (as the fences' floor
does): information overstated by a factor s multiplies every statistic by s. It cannot help
where the verified graph itself holds mutually consistent false closures (Vertigo's groups):
they bend the estimate that the test is made against.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2 as chi2_distribution

from linslam import se2
from linslam.cost import graph_cost
from linslam.graph import PoseGraph, require_connected
from linslam.types import BoolArray, FloatArray, IntArray

#: entries of one block of dense right-hand sides (3 columns per tested edge): 128 MiB
RHS_BLOCK_ENTRIES = 1 << 24


@dataclass(frozen=True)
class Verification:
    """The chi-square test of unsupported loop closures against the verified graph."""

    chi2: FloatArray
    """(k,) r^T S^-1 r of each tested edge (module docstring)."""
    accepted: BoolArray
    """(k,) chi2 at most `threshold`."""
    threshold: float
    """The (1 - alpha) quantile of chi2(3)."""
    cost_verified: float
    """GTSAM's objective of the verified graph at the estimate the test was made against."""
    seconds: float
    """Wall time: the verified graph's solve, the factorization and the covariances."""


def verified_estimate(graph: PoseGraph) -> FloatArray:
    """`linear-best` on `graph` (connected) up to its Gauss-Newton step, which
    `verify_unsupported` takes itself: the poses in the graph's frame."""
    # imported here: the linear back-end runs outlier removal itself (linslam.linear.backend
    # imports linslam.outliers), so a module-level import would be circular
    from linslam.linear.backend import solve_linear
    from linslam.linear.config import best_preset

    config = replace(best_preset(), position_refinement="linear")
    return solve_linear(graph, config).poses


def relative_covariances(
    J_i: FloatArray,
    J_j: FloatArray,
    i: IntArray,
    j: IntArray,
    solve_reduced: Callable[[FloatArray], NDArray[np.floating]],
    index: IntArray,
) -> FloatArray:
    """J H^-1 J^T (k, 3, 3) for k residuals with Jacobians J_i, J_j (k, 3, 3) on poses i, j.

    `solve_reduced` applies H^-1 to a block (size, r) in the reduced order; `index` maps a
    node-major unknown (3 n,) to its reduced position (-1 for the held anchor). The columns of
    J^T are solved in blocks of at most `RHS_BLOCK_ENTRIES` entries.
    """
    k = len(i)
    size = int(index.max(initial=-1)) + 1
    out = np.empty((k, 3, 3))
    per_block = max(1, RHS_BLOCK_ENTRIES // max(3 * size, 1))
    a = np.arange(3)
    for start in range(0, k, per_block):
        t = np.arange(start, min(start + per_block, k))
        kk = len(t)
        rows_i = index[3 * i[t][:, None] + a]  # (kk, 3) reduced rows of pose i's unknowns
        rows_j = index[3 * j[t][:, None] + a]
        B = np.zeros((size, 3 * kk))
        col = 3 * np.arange(kk)[:, None, None] + a[None, :, None]  # (kk, 3 rows of J, 1)
        for rows, J in ((rows_i, J_i[t]), (rows_j, J_j[t])):
            r = np.broadcast_to(rows[:, None, :], (kk, 3, 3))
            c = np.broadcast_to(col, (kk, 3, 3))
            held = r < 0
            B[r[~held], c[~held]] = J[~held]
        X = np.asarray(solve_reduced(B))  # H^-1 J^T, (size, 3 kk)
        Xb = X.reshape(size, kk, 3)
        tt = np.arange(kk)
        S = np.zeros((kk, 3, 3))
        for rows, J in ((rows_i, J_i[t]), (rows_j, J_j[t])):
            held = rows < 0
            Xi = Xb[np.where(held, 0, rows), tt[:, None], :]  # (kk, 3 unknowns, 3 columns)
            Xi[held] = 0.0
            S += J @ Xi
        out[t] = 0.5 * (S + np.swapaxes(S, 1, 2))
    return out


def verify_unsupported(
    graph: PoseGraph, kept: BoolArray, tested: IntArray, alpha: float
) -> Verification:
    """The test of the module docstring for the edges `tested` of `graph`, against the graph
    of the `kept` edges (connected when `graph` is; `SolverInputError` when it is not)."""
    from linslam.linear.refine import factor_edge_system

    t0 = time.perf_counter()
    require_connected(graph, 'outlier removal (outlier_unsupported="verify")')
    sub = graph.with_edges(kept)
    poses = verified_estimate(sub)
    e, A_i, A_j = se2.residual_jacobians_at(poses, sub.i, sub.j, sub.measurement)
    system = factor_edge_system(
        sub.i, sub.j, sub.n_poses, A_i, A_j, sub.information, e, sub.anchor,
        what="outlier verification: the verified graph's Gauss-Newton system",
    )
    cost = graph_cost(sub, poses)
    stepped = se2.compose(poses, se2.exp(system.step().reshape(-1, 3)))
    cost_stepped = graph_cost(sub, stepped)
    if cost_stepped < cost:
        poses, cost = stepped, cost_stepped
    r, J_i, J_j = se2.residual_jacobians(
        poses[graph.i[tested]], poses[graph.j[tested]], graph.measurement[tested]
    )
    S = relative_covariances(
        J_i, J_j, graph.i[tested], graph.j[tested], system.factorization.solve,
        system.pattern.index,
    ) + np.linalg.inv(graph.information[tested])
    stat = np.einsum("ka,ka->k", r, np.linalg.solve(S, r[:, :, None])[:, :, 0])
    threshold = float(chi2_distribution.ppf(1.0 - alpha, 3))
    return Verification(stat, stat <= threshold, threshold, cost, time.perf_counter() - t0)
