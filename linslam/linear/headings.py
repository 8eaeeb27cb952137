"""The heading solve: the headings re-estimated from the rotation measurements alone, in the
basin of the recovered rotations (BEYOND THE PAPER; `LinearConfig.heading_solve`).

The rotation part of GTSAM's objective, sum_e w_e wrap(theta_j - theta_i - theta_ij)^2 with
w_e = 1 / C_tt,e (the heading's marginal information), is linear in the headings once each
residual's multiple of 2 pi is fixed. `heading_solve` fixes it at the recovered rotations
(the residual wrapped there) and returns the exact minimiser among headings with those
multiples: one Laplacian solve on the node graph, sharing the graph's ordering and the
symbolic analysis of every other one-unknown-per-node system (`linslam.linear.laplacian`).
LAGO solves the same problem with the multiples taken along a spanning tree; here they come
from the virtual-point solution, which sees every loop at once.

Why it helps: the anchored virtual-point solution shrinks with the distance from its anchor
(`LinearConfig.anchor_choice`), so on long drifting graphs the far frames' rotations come from
tiny vectors, while the rotation measurements alone pin the relative headings of every
loop. The solve is exact only in the basin it starts in: where the far frames' relative
rotations are off by more than pi the multiples are wrong, and re-deriving them from its own
minimiser does not move it (each wrong loop's 2 pi is spread over the loop's edges). Local
anchors (`linslam.linear.partition`) supply a second start on graphs that large; both are
solved at once (`heading_solve` with several columns) and compared by `rotation_cost`.
"""

from __future__ import annotations

import numpy as np

from linslam import se2
from linslam.graph import PoseGraph
from linslam.linear.laplacian import translation_laplacian
from linslam.linear.sparse_solve import Solver
from linslam.linear.structure import Ordering
from linslam.types import FloatArray


def heading_weights(information: FloatArray) -> FloatArray:
    """1 / C_tt per edge: the information of the heading alone, the translation marginalised
    (the Schur complement I_tt - I_tp I_pp^-1 I_pt; equal to I_tt without cross terms).

    C_tt = (I_xx I_yy - I_xy^2) / det I by the adjugate, so 1 / C_tt = det I / that minor,
    and det I = minor I_tt + the cofactor terms of the heading column."""
    a, b, c = information[:, 0, 0], information[:, 0, 1], information[:, 0, 2]
    d, e, f = information[:, 1, 1], information[:, 1, 2], information[:, 2, 2]
    minor = a * d - b * b
    return np.asarray(f - (a * e * e - 2.0 * b * c * e + d * c * c) / minor, dtype=np.float64)


def rotation_cost(graph: PoseGraph, theta: FloatArray) -> FloatArray:
    """0.5 sum_e w_e wrap(theta_j - theta_i - theta_ij)^2 (the heading solve's objective, each
    residual wrapped), for headings (n,) or several candidates (n, r): a float or (r,)."""
    w = heading_weights(graph.information)
    r = _wrapped_residual(graph, theta)
    return np.asarray(0.5 * np.einsum("m,m...->...", w, r * r), dtype=np.float64)


def _wrapped_residual(graph: PoseGraph, theta: FloatArray) -> FloatArray:
    z = graph.measurement[:, 2]
    return se2.wrap_angle(theta[graph.j] - theta[graph.i] - z.reshape(-1, *[1] * (theta.ndim - 1)))


def heading_solve(
    graph: PoseGraph,
    theta: FloatArray,
    held: int,
    solver: Solver = "auto",
    ordering: Ordering = "auto",
) -> FloatArray:
    """The headings (n,) minimising sum_e w_e (theta_j - theta_i - theta_ij + 2 pi k_e)^2 with
    each k_e the multiple that wraps the residual at `theta` into [-pi, pi), node `held`'s
    heading kept (the problem fixes headings only up to a common rotation). `theta` (n, r)
    solves r candidates at once with one factorization, column by column."""
    w = heading_weights(graph.information)
    r = _wrapped_residual(graph, theta)
    laplacian = translation_laplacian(graph, held, solver, ordering, w, "the heading Laplacian")
    weighted = w * r if theta.ndim == 1 else w[:, None] * r
    return np.asarray(theta + laplacian.difference_step(graph.i, graph.j, weighted),
                      dtype=np.float64)
