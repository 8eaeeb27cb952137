"""GTSAM's nonlinear optimisers on a `PoseGraph`: Levenberg-Marquardt, Gauss-Newton and Dogleg;
robust kernels (Huber, Cauchy, DCS) build on this in `gtsam_robust`, graduated non-convexity
in `gtsam_gnc`.

Every solve builds `BetweenFactorPose2` factors with the edge's full information
(`noiseModel.Gaussian.Information`), a tight isotropic prior on `graph.anchor` at the initial
guess's pose (gauge), and, when the graph has GPS fixes with planar positions, one
`PoseTranslationPrior2D` per fix. When the fixes alone fix the gauge (two or more poses at
distinct places) the anchor prior is dropped and the initial guess is first moved by the rigid
motion that fits it to the fixes.

Timings: `phases` holds `initial` (computing the initial guess), `build` (the Python-side factor
graph and values) and `optimize` (optimizer construction and iterations). `setup_s` is build plus
the initial guess when that is a construction (spanning tree, file, argument); `solve_s` is
optimize plus the initial guess when that is itself a solver (LAGO, FAST-Sync, the linear
back-end), so `lago+lm` and `linear+lm` are charged for their initialiser.

`cost` is the optimiser's objective at the end (GTSAM `graph.error` including the prior and GPS
factors; the robust loss for the robust kernels); `cost_history` holds it before the first and
after each iteration (an `iterationHook`); `diagnostics["edge_cost"]` is always the plain
Gaussian edge cost (`linslam.cost.graph_cost`), so every method can be compared on it.
Status: "converged" (GTSAM's convergence test holds for the last step), "max_iterations", or
"failed" (non-finite error, GTSAM raised, or LM gave up at its largest lambda).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import gtsam
import numpy as np

from baselines.gtsam_graph import (
    AnchorPrior,
    FactorLayout,
    GpsPriors,
    align_to_gps,
    build_factor_graph,
    full_models,
    gps_fixes_gauge,
    gps_priors,
    poses_from_values,
    values_from_poses,
)
from linslam.config import check_fields, to_dict
from linslam.cost import edge_costs, graph_cost
from linslam.errors import InputError, SolverError, SolverInputError
from linslam.estimate import Estimate
from linslam.graph import PoseGraph, require_connected
from linslam.outliers import detection_diagnostics
from linslam.spanning import spanning_tree_guess
from linslam.types import FloatArray

Ordering = Literal["COLAMD", "METIS", "NATURAL"]
LinearSolver = Literal[
    "MULTIFRONTAL_CHOLESKY", "MULTIFRONTAL_QR", "SEQUENTIAL_CHOLESKY", "SEQUENTIAL_QR", "CHOLMOD"
]
Verbosity = Literal["SILENT", "TERMINATION", "ERROR", "VALUES", "DELTA", "LINEAR"]
InitialGuess = Literal[
    "spanning-tree", "odometry", "file", "lago", "lago-conditional", "fastsync", "shonan",
    "linear", "linear-paper", "linear-best"
]

#: initial guesses that are constructions (setup) rather than solvers (solve)
_CHEAP_INITIAL = ("spanning-tree", "odometry", "file", "argument")


@dataclass(frozen=True)
class GtsamConfig:
    """Options shared by every GTSAM optimiser (defaults are GTSAM 4.3's own)."""

    max_iterations: int = 100
    """Maximum iterations of the optimiser (GTSAM default 100)."""
    relative_error_tol: float = 1e-5
    """Stop when the error decreases by less than this fraction (GTSAM default 1e-5)."""
    absolute_error_tol: float = 1e-5
    """Stop when the error decreases by less than this amount (GTSAM default 1e-5)."""
    error_tol: float = 0.0
    """Stop when the error itself falls below this (GTSAM default 0)."""
    ordering: Ordering = "COLAMD"
    """Elimination ordering of the linear solves (GTSAM default COLAMD)."""
    linear_solver: LinearSolver = "MULTIFRONTAL_CHOLESKY"
    """GTSAM linear solver type (GTSAM default MULTIFRONTAL_CHOLESKY)."""
    verbosity: Verbosity = "SILENT"
    """GTSAM's NonlinearOptimizerParams verbosity (printed by GTSAM to stdout)."""
    prior_sigma: float = 1e-6
    """Sigma (m and rad) of the prior that holds graph.anchor at its initial-guess pose."""
    initial: InitialGuess = "spanning-tree"
    """Initial guess: spanning-tree (compose along the MST preferring odometry), odometry
    (compose along the odometry edges alone; fails when their chain breaks), file (the graph's
    vertex poses), lago, fastsync, shonan (their default configs), lago-conditional (LAGO with
    `diagonal=conditional`), linear (the linear back-end, `linear-best` if registered else
    `linear`), or linear-paper / linear-best (that preset by name). An `initial` argument
    overrides it."""
    use_gps: bool = True
    """Add the graph's planar GPS fixes as PoseTranslationPrior2D factors."""

    def __post_init__(self) -> None:  # the subclasses' numeric fields too
        check_fields(
            self,
            counts=("max_iterations",),
            non_negative=("relative_error_tol", "absolute_error_tol", "error_tol"),
            positive=("prior_sigma", "lambda_initial", "lambda_upper_bound", "delta_initial",
                      "kernel_k"),
            above_one=("lambda_factor",),
        )


@dataclass(frozen=True)
class GaussNewtonConfig(GtsamConfig):
    """Gauss-Newton (`gtsam.GaussNewtonOptimizer`)."""


@dataclass(frozen=True)
class LMConfig(GtsamConfig):
    """Levenberg-Marquardt (`gtsam.LevenbergMarquardtOptimizer`), GTSAM's defaults.

    The methods built on it (`gtsam-lm`, its robust variants, GNC) are registered with the
    outlier-removal phase (`linslam.methods`, `--set outlier_removal=true`)."""

    lambda_initial: float = 1e-5
    """Initial damping lambda (GTSAM default 1e-5)."""
    lambda_factor: float = 10.0
    """Factor by which lambda grows after a rejected and shrinks after an accepted step."""
    lambda_upper_bound: float = 1e5
    """LM gives up when lambda exceeds this (GTSAM default 1e5)."""
    diagonal_damping: bool = False
    """Damp with the Hessian's diagonal instead of the identity (GTSAM default false)."""



@dataclass(frozen=True)
class DoglegConfig(GtsamConfig):
    """Powell's Dogleg (`gtsam.DoglegOptimizer`)."""

    delta_initial: float = 1.0
    """Initial trust-region radius (GTSAM default 1)."""


# ----- the initial guess ----------------------------------------------------------------------


def initial_poses(
    graph: PoseGraph, which: InitialGuess, initial: FloatArray | Estimate | None
) -> tuple[FloatArray, str, dict[str, Any]]:
    """(poses, name of what produced them, diagnostics) for the initial guess."""
    if initial is not None:
        poses = initial.poses if isinstance(initial, Estimate) else initial
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape != (graph.n_poses, 3) or not np.all(np.isfinite(poses)):
            raise SolverError(
                f"initial guess has shape {poses.shape} or non-finite values; "
                f"expected finite ({graph.n_poses}, 3)"
            )
        return poses, "argument", {}
    if which == "spanning-tree":
        return spanning_tree_guess(graph), which, {}
    if which == "file":
        if graph.initial is None:
            raise SolverInputError(
                f"graph {graph.name or ''} has no initial poses (no vertex lines); "
                "use initial=spanning-tree"
            )
        return graph.initial, which, {}
    if which == "odometry":
        from linslam.optimum import odometry_guess

        try:
            return odometry_guess(graph), which, {}
        except SolverError as err:
            raise SolverInputError(f"initial=odometry: {err}; use initial=spanning-tree") from err
    if which in ("lago", "lago-conditional"):
        from baselines.lago import LagoConfig, lago_poses

        lago = LagoConfig(diagonal="conditional") if which == "lago-conditional" else LagoConfig()
        poses, diag = lago_poses(graph, lago)
        return poses, which, {f"initial_{k}": v for k, v in diag.items()}
    if which == "fastsync":
        from baselines.fastsync import FastSyncConfig, fastsync_poses

        poses, diag = fastsync_poses(graph, FastSyncConfig())
        return poses, which, {f"initial_{k}": v for k, v in diag.items()}
    if which == "shonan":
        from linslam.methods import get_method  # at solve time: back-ends never import each other

        shonan = get_method("shonan")
        est = shonan.solve(graph, shonan.config())
        diag = {f"initial_{k}": v for k, v in est.diagnostics.items()}
        return est.poses, which, diag
    if which in ("linear", "linear-paper", "linear-best"):
        from linslam.methods import get_method  # at solve time: back-ends never import each other

        if which != "linear":
            method = get_method(which)
        else:
            try:
                method = get_method("linear-best")
            except InputError:
                method = get_method("linear")
        est = method.solve(graph, method.config())
        return est.poses, which, {"initial_method": method.name, "initial_status": est.status}
    raise InputError(f"unknown initial guess {which!r}")


# ----- building and running -------------------------------------------------------------------


@dataclass(frozen=True)
class Problem:
    """A factor graph ready to optimise, with what it was built from."""

    fg: gtsam.NonlinearFactorGraph
    values: gtsam.Values
    layout: FactorLayout
    prior: AnchorPrior | None
    gps: GpsPriors | None
    poses0: FloatArray
    initial_name: str
    initial_s: float
    build_s: float
    diagnostics: dict[str, Any]


def build_problem(
    graph: PoseGraph,
    config: GtsamConfig,
    initial: FloatArray | Estimate | None,
    method: str,
    robust: Any | None = None,
) -> Problem:
    """Refuse disconnected graphs, compute the initial guess, build factors and values."""
    require_connected(graph, method)
    t0 = time.perf_counter()
    poses0, initial_name, diag = initial_poses(graph, config.initial, initial)
    t1 = time.perf_counter()
    gps = gps_priors(graph) if config.use_gps else None
    if gps is not None:
        poses0 = align_to_gps(poses0, gps)
    prior = None
    if not gps_fixes_gauge(gps):
        prior = AnchorPrior(graph.anchor, poses0[graph.anchor].copy(), config.prior_sigma)
    fg, layout = build_factor_graph(graph, full_models(graph.information, robust), prior, gps)
    values = values_from_poses(poses0)
    t2 = time.perf_counter()
    diag.update(
        initial=initial_name,
        initial_edge_cost=graph_cost(graph, poses0),
        anchor_prior=prior is not None,
        gps_factors=len(layout.gps),
    )
    return Problem(fg, values, layout, prior, gps, poses0, initial_name, t1 - t0, t2 - t1, diag)


def _set_common(params: Any, config: GtsamConfig) -> None:
    params.setMaxIterations(int(config.max_iterations))
    params.setRelativeErrorTol(float(config.relative_error_tol))
    params.setAbsoluteErrorTol(float(config.absolute_error_tol))
    params.setErrorTol(float(config.error_tol))
    params.setOrderingType(config.ordering)
    params.setLinearSolverType(config.linear_solver)
    params.setVerbosity(config.verbosity)


def lm_params(config: LMConfig) -> gtsam.LevenbergMarquardtParams:
    """`LevenbergMarquardtParams` from an `LMConfig`."""
    params = gtsam.LevenbergMarquardtParams()
    _set_common(params, config)
    params.setlambdaInitial(float(config.lambda_initial))
    params.setlambdaFactor(float(config.lambda_factor))
    params.setlambdaUpperBound(float(config.lambda_upper_bound))
    params.setDiagonalDamping(bool(config.diagonal_damping))
    return params


def _optimizer(config: GtsamConfig) -> tuple[Any, Any]:
    """(params, optimizer class) for LM, GN or Dogleg by the config's type."""
    if isinstance(config, LMConfig):
        return lm_params(config), gtsam.LevenbergMarquardtOptimizer
    if isinstance(config, DoglegConfig):
        dogleg = gtsam.DoglegParams()
        _set_common(dogleg, config)
        dogleg.setDeltaInitial(float(config.delta_initial))
        return dogleg, gtsam.DoglegOptimizer
    gn = gtsam.GaussNewtonParams()
    _set_common(gn, config)
    return gn, gtsam.GaussNewtonOptimizer


def status_of(config: GtsamConfig, history: list[float], iterations: int) -> tuple[str, str]:
    """("converged" | "max_iterations" | "failed", message) from the cost history."""
    final = history[-1]
    if not math.isfinite(final):
        return "failed", f"the error became {final} after {iterations} iterations"
    converged = final <= config.error_tol or (
        len(history) > 1
        and gtsam.checkConvergence(
            config.relative_error_tol,
            config.absolute_error_tol,
            config.error_tol,
            history[-2],
            final,
        )
    )
    if converged:
        return "converged", f"converged after {iterations} iterations, error {final:.6g}"
    if iterations >= config.max_iterations:
        return "max_iterations", f"stopped at max_iterations={iterations}, error {final:.6g}"
    return "failed", f"the optimiser gave up after {iterations} iterations, error {final:.6g}"


@dataclass
class Outcome:
    """What an optimiser run produced, before it becomes an `Estimate`."""

    poses: FloatArray
    optimize_s: float
    iterations: int
    cost: float
    history: list[float]
    status: str
    message: str
    extra: dict[str, Any]


def estimate_from(
    graph: PoseGraph, method: str, config: GtsamConfig, problem: Problem, out: Outcome
) -> Estimate:
    """The `Estimate` of a run: timings split as the module docstring says."""
    cheap = problem.initial_name in _CHEAP_INITIAL
    setup_s = problem.build_s + (problem.initial_s if cheap else 0.0)
    solve_s = out.optimize_s + (0.0 if cheap else problem.initial_s)
    diagnostics = dict(problem.diagnostics)
    diagnostics["edge_cost"] = graph_cost(graph, out.poses)
    diagnostics.update(out.extra)
    return Estimate(
        poses=out.poses,
        method=method,
        config=to_dict(config),
        setup_s=setup_s,
        solve_s=solve_s,
        phases={"initial": problem.initial_s, "build": problem.build_s, "optimize": out.optimize_s},
        iterations=out.iterations,
        cost=out.cost,
        cost_history=tuple(out.history),
        status=out.status,
        message=out.message,
        diagnostics=diagnostics,
    )


@dataclass(frozen=True)
class RobustKernel:
    """A GTSAM m-estimator with its weight w(d) of the whitened residual norm d in numpy."""

    estimator: Any
    """The `gtsam.noiseModel.mEstimator` instance wrapped around every edge's model."""
    weight: Callable[[FloatArray], FloatArray]
    """w(d), vectorised (equal to `estimator.weight(d)`)."""
    rejected_weight: float
    """Edges whose final weight is below this are reported in `rejected_edges`."""


def solve_nonlinear(
    graph: PoseGraph,
    config: GtsamConfig,
    initial: FloatArray | Estimate | None = None,
    *,
    method: str,
    robust: RobustKernel | None = None,
) -> Estimate:
    """LM, GN or Dogleg (chosen by the config's type), optionally with a robust kernel.

    With a kernel, `diagnostics["weights"]` holds each edge's final weight w(d) and
    `rejected_edges` those below `robust.rejected_weight` (with `precision`, `recall`)."""
    problem = build_problem(
        graph, config, initial, method, None if robust is None else robust.estimator
    )
    params, optimizer_type = _optimizer(config)
    history: list[float] = []
    params.iterationHook = lambda _it, _before, after: history.append(float(after))
    t0 = time.perf_counter()
    extra: dict[str, Any] = {}
    try:
        optimizer = optimizer_type(problem.fg, problem.values, params)
        history.append(float(optimizer.error()))
        result = optimizer.optimize()
        iterations = int(optimizer.iterations())
        poses = poses_from_values(result, graph.n_poses)
        cost = float(problem.fg.error(result))
        if isinstance(config, LMConfig):
            extra["lambda"] = float(optimizer.lambda_())
        status, message = status_of(config, history, iterations)
    except RuntimeError as err:
        poses, iterations, cost = problem.poses0, len(history) - 1, math.nan
        status, message = "failed", f"GTSAM raised: {' '.join(str(err).split())}"
    if robust is not None:
        weights = robust.weight(np.sqrt(2.0 * edge_costs(graph, poses)))
        extra["weights"] = weights
        extra.update(detection_diagnostics(graph, np.flatnonzero(weights < robust.rejected_weight)))
    out = Outcome(
        poses, time.perf_counter() - t0, iterations, cost, history, status, message, extra
    )
    return estimate_from(graph, method, config, problem, out)


def solve_lm(
    graph: PoseGraph,
    config: LMConfig | None = None,
    initial: FloatArray | Estimate | None = None,
    *,
    method: str = "gtsam-lm",
) -> Estimate:
    """Levenberg-Marquardt from `initial` (poses or an Estimate) or `config.initial`."""
    return solve_nonlinear(graph, config or LMConfig(), initial, method=method)


def solve_gn(
    graph: PoseGraph,
    config: GaussNewtonConfig | None = None,
    initial: FloatArray | Estimate | None = None,
    *,
    method: str = "gtsam-gn",
) -> Estimate:
    """Gauss-Newton from `initial` or `config.initial`."""
    return solve_nonlinear(graph, config or GaussNewtonConfig(), initial, method=method)


def solve_dogleg(
    graph: PoseGraph,
    config: DoglegConfig | None = None,
    initial: FloatArray | Estimate | None = None,
    *,
    method: str = "gtsam-dogleg",
) -> Estimate:
    """Powell's Dogleg from `initial` or `config.initial`."""
    return solve_nonlinear(graph, config or DoglegConfig(), initial, method=method)
