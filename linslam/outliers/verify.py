"""Unsupported loop closures tested against the verified graph's estimate (beyond the paper).

A loop closure on no cycle of at most `outlier_max_length` edges has no alternative transform,
so the IQR fences (`linslam.outliers.detect`) cannot judge it: "keep" lets every false closure
between unrelated places through, "drop" removes the genuine unsupported closures with them.
`outlier_unsupported="verify"` judges them by the whole graph instead of a neighbourhood:

1. the verified graph (odometry and the supported edges inside their fences, made connected
   by `detect._restore_bridges`) is solved by the estimator the caller passes
   (`VerifiedEstimator`; the registry passes `linear-best` up to and with its Gauss-Newton
   step, `linslam.linear.verification`), which also returns its Gauss-Newton normal matrix H
   factored at the estimate;
2. each unsupported loop closure (i, j, z) gives its residual r = Log(z^-1 T_i^-1 T_j) at that
   estimate and the residual's predicted covariance S = Sigma_z + J H^-1 J^T, J = dr/d(T_i, T_j)
   (`se2.residual_jacobians`), the marginal covariance of the relative pose in the verified
   graph with the anchor held (the relative pose does not depend on the gauge);
3. it is accepted when r^T S^-1 r is at most the (1 - `outlier_verify_alpha`) quantile of
   chi2(3), and rejected otherwise.

A genuine closure's statistic then follows chi2(3) whatever the distance between i and j. The
test trusts the information matrices of the file (as the fences' floor does): information
overstated by a factor s multiplies every statistic by s. It cannot help where the verified
graph itself holds mutually consistent false closures (Vertigo's groups): they bend the
estimate that the test is made against.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2 as chi2_distribution

from linslam import se2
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


@dataclass(frozen=True)
class VerifiedSolution:
    """What the test needs of the verified graph: an estimate and its factored normal matrix."""

    poses: FloatArray
    """(n, 3) the estimate the residuals are taken at."""
    cost: float
    """GTSAM's objective of the verified graph at `poses`."""
    solve_reduced: Callable[[FloatArray], NDArray[np.floating]]
    """H^-1 applied to a block (size, r) in the reduced order (H: Gauss-Newton normal matrix)."""
    index: IntArray
    """(3 n,) reduced position of each node-major unknown (-1 for the held anchor)."""


VerifiedEstimator = Callable[[PoseGraph], VerifiedSolution]
"""estimate(verified graph) -> `VerifiedSolution`; the caller chooses the back-end."""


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
    graph: PoseGraph, kept: BoolArray, tested: IntArray, alpha: float,
    estimate: VerifiedEstimator,
) -> Verification:
    """The test of the module docstring for the edges `tested` of `graph`, against `estimate`
    of the graph of the `kept` edges (connected when `graph` is; `SolverInputError` when it is
    not)."""
    t0 = time.perf_counter()
    require_connected(graph, 'outlier removal (outlier_unsupported="verify")')
    solution = estimate(graph.with_edges(kept))
    poses = solution.poses
    r, J_i, J_j = se2.residual_jacobians(
        poses[graph.i[tested]], poses[graph.j[tested]], graph.measurement[tested]
    )
    S = relative_covariances(
        J_i, J_j, graph.i[tested], graph.j[tested], solution.solve_reduced, solution.index,
    ) + np.linalg.inv(graph.information[tested])
    stat = np.einsum("ka,ka->k", r, np.linalg.solve(S, r[:, :, None])[:, :, 0])
    threshold = float(chi2_distribution.ppf(1.0 - alpha, 3))
    return Verification(
        stat, stat <= threshold, threshold, solution.cost, time.perf_counter() - t0
    )
