"""Gauss-Newton steps solved by preconditioned conjugate gradients (BEYOND THE PAPER).

`gauss_newton_solver = "pcg"`: instead of factoring the 3n x 3n Gauss-Newton normal matrix H
(the most expensive factorization of linear-best: 3 x 3 blocks, about 27 times the flops of
the node graph's scalar factor), each step runs at most `gauss_newton_cg_iterations` iterations
of conjugate gradients on H xi = -g, from xi = 0, with a block-diagonal preconditioner built
from factors that are cheap or already there:

- positions: a world-frame solve that approximates the inverse of the position block. With
  right perturbations a node's position moves by R(theta_i) (xi_x, xi_y), so H's position block
  is T^T H_pos T with T = diag(R(theta_i)) and H_pos the linear position solve's matrix (up to
  Jr^-1(e), the identity at zero residual), and T^T S T preconditions it for any S ~ H_pos^-1:
  the graph's isotropic translation Laplacian (`laplacian_preconditioner`; it does not change
  with the rotations, so it serves every step, and it is H_pos itself at zero rotation
  residual when the information is isotropic) or, with GPS rows, the position solve's own
  factor (`factor_preconditioner`, which includes the rows; it was factored at the first
  step's rotations);
- rotations: a factor of H's own rotation block (n x n, the node graph's pattern: its symbolic
  analysis is cached like every other system's).

`gauss_newton_solver = "reuse"` factors the first step exactly and preconditions the CG of every
later step with that factor instead.

Every iterate of CG from zero lowers the quadratic model, so the truncated step is a descent
direction and `gauss_newton.gauss_newton_step` halves it like the exact one. The iteration count is
fixed, not a tolerance, so the result is a deterministic function of the input.

Block-preconditioned CG fixes the local error and leaves the long-wavelength one, which costs
little in f and much in ATE, so it is a knob, not the preset; the measurements are in
experiments/evidence/linear_best_evidence.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from linslam import se2
from linslam.graph import PoseGraph
from linslam.linear.gauss_newton import EdgeSystem, edge_gradient, edge_normal_blocks
from linslam.linear.laplacian import TranslationLaplacian
from linslam.linear.sparse_solve import Solver, factorize, resolve_solver
from linslam.linear.structure import Ordering, block_pattern
from linslam.types import FloatArray

if TYPE_CHECKING:
    from linslam.linear.gps import PositionRows

#: CG stops early only when the preconditioned residual has fallen this far (relative to g)
CG_RTOL = 1e-10


@dataclass(frozen=True)
class PcgStep:
    """One truncated Gauss-Newton step."""

    delta: FloatArray
    """The step xi (n, 3), zero at the held node (T_k <- T_k Exp(xi_k))."""
    iterations: int
    """CG iterations run."""
    relative_residual: float
    """||H xi + g|| / ||g|| at the returned step (1 for xi = 0, 0 when g = 0)."""


PositionSolve = Callable[[FloatArray], FloatArray]
"""S: world-frame position residuals (N, 2) -> (N, 2), in the reduced node order of the graph's
patterns (held node removed), approximating H_pos^-1."""


def laplacian_preconditioner(laplacian: TranslationLaplacian) -> PositionSolve:
    """S = L^-1 for x and y."""
    return laplacian.solve


def factor_preconditioner(system: EdgeSystem) -> PositionSolve:
    """S = H_pos^-1 by the position solve's factor (node-major, 2 per reduced node)."""

    def solve(B: FloatArray) -> FloatArray:
        return np.reshape(system.factorization.solve(np.reshape(B, -1)), (-1, 2))

    return solve


def pcg_delta(
    graph: PoseGraph,
    poses: FloatArray,
    anchor: int | None,
    positions: PositionSolve | EdgeSystem,
    iterations: int,
    solver: Solver = "auto",
    extra: PositionRows | None = None,
    ordering: Ordering = "auto",
) -> PcgStep:
    """The Gauss-Newton step at `poses` by at most `iterations` preconditioned CG iterations.

    `positions` preconditions the position unknowns (`laplacian_preconditioner`,
    `factor_preconditioner`, built on the same graph, held node and ordering), with a factor of
    H's rotation block for the rotations; or it is an earlier step's factored Gauss-Newton
    system (`gauss_newton.factor_edge_system`, same held node and ordering), whose factor then
    preconditions the whole step. `extra` (GPS rows) adds its normal equations to H and g, as
    in the exact step.
    """
    n = graph.n_poses
    fixed = -1 if anchor is None else anchor
    backend = resolve_solver(solver)
    order = ordering if backend == "cholmod" else "natural"
    e, Ai, Aj = se2.residual_jacobians_at(poses, graph.i, graph.j, graph.measurement)
    pattern = block_pattern(graph.i, graph.j, n, 3, fixed, order)
    blocks = edge_normal_blocks(Ai, Aj, graph.information)
    H = pattern.matrix(blocks)
    g = edge_gradient(graph.i, graph.j, Ai, Aj, graph.information, e, n)
    if extra is not None:
        dH, dg = extra.pose_normal(poses)  # positions only: the rotation block is the edges'
        H, g = sp.csc_matrix(H + pattern.reduce_matrix(dH)), g + dg
    rhs = -np.asarray(pattern.gather(g), dtype=np.float64)
    if isinstance(positions, EdgeSystem):
        if positions.pattern.key != pattern.key:
            raise ValueError("pcg_delta: the factored system has a different pattern")
        x, count, residual = conjugate_gradients(
            H.T.tocsr(), rhs, positions.factorization.solve, iterations
        )
        return PcgStep(np.asarray(pattern.expand(x)).reshape(-1, 3), count, residual)
    position_solve = positions
    rotation_pattern = block_pattern(graph.i, graph.j, n, 1, fixed, order)
    rotations = factorize(
        rotation_pattern.matrix(blocks[:, 2::3, 2::3]), backend,
        "Gauss-Newton rotation block", preordered=backend == "cholmod",
        pattern_key=rotation_pattern.key,
    )
    # the rotation of each reduced node, in the reduced order the three patterns share
    N = pattern.size // 3
    rank = pattern.index[0::3]
    held = rank >= 0
    theta = np.empty(N)
    theta[rank[held] // 3] = poses[held, 2]
    c, s = np.cos(theta), np.sin(theta)

    def precondition(b: FloatArray) -> FloatArray:
        local = np.reshape(b, (N, 3))
        world = np.empty((N, 2))
        world[:, 0] = c * local[:, 0] - s * local[:, 1]
        world[:, 1] = s * local[:, 0] + c * local[:, 1]
        z = position_solve(world)
        out = np.empty((N, 3))
        out[:, 0] = c * z[:, 0] + s * z[:, 1]
        out[:, 1] = -s * z[:, 0] + c * z[:, 1]
        out[:, 2] = rotations.solve(local[:, 2])
        return out.reshape(-1)

    x, count, residual = conjugate_gradients(H.T.tocsr(), rhs, precondition, iterations)
    delta = np.asarray(pattern.expand(x), dtype=np.float64).reshape(-1, 3)
    return PcgStep(delta, count, residual)


def conjugate_gradients(
    A: sp.csr_matrix,
    b: FloatArray,
    precondition: Callable[[FloatArray], FloatArray],
    iterations: int,
    rtol: float = CG_RTOL,
) -> tuple[FloatArray, int, float]:
    """Preconditioned conjugate gradients on A x = b from x = 0 (A symmetric positive
    definite): (x, iterations run, ||b - A x|| / ||b||), stopping after `iterations` or when
    the residual has fallen below `rtol` ||b||. (SciPy's `cg` is the same recurrence; this one
    skips its per-iteration operator wrapping, which costs as much as a small graph's
    iteration.)"""
    x = np.zeros_like(b)
    norm_b = float(np.linalg.norm(b))
    if norm_b == 0.0:
        return x, 0, 0.0
    r = b.copy()
    z = precondition(r)
    p = z.copy()
    rz = float(r @ z)
    count = 0
    norm_r = norm_b
    while count < iterations:
        Ap = A @ p
        alpha = rz / float(p @ Ap)
        x += alpha * p
        r -= alpha * Ap
        count += 1
        norm_r = float(np.linalg.norm(r))
        if norm_r <= rtol * norm_b or count == iterations:
            break
        z = precondition(r)
        rz_next = float(r @ z)
        p = z + (rz_next / rz) * p
        rz = rz_next
    return x, count, norm_r / norm_b

