"""`solve_linear(graph, config)`: the linear virtual-coordinate back-end as a list of steps.

1. build: Procedures 1-4, two complex equations per edge on the 2n virtual points;
2. factorize: the gauge is fixed by the anchor's frame, p_a = 0, p_ax = L rho, p_ay = i L rho,
   so its two columns move to the right-hand side; the weighted normal matrix
   A_sub^H W A_sub of the remaining 2n - 2 unknowns is formed and factored;
3. solve: v(rho) = v0 + rho v1 (v0 = 0 unless some equation has a constant term, as GPS
   equations may), with one step of iterative refinement against the least-squares residual
   (the normal equations square the condition number, the correction recovers what that
   loses); node positions follow by the exact
   substitution p_i = (p_iy - i p_ix)/(1 - i);
4. scale: Procedure 7 picks rho;
5. rotations: Procedure 9 (or arg(p_ix - p_i));
6. refinement (beyond the paper): optional heading solve (the rotation measurements in the
   recovered rotations' basin), second linear solve, Gauss-Newton steps.

On a graph reaching beyond `local_anchor_hops` from the anchor (beyond the paper; no GPS
fixes), steps 1-5 are replaced by the local anchors' headings (`linslam.linear.partition`) and
step 6 starts from them (`solve_local_anchors`); `finish_linear` on a solved stage instead
keeps the better of the two starts (`local_anchors`).

GPS (paper section 4.2, Procedure 8; `linslam.linear.gps`): the fixes' equations on node
positions are substituted onto the virtual points and stacked with the edge equations in step
1, and the same rows enter every refinement. With absolute GPS equations (`gps_mode`
"absolute" or "both", beyond the paper) the system is non-homogeneous and fixes gauge and scale
by itself: no anchor is fixed (all 2n virtual points are unknowns) and there is no rho.

The output is put in the graph's frame: the graph's anchor (or the `anchor` knob's pose, when
set) gets the pose the file gives it (`graph.initial[anchor]`), or the identity when the file
has no poses; `anchor_choice="center"` moves only the gauge. With GPS the estimate
in the GPS planar frame is `diagnostics["poses_gps"]` (directly for absolute equations, through
the similarity fitted to the fixes for triangles), the frame named by `diagnostics["gps_frame"]`.
Registered as `linear` (the paper preset), `linear-paper` and `linear-best`.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from linslam import se2
from linslam.config import to_dict
from linslam.cost import graph_cost
from linslam.errors import InputError, SolverError, SolverInputError
from linslam.estimate import Estimate
from linslam.graph import PoseGraph, require_connected
from linslam.linear.config import (
    STAGE_FIELDS,
    LinearConfig,
    best_preset,
    paper_preset,
    preset_name,
)
from linslam.linear.equations import (
    COINCIDES_X,
    COINCIDES_Y,
    EquationSystem,
    build_edge_equations,
    node_positions,
    stack,
)
from linslam.linear.gauss_newton import factor_edge_system
from linslam.linear.gps import (
    GpsEquations,
    apply_similarity,
    gps_equations,
    scale_from_distances,
    similarity_to_fixes,
    weight_calibration,
)
from linslam.linear.headings import heading_solve, rotation_cost
from linslam.linear.partition import (
    HopCells,
    hop_cells,
    local_anchor_basin,
    local_anchor_headings,
)
from linslam.linear.refinement import Refined, refine_estimate
from linslam.linear.rotations import rotations_direct, rotations_svd
from linslam.linear.scale import choose_scale, scale_polynomial
from linslam.linear.sparse_solve import (
    Solver,
    factorize,
    normal_matrix,
    resolve_solver,
)
from linslam.linear.structure import BlockPattern, Ordering, block_pattern
from linslam.linear.threads import blas_threads, choose_blas_threads
from linslam.methods import named, register
from linslam.outliers import VerifiedSolution
from linslam.types import ComplexArray, FloatArray, IntArray


@dataclass(frozen=True)
class AnchoredSolution:
    """The weighted least-squares virtual points as an affine function of rho."""

    virtual0: ComplexArray
    """v0 (2n,): the part independent of rho (zero for homogeneous equations)."""
    virtual1: ComplexArray
    """v1 (2n,): v(rho) = v0 + rho v1; the anchor's entries are L and iL."""
    solver: str
    """The backend that factored the normal matrix ("cholmod" or "scipy")."""
    min_pivot: float
    """Smallest pivot of its unit-diagonal scaling (`Factorization.min_pivot`). The factor
    itself is not kept: on a 1,000,000-pose graph it is gigabytes, freed before the
    refinements factor their own systems."""
    factorize_s: float
    solve_s: float
    residual0: ComplexArray | None = None
    """A v0 - rhs (k,), so that the residual at v(rho) is residual0 + rho residual1 (computed
    by the solve while A is at hand; None: not computed)."""
    residual1: ComplexArray | None = None
    """A v1 (k,)."""

    def residual(self, system: EquationSystem, rho: float) -> ComplexArray:
        """A v(rho) - rhs."""
        if self.residual0 is None or self.residual1 is None:
            return np.asarray(system.matrix @ (self.virtual0 + rho * self.virtual1) - system.rhs)
        return self.residual0 + rho * self.residual1


def anchor_index(graph: PoseGraph, config: LinearConfig) -> int:
    """The pose whose frame fixes the gauge; `SolverInputError` when out of range."""
    if config.anchor is not None:
        a = int(config.anchor)
    else:
        a = graph.central_pose() if config.anchor_choice == "center" else graph.anchor
    if not 0 <= a < graph.n_poses:
        raise SolverInputError(
            f"linear: anchor {a} is not a pose of the graph (0..{graph.n_poses - 1})"
        )
    return a


def edge_blocks(system: EquationSystem, i: IntArray, j: IntArray) -> ComplexArray | None:
    """Upper triangles (m, 10), in `np.triu_indices(4)` order, of the per-edge Hermitian blocks
    J^H W J over (p_ix, p_iy, p_jx, p_jy) of the first 2m rows of `system` when they are the
    edge equations of (i, j) as `build_edge_equations` lays them out, else None.

    Row 0 of an edge is (a0, a1, a2, 0) on (p_ix, p_iy, p_jx, p_jy), row 1 (b0, b1, 0, b2),
    with weights w0, w1: the entries are written out, 14 products per edge instead of a
    batched 4 x 4 matrix product. The coefficients are `system.edge_coefficients` where the
    build kept them, else they are read from the matrix after checking its layout."""
    m = len(i)
    w = system.weight[: 2 * m].reshape(m, 2)
    if system.edge_coefficients is not None and len(system.edge_coefficients[0]) == m:
        a0, a1, a2, b0, b1, b2 = system.edge_coefficients
    else:
        A = system.matrix
        if A.shape[0] < 2 * m or not np.array_equal(A.indptr[: 2 * m + 1],
                                                    np.arange(2 * m + 1) * 3):
            return None
        cols = np.empty((m, 2, 3), dtype=np.int64)
        cols[:, :, 0], cols[:, :, 1] = (2 * i)[:, None], (2 * i + 1)[:, None]
        cols[:, 0, 2], cols[:, 1, 2] = 2 * j, 2 * j + 1
        if not np.array_equal(A.indices[: 6 * m], cols.reshape(-1)):
            return None
        data = A.data[: 6 * m].reshape(m, 2, 3)
        a0, a1, a2, b0, b1, b2 = (data[:, r, c] for r in (0, 1) for c in (0, 1, 2))
    w0, w1 = w[:, 0], w[:, 1]
    wa0, wa1, wa2 = w0 * a0.conj(), w0 * a1.conj(), w0 * a2.conj()  # conj(J) W, row by row
    wb0, wb1, wb2 = w1 * b0.conj(), w1 * b1.conj(), w1 * b2.conj()
    U = np.empty((m, 10), dtype=np.complex128)
    U[:, 0] = wa0 * a0 + wb0 * b0  # (0, 0)
    U[:, 1] = wa0 * a1 + wb0 * b1  # (0, 1)
    U[:, 2] = wa0 * a2  # (0, 2)
    U[:, 3] = wb0 * b2  # (0, 3)
    U[:, 4] = wa1 * a1 + wb1 * b1  # (1, 1)
    U[:, 5] = wa1 * a2  # (1, 2)
    U[:, 6] = wb1 * b2  # (1, 3)
    U[:, 7] = wa2 * a2  # (2, 2)
    U[:, 8] = 0.0  # (2, 3): no row holds both p_jx and p_jy
    U[:, 9] = wb2 * b2  # (3, 3)
    return U


def virtual_normal_matrix(
    system: EquationSystem, pattern: BlockPattern, edges: tuple[IntArray, IntArray] | None
) -> tuple[sp.csc_matrix, bytes | None]:
    """The reduced normal matrix A_sub^H W A_sub in `pattern`'s order, and its pattern key
    (None when rows beyond the edge equations change the pattern)."""
    blocks = None if edges is None else edge_blocks(system, *edges)
    if blocks is None:
        return normal_matrix(pattern.reduce_columns(system.matrix), system.weight), None
    M = pattern.upper_matrix(blocks)
    m2 = 2 * len(edges[0]) if edges is not None else 0
    if system.n_equations == m2:
        return M, pattern.key
    extra = pattern.reduce_columns(system.matrix[m2:])
    return sp.csc_matrix(M + normal_matrix(extra, system.weight[m2:])), None


def solve_anchored(
    system: EquationSystem,
    anchor: int,
    axis_length: float,
    solver: Solver = "auto",
    ordering: Ordering = "auto",
    edges: tuple[IntArray, IntArray] | None = None,
) -> AnchoredSolution:
    """Weighted least squares with the anchor's virtual points at (L rho, i L rho).

    With `edges` (the graph's (i, j)) the normal matrix is assembled from per-edge blocks into
    the graph's cached reduced pattern (`structure.block_pattern`); otherwise it is formed by
    sparse products on the reduced columns. Either way no column slice of A is formed: the
    anchor's columns enter through A @ v_anchor.
    """
    t0 = time.perf_counter()
    size = system.n_virtual
    n = size // 2
    fixed = np.array([2 * anchor, 2 * anchor + 1])
    backend = resolve_solver(solver)
    order = ordering if backend == "cholmod" else "natural"
    if edges is not None:
        pattern = block_pattern(edges[0], edges[1], n, 2, anchor, order)
    else:
        none = np.zeros(0, dtype=np.int64)
        pattern = block_pattern(none, none, n, 2, anchor, "natural")
    A = system.matrix if isinstance(system.matrix, sp.csr_matrix) else sp.csr_matrix(system.matrix)
    anchor_unit = np.array([axis_length, 1j * axis_length])
    v_anchor = np.zeros(size, dtype=np.complex128)
    v_anchor[fixed] = anchor_unit
    b1 = -(A @ v_anchor)  # the anchor's columns moved to the right, per unit rho
    w = system.weight
    M, key = virtual_normal_matrix(system, pattern, edges)
    fact = factorize(
        M, backend, "linear: the virtual-point system", ordering,
        preordered=edges is not None and backend == "cholmod", pattern_key=key,
        diagonal=None if key is None else pattern.diagonal(M),
    )
    t1 = time.perf_counter()
    homogeneous = not np.any(system.rhs)
    targets = b1 if homogeneous else np.stack([b1, system.rhs], axis=1)
    weight = w if homogeneous else w[:, None]
    A_T = A.T  # CSC view: A^H y = conj(A^T conj(y)), no conjugate transpose formed

    def normal_rhs(r: ComplexArray) -> ComplexArray:
        return np.asarray(pattern.gather(np.conj(A_T @ np.conj(weight * r))))

    x = np.asarray(fact.solve(normal_rhs(targets)))
    # one step of iterative refinement on the least-squares residual: the normal equations
    # square the condition number, the correction recovers what that loses
    x = x + np.asarray(fact.solve(normal_rhs(targets - A @ pattern.expand(x))))
    full = pattern.expand(x)
    # targets - A_sub x: -A v1 in column 0 (A_sub x1 = A v1 + b1), rhs - A v0 in column 1
    left = targets - A @ full
    v1 = (full if homogeneous else full[:, 0]).copy()
    v1[fixed] = anchor_unit
    v0 = full[:, 1].copy() if not homogeneous else np.zeros(size, dtype=np.complex128)
    if not (np.isfinite(v1.view(np.float64)).all()
            and (homogeneous or np.isfinite(v0.view(np.float64)).all())):
        raise SolverError("linear: the virtual-point solve produced non-finite values")
    residual1 = -(left if homogeneous else left[:, 0])
    residual0 = -system.rhs if homogeneous else -left[:, 1]
    return AnchoredSolution(
        v0, v1, fact.backend, fact.min_pivot, t1 - t0, time.perf_counter() - t1,
        residual0, residual1,
    )


def solve_free(system: EquationSystem, solver: Solver = "auto") -> AnchoredSolution:
    """Weighted least squares on all 2n virtual points, nothing fixed: for non-homogeneous
    systems whose constant terms fix the gauge (absolute GPS equations). v = v0, v1 = 0."""
    t0 = time.perf_counter()
    A = sp.csc_matrix(system.matrix)
    M = normal_matrix(A, system.weight)
    fact = factorize(M, solver, "linear: the virtual-point system with absolute GPS equations")
    t1 = time.perf_counter()
    AhW = A.conj().T @ sp.diags(system.weight)
    x = np.asarray(fact.solve(np.asarray(AhW @ system.rhs)))
    x = x + np.asarray(fact.solve(np.asarray(AhW @ (system.rhs - A @ x))))
    if not np.all(np.isfinite(x)):
        raise SolverError("linear: the virtual-point solve produced non-finite values")
    v1 = np.zeros(system.n_virtual, dtype=np.complex128)
    return AnchoredSolution(
        x, v1, fact.backend, fact.min_pivot, t1 - t0, time.perf_counter() - t1
    )


@dataclass(frozen=True)
class VirtualStage:
    """Steps 1-3 (build, factorize, solve): everything that depends only on the equations."""

    config: LinearConfig
    """The config the stage was built with (its equation knobs are what matter)."""
    anchor: int
    system: EquationSystem
    solution: AnchoredSolution
    build_s: float
    gps: GpsEquations | None = None
    """The GPS equations stacked into `system` (None: the graph has no fixes)."""
    gps_calibration: float | None = None
    """The factor applied to the GPS rows' weights in `system` (`gps.weight_calibration`)."""
    gps_build_s: float = 0.0
    """Time spent building the GPS equations (part of `build_s`)."""

    @property
    def free(self) -> bool:
        """True when absolute GPS equations fix the gauge (no anchor, no rho)."""
        return self.gps is not None and self.gps.rows is not None and self.gps.absolute


def solve_virtual(
    graph: PoseGraph, config: LinearConfig, extra: EquationSystem | None = None
) -> VirtualStage:
    """Build the equations (plus `extra`, e.g. GPS) and solve for v(rho) = v0 + rho v1."""
    require_connected(graph, "linear")
    anchor = anchor_index(graph, config)
    t = time.perf_counter()
    system = build_edge_equations(
        graph, config.axis_length, config.equation_form, config.eps_thres, config.edge_variance
    )
    t_gps = time.perf_counter()
    gps = gps_equations(graph, config) if graph.gps is not None else None
    calibration = None
    if gps is not None and gps.rows is not None:
        calibration = weight_calibration(graph, config, system)
        system = stack(system, gps.rows.virtual(calibration))
    gps_s = time.perf_counter() - t_gps
    if extra is not None:
        system = stack(system, extra)
    build_s = time.perf_counter() - t
    if gps is not None and gps.rows is not None and gps.absolute:
        sol = solve_free(system, config.solver_options.solver)
    else:
        sol = solve_anchored(
            system, anchor, config.axis_length, config.solver_options.solver,
            config.solver_options.ordering, (graph.i, graph.j),
        )
    return VirtualStage(config, anchor, system, sol, build_s, gps, calibration, gps_s)


def solve_linear(
    graph: PoseGraph,
    config: LinearConfig,
    extra: EquationSystem | None = None,
    method: str = "linear",
) -> Estimate:
    """Run the linear back-end on `graph`; `extra` adds equations (GPS) on the same unknowns.

    `method` is the name recorded in the `Estimate`. Outlier removal is the registry's phase
    before this (`linslam.methods`). BLAS runs on `choose_blas_threads` threads, reported as
    `diagnostics["blas_threads"]`.
    """
    per_node = 3 if config.refine.position_refinement == "gauss-newton" else 2
    threads = choose_blas_threads(per_node * graph.n_poses, config.solver_options.blas_threads)
    with blas_threads(threads):
        t = time.perf_counter()
        cells = local_anchor_cells(graph, config, extra)
        if cells is not None and cells.n_cells > 1:
            est = solve_local_anchors(graph, config, cells, method, time.perf_counter() - t)
        else:  # one cell: the partition is passed on, so it is not searched for again
            # the stage is released before the refinement, whose factorizations can then
            # reuse its memory
            start = virtual_estimate(graph, config, solve_virtual(graph, config, extra))
            est = refine_virtual(graph, config, start, method, cells)
    est.diagnostics["blas_threads"] = threads
    return est


def finish_linear(
    graph: PoseGraph, config: LinearConfig, stage: VirtualStage, method: str = "linear",
    cells: HopCells | None = None,
) -> Estimate:
    """Steps 4-6 (scale, rotations, refinement) on a solved stage; the stage may be shared by
    configs that differ only in those steps' knobs (as parameter sweeps do). `cells`: the
    local anchors' partition from the stage's anchor when the caller has it
    (`local_anchor_cells`)."""
    return refine_virtual(graph, config, virtual_estimate(graph, config, stage), method, cells)


@dataclass(frozen=True)
class VirtualEstimate:
    """Steps 4-5 on a solved stage (scale, rotations), with everything the refinement and the
    estimate's record need from the stage, so that the stage (its equation system, the
    largest allocation before the refinement) need not outlive them."""

    anchor: int
    """The pose whose frame fixed the gauge (`VirtualStage.anchor`)."""
    free: bool
    """`VirtualStage.free`: absolute GPS equations fix the gauge."""
    gps: GpsEquations | None
    """`VirtualStage.gps`: the GPS equations (their rows serve the refinement)."""
    gps_calibration: float | None
    """`VirtualStage.gps_calibration`."""
    gps_build_s: float
    """`VirtualStage.gps_build_s`."""
    rho: float
    """The fitted scale (1 with absolute GPS equations)."""
    scale_message: str
    """How rho was chosen, for the estimate's message."""
    positions: ComplexArray
    """(n,) the node positions of v(rho)."""
    theta: FloatArray
    """(n,) the recovered rotations."""
    phases: dict[str, float]
    """build, factorize, solve, scale and rotations seconds."""
    diagnostics: dict
    """The stage's and the scale's entries of the estimate's diagnostics (solver, rho, the
    residuals of the virtual-point equations at rho, the virtual points)."""


def virtual_estimate(
    graph: PoseGraph, config: LinearConfig, stage: VirtualStage
) -> VirtualEstimate:
    """Steps 4-5 (scale, rotations) on a solved stage, checked to match `config`'s equation
    knobs."""
    for name in STAGE_FIELDS:
        if stage.config.flat_value(name) != config.flat_value(name):
            raise ValueError(f"finish_linear: the stage was built with a different {name}")
    anchor, system, sol = stage.anchor, stage.system, stage.solution
    L = config.axis_length
    phases = {"build": stage.build_s, "factorize": sol.factorize_s, "solve": sol.solve_s}

    gps = stage.gps
    rows = gps.rows if gps is not None else None
    t = time.perf_counter()
    scale_diag: dict = {}
    if stage.free:
        rho, scale_message = 1.0, "gauge and scale fixed by absolute GPS equations"
    else:
        J = scale_polynomial(graph, sol.virtual0, sol.virtual1, L, config.scale_terms)
        choice = choose_scale(J)
        rho, scale_message = choice.rho, choice.message
        scale_diag = dict(
            scale_coefficients=choice.coefficients.tolist(),
            scale_roots=[[float(z.real), float(z.imag)] for z in choice.roots],
            scale_roots_real=choice.is_real.tolist(),
            scale_J_at_roots=choice.J_at_roots.tolist(),
            scale_J2_at_roots=choice.second_derivative.tolist(),
        )
        if config.gps.scale_from_gps and rows is not None and gps is not None:
            rho_gps = scale_from_distances(gps, node_positions(sol.virtual1))
            if rho_gps is not None and rho_gps > 0:  # beyond the paper
                scale_diag["rho_procedure7"] = rho
                rho, scale_message = rho_gps, "rho fitted to the GPS distances (scale_from_gps)"
    virtual = sol.virtual0 + rho * sol.virtual1
    virtual_x, virtual_y = virtual[0::2], virtual[1::2]
    positions = node_positions(virtual)
    phases["scale"] = time.perf_counter() - t

    t = time.perf_counter()
    if config.rotation == "svd":
        theta = rotations_svd(graph, positions, virtual_x, virtual_y, L)
    else:
        theta = rotations_direct(positions, virtual_x)
    phases["rotations"] = time.perf_counter() - t

    r = sol.residual(system, rho)
    r2 = r.real**2 + r.imag**2
    diagnostics = dict(
        preset=preset_name(config),
        anchor=anchor,
        solver=sol.solver,
        min_pivot=sol.min_pivot,
        rho=rho,
        scale_message=scale_message,
        **scale_diag,
        n_equations=system.n_equations,
        n_degenerate=int(np.count_nonzero(system.degenerate)),
        n_degenerate_x=int(np.count_nonzero(system.degenerate == COINCIDES_X)),
        n_degenerate_y=int(np.count_nonzero(system.degenerate == COINCIDES_Y)),
        residual_norm=float(np.sqrt(np.dot(system.weight, r2))),
        residual_rms=float(np.sqrt(r2.sum() / len(r2))) if len(r2) else 0.0,
        virtual_x=virtual_x,
        virtual_y=virtual_y,
        virtual0=sol.virtual0,
        virtual1=sol.virtual1,
    )
    return VirtualEstimate(anchor, stage.free, gps, stage.gps_calibration, stage.gps_build_s,
                           rho, scale_message, positions, theta, phases, diagnostics)


def refine_virtual(
    graph: PoseGraph, config: LinearConfig, start: VirtualEstimate, method: str = "linear",
    cells: HopCells | None = None,
) -> Estimate:
    """Step 6 (the configured refinement) from `virtual_estimate`'s rotations and positions,
    and the estimate in the graph's frame."""
    anchor, gps, theta, positions = start.anchor, start.gps, start.theta, start.positions
    rows = gps.rows if gps is not None else None
    fixed_anchor: int | None = None if start.free else anchor
    phases = dict(start.phases)
    t = time.perf_counter()
    diagnostics: dict = {}
    message = f"rho = {start.rho:.6g} ({start.scale_message})"
    if gps is not None:
        message += "; " + gps.summary()
    if graph.n_edges == 0:  # one pose (a connected graph with no edge): nothing to refine
        refined = Refined(se2.from_heading(positions, theta), None, 0, "")
    else:
        theta, refine_config = local_anchors(graph, config, theta, anchor, diagnostics, cells)
        refined = refine_estimate(graph, refine_config, theta, positions, anchor, fixed_anchor,
                                  rows)
    # refined.cost: GTSAM's objective at the final poses, when a step computed it (otherwise
    # None: evaluating it is the harness's scoring, not part of the method or its time)
    poses, cost, iterations = refined.poses, refined.cost, refined.iterations
    diagnostics.update(refined.diagnostics)
    if refined.message:
        message += "; " + refined.message
    phases["refinement"] = time.perf_counter() - t

    if gps is not None:
        diagnostics.update(gps.diagnostics(), gps_weight_calibration=start.gps_calibration,
                           gps_build_s=start.gps_build_s)
        if rows is not None and gps.fixes is not None:
            if start.free:
                poses_gps = poses.copy()
            else:
                a, b = similarity_to_fixes(poses[:, 0] + 1j * poses[:, 1], gps.fixes)
                poses_gps = apply_similarity(poses, a, b)
                diagnostics["gps_similarity"] = [abs(a), float(np.angle(a)), b.real, b.imag]
            diagnostics["poses_gps"] = poses_gps
            diagnostics["gps_cost"] = rows.cost(poses[:, 0] + 1j * poses[:, 1])
    poses = to_graph_frame(graph, poses, graph.anchor if config.anchor is None else anchor)
    diagnostics.update(start.diagnostics)
    setup_s = phases["build"]
    return Estimate(
        poses=poses,
        method=method,
        config=dict(config_dict(config)),
        setup_s=setup_s,
        solve_s=sum(v for k, v in phases.items() if k != "build"),
        phases=phases,
        iterations=iterations,
        cost=cost,  # a rigid motion keeps it
        status="ok",
        message=message,
        diagnostics=diagnostics,
    )


def local_anchors(
    graph: PoseGraph, config: LinearConfig, theta: FloatArray, anchor: int, diagnostics: dict,
    cells: HopCells | None = None,
) -> tuple[FloatArray, LinearConfig]:
    """With the heading solve and `local_anchor_hops` set: the heading solve from the better of
    Procedure 9's rotations and the local anchors' (`partition.local_anchor_basin`), and the
    config for the rest of the refinement (its heading solve done). Unchanged when the stage
    is off or every node is within the radius of the anchor (then nothing is solved).
    Records local_anchor_* diagnostics when it runs. `cells`: the partition from `anchor`
    when the caller has it."""
    radius = config.refine.local_anchor_hops
    if radius is None or not config.refine.heading_solve or config.refinement is None:
        return theta, config
    t = time.perf_counter()
    basin = local_anchor_basin(graph, theta, anchor, radius, config.solver_options.solver,
                               config.solver_options.ordering, cells)
    if basin is None:
        return theta, config
    diagnostics.update(
        local_anchor_cells=basin.n_cells,
        local_anchor_kept=basin.local_kept,
        local_anchor_costs=list(basin.costs),
        local_anchor_s=time.perf_counter() - t,
    )
    return basin.theta, replace(config, refine=replace(config.refine, heading_solve=False))


def local_anchor_cells(
    graph: PoseGraph, config: LinearConfig, extra: EquationSystem | None
) -> HopCells | None:
    """The local anchors' partition from the anchor (one breadth-first search) when it may
    replace the global virtual-point solve: with the heading solve, a refinement and
    `local_anchor_hops` set, no GPS fixes and no extra equations. It does when it has more than
    one cell (a node beyond the radius); with one, `finish_linear` runs as before. None when
    the stage does not apply."""
    radius = config.refine.local_anchor_hops
    if (radius is None or not config.refine.heading_solve or config.refinement is None
            or graph.gps is not None or extra is not None or graph.n_edges == 0):
        return None
    require_connected(graph, "linear")
    return hop_cells(graph, anchor_index(graph, config), radius)


def solve_local_anchors(
    graph: PoseGraph,
    config: LinearConfig,
    cells: HopCells,
    method: str = "linear",
    partition_s: float = 0.0,
) -> Estimate:
    """Step 6 from the local anchors' headings alone (`partition.local_anchor_headings` on
    `cells`, whose first seed is the anchor), steps 1-5 skipped: beyond the radius the global
    anchored solution's rotations are the ones the local anchors replace, so its factorization
    (the largest of the method) would only supply `local_anchor_basin`'s second start.
    The heading solve from these headings, then the configured position solve and Gauss-Newton
    steps, the anchor's position held at the origin, the result in the graph's frame.
    `partition_s`: the time `cells` took, reported as the "partition" phase."""
    solver, ordering = config.solver_options.solver, config.solver_options.ordering
    anchor = cells.first
    t = time.perf_counter()
    local = local_anchor_headings(graph, cells, solver, ordering)
    theta = heading_solve(graph, local, anchor, solver, ordering)
    cost = float(rotation_cost(graph, theta))
    t_local = time.perf_counter() - t
    t = time.perf_counter()
    refine_config = replace(config, refine=replace(config.refine, heading_solve=False))
    origin = np.zeros(graph.n_poses, dtype=np.complex128)
    refined = refine_estimate(graph, refine_config, theta, origin, anchor, anchor, None)
    phases = {"build": 0.0, "partition": partition_s, "local_anchors": t_local,
              "refinement": time.perf_counter() - t}
    poses = to_graph_frame(graph, refined.poses, graph.anchor if config.anchor is None else anchor)
    message = f"local anchors: {cells.n_cells} cells, no global virtual-point solve"
    if refined.message:
        message += "; " + refined.message
    diagnostics: dict = dict(
        preset=preset_name(config),
        anchor=anchor,
        local_anchor_cells=cells.n_cells,
        local_anchor_kept=True,
        local_anchor_cost=cost,
        local_anchor_s=partition_s + t_local,
        virtual_solve=False,
    )
    diagnostics.update(refined.diagnostics)
    return Estimate(
        poses=poses,
        method=method,
        config=dict(config_dict(config)),
        setup_s=0.0,
        solve_s=sum(phases.values()),
        phases=phases,
        iterations=refined.iterations,
        cost=refined.cost,
        status="ok",
        message=message,
        diagnostics=diagnostics,
    )


@functools.lru_cache(maxsize=64)
def config_dict(config: LinearConfig) -> dict:
    """`to_dict(config)`, remembered (a config is frozen and its fields are scalars, so the
    caller's shallow copy is a full one)."""
    return to_dict(config)


def to_graph_frame(
    graph: PoseGraph, poses: FloatArray, anchor: int
) -> FloatArray:
    """Move `poses` rigidly so the anchor sits at the file's pose for it (else the identity):
    G = T_target T_anchor^-1 applied to every pose, written out (a rotation by the heading
    difference about the anchor, then the shift onto the target)."""
    target = graph.initial[anchor] if graph.initial is not None else np.zeros(3)
    turn = float(target[2] - poses[anchor, 2])
    c, s = math.cos(turn), math.sin(turn)
    dx, dy = poses[:, 0] - poses[anchor, 0], poses[:, 1] - poses[anchor, 1]
    out = np.empty_like(poses, dtype=np.float64)
    out[:, 0] = target[0] + (c * dx - s * dy)
    out[:, 1] = target[1] + (s * dx + c * dy)
    out[:, 2] = se2.wrap_angle(poses[:, 2] + turn)
    out[anchor] = target
    return out


def solve_registered(
    graph: PoseGraph,
    config: LinearConfig,
    initial: FloatArray | Estimate | None = None,
    *,
    method: str = "linear",
) -> Estimate:
    """`solve_linear` as the registry calls it: a direct method, so no initial estimate."""
    if initial is not None:
        raise InputError(f"{method}: a direct method takes no initial estimate")
    return solve_linear(graph, config, method=method)


def verified_solution(graph: PoseGraph) -> VerifiedSolution:
    """The estimator outlier verification tests against (`linslam.outliers.verify`):
    `linear-best` with the position solve on `graph` (connected), then one Gauss-Newton step,
    kept when it lowers the objective, whose factored normal matrix gives the covariances."""
    best = best_preset()
    config = replace(best, refine=replace(best.refine, position_refinement="linear"))
    poses = solve_linear(graph, config).poses
    e, A_i, A_j = se2.residual_jacobians_at(poses, graph.i, graph.j, graph.measurement)
    system = factor_edge_system(
        graph.i, graph.j, graph.n_poses, A_i, A_j, graph.information, e, graph.anchor,
        what="outlier verification: the verified graph's Gauss-Newton system",
    )
    cost = graph_cost(graph, poses)
    stepped = se2.compose(poses, se2.exp(system.step().reshape(-1, 3)))
    cost_stepped = graph_cost(graph, stepped)
    if cost_stepped < cost:
        poses, cost = stepped, cost_stepped
    return VerifiedSolution(poses, cost, system.factorization.solve, system.pattern.index)


register(
    "linear",
    named(solve_registered, "linear"),
    paper_preset,
    "Linear virtual-coordinate back-end (Wu); defaults to the paper preset",
    removal=True,
)
register(
    "linear-paper",
    named(solve_registered, "linear-paper"),
    paper_preset,
    "Linear virtual-coordinate back-end, the paper's method as written",
    removal=True,
)
register(
    "linear-best",
    named(solve_registered, "linear-best"),
    best_preset,
    "Linear virtual-coordinate back-end, the most accurate knobs (generated and real graphs; "
    "heading solve, position solve, one Gauss-Newton rotation step)",
    removal=True,
    verifier=verified_solution,
)
