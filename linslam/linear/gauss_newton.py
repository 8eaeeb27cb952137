"""Position refinements after the paper's method (BEYOND THE PAPER; `position_refinement`; the
sequence is `linslam.linear.refinement`'s).

"linear": given the rotations theta_i recovered by Procedure 9, the positions solve a second
sparse linear least-squares problem, one 2-vector equation per edge,

    V(e_r)^-1 R(theta_z)^T (R(theta_i)^T (p_j - p_i) - t_z) + I_tt^-1 I_tr e_r = 0,  weight I_tt,

which is GTSAM's objective 0.5 e^T I e with the rotations held fixed, exactly: with e_r =
wrap(theta_j - theta_i - theta_z) fixed, the translation part of e = Log(z^-1 T_i^-1 T_j) is
V(e_r)^-1 times the translation residual in the measured frame (`se2.log_translation_inverse`),
linear in p, and completing the square over it gives the shift I_tt^-1 I_tr e_r (zero for
block-diagonal information). The anchor's position is fixed. (Without V^-1, the first-order
form this module used before, the solve after a Gauss-Newton step could raise the objective.)

"gauss-newton": then Gauss-Newton steps of the full SE(2) problem, e = Log(z^-1 T_i^-1 T_j)
with right perturbations T <- T Exp(xi): de/dxi_j = Jr^-1(e), de/dxi_i = -Jr^-1(e) Ad(T_ij^-1)
(the Jacobians of GTSAM's BetweenFactorPose2), anchor fixed. A full step can overshoot when the
linear estimate's rotations are far off, so the step is halved until GTSAM's objective
decreases (one linearisation and one solve either way; cost evaluations are cheap). Both
assemble their normal matrices from per-edge blocks (`edge_normal_blocks`) scattered into the
graph's cached `structure.BlockPattern`: the anchor's block is never formed, the unknowns are
already in the graph's fill-reducing node order, and CHOLMOD's symbolic analysis of the
pattern is reused across calls (`factor_edge_system`).

Both take optional `extra` rows (GPS equations on node positions, `linslam.linear.gps`),
added to the normal equations (then the pattern is the edges' plus the rows', factored with a
pattern-keyed symbolic analysis) and, for the Gauss-Newton step, to the objective; with an
absolute GPS row the gauge is fixed by the rows and `anchor` may be None (nothing held fixed).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from linslam import se2
from linslam.cost import graph_cost, residual_costs
from linslam.graph import PoseGraph
from linslam.linear.laplacian import is_isotropic, translation_laplacian, translation_weights
from linslam.linear.sparse_solve import Factorization, Solver, factorize, resolve_solver
from linslam.linear.structure import BlockPattern, Ordering, block_pattern, upper_flat
from linslam.types import ComplexArray, FloatArray, IntArray

if TYPE_CHECKING:
    from linslam.linear.config import GaussNewtonUpdate
    from linslam.linear.gps import PositionRows


def edge_normal_blocks(Ai: FloatArray, Aj: FloatArray, weight: FloatArray) -> FloatArray:
    """Per-edge normal blocks J^T W J (m, 2k, 2k) over (x_i, x_j), J = [Ai Aj] (m, d, 2k)."""
    J = np.concatenate([Ai, Aj], axis=2)
    return np.asarray(np.swapaxes(J, 1, 2) @ (weight @ J))


def edge_normal_upper(Ai: FloatArray, Aj: FloatArray, weight: FloatArray) -> FloatArray:
    """The upper triangles (m, k (2k + 1)) of `edge_normal_blocks`, in `np.triu_indices(2k)`
    order (`BlockPattern.upper_matrix`'s layout)."""
    blocks = edge_normal_blocks(Ai, Aj, weight)
    return np.take(blocks.reshape(len(blocks), -1), upper_flat(Ai.shape[2]), axis=1)


#: `pose_normal_upper`: the Jacobians' entries read, as flat (3 row + column) positions of a
#: 3 x 3 block: rows 0 and 1 of every column, then row 2 of the heading column (the others are 0)
_POSE_ROWS = (0, 1, 2, 3, 4, 5, 8)
#: the information matrix's upper triangle, flat positions of (0,0) (0,1) (0,2) (1,1) (1,2) (2,2)
_INFO_UPPER = (0, 1, 2, 4, 5, 8)


def pose_normal_upper(Ai: FloatArray, Aj: FloatArray, weight: FloatArray) -> FloatArray:
    """`edge_normal_upper(Ai, Aj, weight)` for SE(2) relative-pose Jacobians (m, 3, 3), whose
    heading rows are (0, 0, c) (`se2.residual_jacobians_at`: c = -1 for x_i, 1 for x_j), and
    symmetric weights (m, 3, 3) (their upper triangles are read); the entries in row 2,
    columns 0 and 1 are not read.

    Written out on per-edge columns: for each column b of J = [Ai Aj], W J[:, b] (9 products
    for a position column, 15 for the heading ones), then the upper entries (a, b), a <= b,
    as dot products of J's column a with it, two terms where a is a position column. A
    batched (m, 3, 6) matrix product reads strided 3 x 6 matrices one at a time and forms J,
    W J and the full 6 x 6 blocks before the triangle is taken; this forms the triangle
    alone, with temporaries of 18 m numbers (a first call pays for every fresh page)."""
    m = len(Ai)
    parts = np.empty((14, m))  # contiguous copies of the entries read, Ai's then Aj's
    parts[0:7] = np.take(Ai.reshape(m, 9), _POSE_ROWS, axis=1).T
    parts[7:14] = np.take(Aj.reshape(m, 9), _POSE_ROWS, axis=1).T
    flat_weight = weight.reshape(m, 9)
    w00, w01, w02, w11, w12, w22 = (flat_weight[:, q] for q in _INFO_UPPER)
    weight_rows = ((w00, w01, w02), (w01, w11, w12), (w02, w12, w22))
    # column c of J (c < 3: Ai's column c, else Aj's column c - 3): rows 0, 1 and, for the
    # heading columns 2 and 5, row 2
    xs = [parts[0], parts[1], parts[2], parts[7], parts[8], parts[9]]
    ys = [parts[3], parts[4], parts[5], parts[10], parts[11], parts[12]]
    zs = {2: parts[6], 5: parts[13]}
    wj = np.empty((3, m))  # W J[:, b]
    tmp = np.empty(m)
    upper = np.empty((m, 21))
    for b in range(6):
        for row, (wx, wy, wz) in enumerate(weight_rows):
            out = wj[row]
            np.multiply(wx, xs[b], out=out)
            out += np.multiply(wy, ys[b], out=tmp)
            if b in zs:
                out += np.multiply(wz, zs[b], out=tmp)
        for a in range(b + 1):
            out = upper[:, 6 * a - a * (a - 1) // 2 + b - a]  # (a, b) in np.triu_indices(6)
            np.multiply(xs[a], wj[0], out=out)
            out += np.multiply(ys[a], wj[1], out=tmp)
            if a in zs:
                out += np.multiply(zs[a], wj[2], out=tmp)
    return upper


def difference_normal_upper(A: FloatArray, weight: FloatArray) -> FloatArray:
    """`edge_normal_upper(-A, A, weight)` for 2 x 2 blocks A and symmetric weights: the block
    of the residual A (x_j - x_i) is [[P, -P], [-P, P]] with P = A^T W A, whose three entries
    are written out (batched 2 x 2 products cost more than the arithmetic)."""
    a00, a01, a10, a11 = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
    w00, w01, w11 = weight[:, 0, 0], weight[:, 0, 1], weight[:, 1, 1]
    wa00, wa01 = w00 * a00 + w01 * a10, w00 * a01 + w01 * a11  # (W A), row 0
    wa10, wa11 = w01 * a00 + w11 * a10, w01 * a01 + w11 * a11  # row 1
    p00, p01, p11 = a00 * wa00 + a10 * wa10, a00 * wa01 + a10 * wa11, a01 * wa01 + a11 * wa11
    # np.triu_indices(4) over (x_i, y_i, x_j, y_j): the signs of [[P, -P], [-P, P]]
    return np.stack([p00, p01, -p00, -p01, p11, -p01, -p11, p00, p01, p11], axis=1)


def edge_gradient(
    i: IntArray, j: IntArray, Ai: FloatArray, Aj: FloatArray, weight: FloatArray,
    residual: FloatArray, n: int,
) -> FloatArray:
    """g = sum_e J_e^T W_e r_e, node-major (n k,).

    Per unknown component a, the edges' terms Ai[:, :, a] . W r and Aj[:, :, a] . W r on
    contiguous columns, summed per node by one `np.bincount` over each end (2 k bincounts of m
    terms; no (2 m k) index array)."""
    m, d, k = Ai.shape
    Wr = np.ascontiguousarray(np.einsum("mab,mb->am", weight, residual))  # (d, m)
    Ai_rows = np.ascontiguousarray(Ai.reshape(m, d * k).T)  # row r k + a: Ai[:, r, a]
    Aj_rows = np.ascontiguousarray(Aj.reshape(m, d * k).T)
    g = np.empty((n, k))
    tmp = np.empty(m)
    for a in range(k):
        term_i, term_j = Ai_rows[a] * Wr[0], Aj_rows[a] * Wr[0]
        for r in range(1, d):
            term_i += np.multiply(Ai_rows[r * k + a], Wr[r], out=tmp)
            term_j += np.multiply(Aj_rows[r * k + a], Wr[r], out=tmp)
        g[:, a] = np.bincount(i, term_i, n) + np.bincount(j, term_j, n)
    return g.reshape(-1)


def assemble_normal(
    i: IntArray,
    j: IntArray,
    Ai: FloatArray,
    Aj: FloatArray,
    weight: FloatArray,
    residual: FloatArray,
    n: int,
) -> tuple[sp.csc_matrix, FloatArray]:
    """Normal equations of sum_e ||Ai_e x_i + Aj_e x_j + residual_e||^2_{weight_e}.

    Blocks are (m, d, k) for d-dimensional residuals and k unknowns per node; returns
    (H, g) with H = sum J^T W J (size n k, node-major, no unknown held) and g = sum J^T W r,
    so the step is -H^-1 g. (`factor_edge_system` factors the same system without forming the
    full H.)
    """
    k = Ai.shape[2]
    blocks = edge_normal_blocks(Ai, Aj, weight)
    local = np.concatenate([(k * i)[:, None] + np.arange(k), (k * j)[:, None] + np.arange(k)], 1)
    rows = np.broadcast_to(local[:, :, None], blocks.shape).ravel()
    cols = np.broadcast_to(local[:, None, :], blocks.shape).ravel()
    H = sp.coo_matrix((blocks.ravel(), (rows, cols)), shape=(n * k, n * k)).tocsc()
    return H, edge_gradient(i, j, Ai, Aj, weight, residual, n)


@dataclass(frozen=True)
class EdgeSystem:
    """The factored normal equations of edge terms, in the graph's reduced pattern."""

    pattern: BlockPattern
    """The reduced, fill-reducing-ordered pattern (`structure.block_pattern`)."""
    factorization: Factorization
    """H factored (reduced order)."""
    gradient: FloatArray
    """g = sum J^T W r, node-major (n k,)."""
    cost: float | None = None
    """The edge terms' objective at the linearisation point, sum 0.5 r^T W r, when the
    builder computed it (`gauss_newton_system`: GTSAM's objective, from the same residuals)."""

    def step(self) -> FloatArray:
        """The Gauss-Newton step x = -H^-1 g, node-major (n k,), zero at the held node."""
        x = -self.factorization.solve(self.pattern.gather(self.gradient))
        return np.asarray(self.pattern.expand(x), dtype=np.float64)


def edge_pattern(
    i: IntArray, j: IntArray, n: int, k: int, fixed: int | None, solver: Solver = "auto",
    ordering: Ordering = "auto",
) -> BlockPattern:
    """The graph's cached reduced pattern for k unknowns per node, node `fixed` held (None:
    nothing), in the fill-reducing node order with CHOLMOD, else in the natural one."""
    order = ordering if resolve_solver(solver) == "cholmod" else "natural"
    return block_pattern(i, j, n, k, -1 if fixed is None else fixed, order)


def factor_assembled(
    pattern: BlockPattern,
    H: sp.csc_matrix,
    g: FloatArray,
    solver: Solver = "auto",
    what: str = "system",
    extra_normal: tuple[sp.spmatrix, FloatArray] | None = None,
) -> EdgeSystem:
    """Factor the normal matrix `H` assembled in `pattern` (`BlockPattern.upper_matrix`) with
    its gradient `g` (node-major), plus `extra_normal` = (dH, dg), node-major (GPS rows)."""
    backend = resolve_solver(solver)
    key: bytes | None = pattern.key
    if extra_normal is not None:
        dH, dg = extra_normal
        H, g, key = sp.csc_matrix(H + pattern.reduce_matrix(dH)), g + dg, None
    fact = factorize(H, backend, what, preordered=backend == "cholmod", pattern_key=key,
                     diagonal=None if key is None else pattern.diagonal(H))
    return EdgeSystem(pattern, fact, g)


def factor_edge_system(
    i: IntArray,
    j: IntArray,
    n: int,
    Ai: FloatArray,
    Aj: FloatArray,
    weight: FloatArray,
    residual: FloatArray,
    fixed: int | None,
    solver: Solver = "auto",
    ordering: Ordering = "auto",
    what: str = "system",
    extra_normal: tuple[sp.spmatrix, FloatArray] | None = None,
    upper: FloatArray | None = None,
) -> EdgeSystem:
    """The normal equations of the edge terms ||Ai x_i + Aj x_j + r||^2_W with node `fixed`'s
    unknowns held at zero, assembled directly into the reduced, fill-reducing-ordered pattern
    of the graph (cached) and factored. `fixed` None holds nothing; `extra_normal` = (dH, dg),
    node-major (n k), is added (GPS rows); `upper` is `edge_normal_upper(Ai, Aj, weight)` when
    the caller has it."""
    pattern = edge_pattern(i, j, n, Ai.shape[2], fixed, solver, ordering)
    H = pattern.upper_matrix(edge_normal_upper(Ai, Aj, weight) if upper is None else upper)
    g = edge_gradient(i, j, Ai, Aj, weight, residual, n)
    return factor_assembled(pattern, H, g, solver, what, extra_normal)


def refine_positions_linear(
    graph: PoseGraph,
    theta: FloatArray,
    anchor: int | None,
    anchor_position: complex,
    solver: Solver = "auto",
    extra: PositionRows | None = None,
    ordering: Ordering = "auto",
) -> ComplexArray:
    """Positions (complex, (n,)) given the rotations `theta`, anchor position fixed (with
    `anchor` None, nothing is fixed and `anchor_position` is only the linearisation point)."""
    return position_system(graph, theta, anchor, anchor_position, solver, extra, ordering)[0]


@dataclass(frozen=True)
class PositionEquations:
    """The position solve's edge terms: residual_e = M_e (p_j - p_i) + c_e, weight I_tt,e (its
    value at p = constant is c_e)."""

    M: FloatArray
    """(m, 2, 2) V(omega)^-1 Rz^T R_i^T, a scaled rotation (1 / sqrt(det)) R."""
    c: FloatArray
    """(m, 2) -V(omega)^-1 Rz^T t_z + I_tt^-1 I_tr omega."""
    weight: FloatArray
    """(m, 2, 2) the translation information I_tt."""
    det: FloatArray
    """(m,) det V(omega) = a^2 + b^2 (`se2.sinc_terms`)."""


def position_equations(graph: PoseGraph, theta: FloatArray) -> PositionEquations:
    """GTSAM's objective over the positions with the rotations `theta` held, as linear terms."""
    z = graph.measurement
    info = graph.information
    I_tt = info[:, :2, :2]
    e_r = se2.wrap_angle(theta[graph.j] - theta[graph.i] - z[:, 2])
    # I_tt^-1 I_tr e_r, the 2 x 2 inverse written out
    det_tt = I_tt[:, 0, 0] * I_tt[:, 1, 1] - I_tt[:, 0, 1] * I_tt[:, 1, 0]
    I_tr = info[:, :2, 2]
    shift = np.stack([I_tt[:, 1, 1] * I_tr[:, 0] - I_tt[:, 0, 1] * I_tr[:, 1],
                      I_tt[:, 0, 0] * I_tr[:, 1] - I_tt[:, 1, 0] * I_tr[:, 0]], -1)
    shift *= (e_r / det_tt)[:, None]
    # V^-1 Rz^T and V^-1 Rz^T R_i^T are scaled rotations: V^-1 = s R(psi) with
    # (s cos psi, s sin psi) = (a, -b) / det, det = a^2 + b^2 (`se2.log_translation_inverse`),
    # so as complex numbers V^-1 Rz^T = (a - i b) / det e^(-i theta_z), and R_i^T multiplies it
    # by e^(-i theta_i) (the headings' cosines and sines once per node, no arctan2)
    a, b = se2.sinc_terms(e_r)
    det = a * a + b * b
    cz, sz = np.cos(z[:, 2]), np.sin(z[:, 2])
    cv, sv = (a * cz - b * sz) / det, -(a * sz + b * cz) / det  # V^-1 Rz^T = [[cv, -sv], [sv, cv]]
    ct, st = np.cos(theta), np.sin(theta)
    ci, si = ct[graph.i], st[graph.i]
    mc, ms = cv * ci + sv * si, sv * ci - cv * si  # times e^(-i theta_i)
    M = np.empty((len(det), 2, 2))
    M[:, 0, 0], M[:, 0, 1], M[:, 1, 0], M[:, 1, 1] = mc, -ms, ms, mc
    # c = -(V^-1 Rz^T) t_z + shift, written into shift
    c = shift
    c[:, 0] -= cv * z[:, 0] - sv * z[:, 1]
    c[:, 1] -= sv * z[:, 0] + cv * z[:, 1]
    return PositionEquations(M, c, I_tt, det)


def position_system(
    graph: PoseGraph,
    theta: FloatArray,
    anchor: int | None,
    anchor_position: complex,
    solver: Solver = "auto",
    extra: PositionRows | None = None,
    ordering: Ordering = "auto",
) -> tuple[ComplexArray, EdgeSystem | None]:
    """`refine_positions_linear`'s positions and its factored 2n system (world-frame positions,
    which `linslam.linear.truncated` can reuse as a preconditioner).

    With no `extra` rows, an anchor and isotropic translation information (I_tt = w I, as in
    city10000) the same least-squares problem is solved by the n x n weighted graph Laplacian
    instead, for x and y at once: M = V^-1 Rz^T R_i^T is a scaled rotation, so
    |M (p_j - p_i) + c|^2 weighted w I is (w / det) |p_j - p_i + det M^T c|^2 (no 2n system is
    then factored; None is returned in its place).
    """
    n = graph.n_poses
    info = graph.information
    eq = position_equations(graph, theta)
    M, c, I_tt, det = eq.M, eq.c, eq.weight, eq.det
    if extra is None and anchor is not None and is_isotropic(info):
        # |M d + c|^2 w = (w / det) |d + det M^T c|^2, M being (1 / sqrt(det)) R
        w = translation_weights(info)
        laplacian = translation_laplacian(graph, anchor, solver, ordering, w / det)
        wd = w[:, None] * np.einsum("mba,mb->ma", M, c)  # (w / det) det M^T c = w M^T c
        step = laplacian.difference_step(graph.i, graph.j, wd)
        return anchor_position + step[:, 0] + 1j * step[:, 1], None
    extra_normal = None
    if extra is not None:
        extra_normal = extra.position_normal(np.full(n, anchor_position, dtype=np.complex128))
    system = factor_edge_system(
        graph.i, graph.j, n, -M, M, I_tt, c, anchor, solver, ordering, "position refinement",
        extra_normal, difference_normal_upper(M, I_tt),
    )
    step = system.step()
    return anchor_position + step[0::2] + 1j * step[1::2], system


def poses_at_headings(
    graph: PoseGraph,
    theta: FloatArray,
    anchor: int | None,
    anchor_position: complex,
    solver: Solver = "auto",
    extra: PositionRows | None = None,
    ordering: Ordering = "auto",
) -> tuple[FloatArray, EdgeSystem | None]:
    """The poses (n, 3) with headings `theta` and the positions `position_system` solves
    exactly at them, and that solve's factored system."""
    positions, system = position_system(graph, theta, anchor, anchor_position, solver, extra,
                                        ordering)
    return se2.from_heading(positions, theta), system


def gauss_newton_delta(
    graph: PoseGraph,
    poses: FloatArray,
    anchor: int | None,
    solver: Solver = "auto",
    extra: PositionRows | None = None,
    ordering: Ordering = "auto",
) -> FloatArray:
    """The Gauss-Newton step xi (n, 3) at `poses` (T_k <- T_k Exp(xi_k)), zero at the anchor."""
    return gauss_newton_system(graph, poses, anchor, solver, extra, ordering).step().reshape(-1, 3)


def gauss_newton_system(
    graph: PoseGraph,
    poses: FloatArray,
    anchor: int | None,
    solver: Solver = "auto",
    extra: PositionRows | None = None,
    ordering: Ordering = "auto",
) -> EdgeSystem:
    """The factored Gauss-Newton system at `poses` (3 unknowns per node, anchor held), with
    GTSAM's objective at `poses` (`EdgeSystem.cost`, the edges' alone: `objective` adds the
    `extra` rows' cost) from the residuals it linearises, which `graph_cost` would compute
    again, bit for bit."""
    info = graph.information
    e, Ai, Aj = se2.residual_jacobians_at(poses, graph.i, graph.j, graph.measurement)
    pattern = edge_pattern(graph.i, graph.j, graph.n_poses, 3, anchor, solver, ordering)
    H = pattern.upper_matrix(pose_normal_upper(Ai, Aj, info))
    g = edge_gradient(graph.i, graph.j, Ai, Aj, info, e, graph.n_poses)
    cost = float(residual_costs(info, e).sum())
    # the Jacobians and residuals are released before the factorization, the largest
    # allocation of the solve, so that it can reuse their memory instead of fresh pages
    del e, Ai, Aj
    system = factor_assembled(pattern, H, g, solver, "Gauss-Newton step",
                              None if extra is None else extra.pose_normal(poses))
    return replace(system, cost=cost)


def objective(graph: PoseGraph, poses: FloatArray, extra: PositionRows | None = None) -> float:
    """GTSAM's objective at `poses`, plus the `extra` rows' cost when given."""
    c = graph_cost(graph, poses)
    return c if extra is None else c + extra.cost(poses[:, 0] + 1j * poses[:, 1])


def gauss_newton_step(
    graph: PoseGraph,
    poses: FloatArray,
    anchor: int | None,
    solver: Solver = "auto",
    halvings: int = 10,
    extra: PositionRows | None = None,
    ordering: Ordering = "auto",
    cost_before: float | None = None,
    delta_at: Callable[[FloatArray], FloatArray] | None = None,
    update: GaussNewtonUpdate = "pose",
    anchor_position: complex | None = None,
) -> tuple[FloatArray, float, float, float]:
    """One Gauss-Newton step from `poses` (anchor fixed), shortened by halving until the
    objective decreases: (new poses, cost before, cost after, step length).

    `update` "pose" applies the step xi to every pose, T Exp(alpha xi); "rotation" only its
    heading part omega, theta + alpha omega, with the positions solved exactly at the new
    headings (`position_system`; `anchor_position` is the held position, by default the
    anchor's in `poses`, with `anchor` None the linearisation point). The step is kept only
    when it lowers the cost; after `halvings` failed halvings the poses are returned unchanged
    with step length 0. `cost_before` is the cost at `poses` when the caller has it.
    `delta_at(poses)` replaces the exact step (`gauss_newton_delta`) by another descent
    direction (`linslam.linear.truncated`).
    """
    if delta_at is None:
        system = gauss_newton_system(graph, poses, anchor, solver, extra, ordering)
        delta = system.step().reshape(-1, 3)
        if cost_before is None and system.cost is not None:  # the objective at `poses`
            cost_before = system.cost + (0.0 if extra is None else
                                         extra.cost(poses[:, 0] + 1j * poses[:, 1]))
        del system  # its factor's memory serves the candidates' position solves
    else:
        delta = delta_at(poses)
    if anchor_position is None:
        held = 0 if anchor is None else anchor
        anchor_position = complex(poses[held, 0], poses[held, 1])

    def candidate(alpha: float) -> FloatArray:
        if update == "pose":
            return se2.compose(poses, se2.exp(alpha * delta))
        return poses_at_headings(graph, poses[:, 2] + alpha * delta[:, 2], anchor,
                                 anchor_position, solver, extra, ordering)[0]

    before = objective(graph, poses, extra) if cost_before is None else cost_before
    alpha = 1.0
    for _ in range(halvings + 1):
        new = candidate(alpha)
        after = objective(graph, new, extra)
        if after < before:
            return new, before, after, alpha
        alpha *= 0.5
    return poses, before, before, 0.0
