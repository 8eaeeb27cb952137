"""Weighted graph Laplacians of the node graph (BEYOND THE PAPER; solver plumbing).

L = sum_e w_e (e_j - e_i)(e_j - e_i)^T over the edges, by default w_e = tr(I_tt,e) / 2 (the
isotropic part of each edge's translation information), the held node's row and column removed,
in the graph's fill-reducing node order (`structure.block_pattern` with one unknown per node,
whose symbolic analysis every such Laplacian and the Gauss-Newton rotation block share):

- when every edge's translation information is isotropic (I_tt = w I, as in city10000), the
  linear position solve is a Laplacian system L' p = b for x and y together, with the weights
  w_e / det V(omega_e) of the current rotation residuals (`gauss_newton.position_system`): one
  scalar factorization of the n-node graph instead of the 2n x 2n position system's;
- with the default weights, which do not change with the rotations, one factorization
  preconditions the position unknowns of every truncated Gauss-Newton step
  (`linslam.linear.truncated`), exactly so at zero residual when the information is isotropic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from linslam.graph import PoseGraph
from linslam.linear.sparse_solve import Factorization, Solver, factorize, resolve_solver
from linslam.linear.structure import BlockPattern, Ordering, block_pattern
from linslam.types import FloatArray, IntArray

#: relative size of the anisotropic part below which I_tt counts as isotropic
ISOTROPY_TOL = 1e-12


@dataclass(frozen=True)
class TranslationLaplacian:
    """The factored isotropic translation Laplacian of a graph."""

    pattern: BlockPattern
    """The reduced scalar pattern (one unknown per node, the held node removed)."""
    factorization: Factorization
    """L factored (reduced order)."""
    weight: FloatArray
    """The edge weights (m,): w_e = tr(I_tt) / 2 unless given."""

    def solve(self, B: FloatArray) -> FloatArray:
        """L^-1 B for B (N,) or (N, r) in the reduced order."""
        return np.asarray(self.factorization.solve(B), dtype=np.float64)

    def difference_step(
        self, i: IntArray, j: IntArray, weighted_residual: FloatArray
    ) -> FloatArray:
        """argmin_d sum_e w_e |d_j - d_i + r_e|^2 with d = 0 at the held node, node-major (n,)
        or (n, r), from w_e r_e (m,) or (m, r) (w the Laplacian's weights)."""
        wr = np.asarray(weighted_residual, dtype=np.float64)
        n = len(self.pattern.index)
        columns = wr.reshape(len(wr), -1).T
        gradient = np.stack(
            [np.bincount(j, col, n) - np.bincount(i, col, n) for col in columns], axis=1
        ).reshape((n, *wr.shape[1:]))
        return np.asarray(self.pattern.expand(-self.solve(self.pattern.gather(gradient))),
                          dtype=np.float64)


def translation_weights(information: FloatArray) -> FloatArray:
    """w_e = tr(I_tt) / 2, the isotropic part of each edge's translation information."""
    return 0.5 * (information[:, 0, 0] + information[:, 1, 1])


def is_isotropic(information: FloatArray) -> bool:
    """True when every edge's translation information is w I (to `ISOTROPY_TOL`)."""
    I_tt = information[:, :2, :2]
    scale = np.abs(translation_weights(information))
    aniso = np.maximum(np.abs(I_tt[:, 0, 0] - I_tt[:, 1, 1]), np.abs(I_tt[:, 0, 1]))
    return bool(np.all(aniso <= ISOTROPY_TOL * scale))


def translation_laplacian(
    graph: PoseGraph,
    fixed: int,
    solver: Solver = "auto",
    ordering: Ordering = "auto",
    weight: FloatArray | None = None,
    what: str = "the translation Laplacian",
) -> TranslationLaplacian:
    """Factor the weighted graph Laplacian with node `fixed` held: edge weights `weight`, by
    default the isotropic translation weights tr(I_tt) / 2 (`what` names it in errors)."""
    backend = resolve_solver(solver)
    order = ordering if backend == "cholmod" else "natural"
    pattern = block_pattern(graph.i, graph.j, graph.n_poses, 1, fixed, order)
    w = translation_weights(graph.information) if weight is None else weight
    blocks = w[:, None, None] * np.array([[1.0, -1.0], [-1.0, 1.0]])
    fact = factorize(
        pattern.matrix(blocks), backend, what,
        preordered=backend == "cholmod", pattern_key=pattern.key,
    )
    return TranslationLaplacian(pattern, fact, w)
