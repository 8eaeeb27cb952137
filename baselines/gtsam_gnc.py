"""Graduated non-convexity (`gtsam.GncLMOptimizer`, TLS or GM) around GTSAM's LM.

GNC (Yang, Antonante, Tzoumas, Carlone 2020) alternates weighted LM solves with weight updates
while a control parameter mu makes the surrogate loss gradually non-convex. The problem is built
as for LM (`gtsam_optim.build_problem`); the anchor prior is always a known inlier, and by default
the odometry edges too (`known_inliers="prior+odometry"`, `GncParams.setKnownInliers`): at
GTSAM's defaults without them GNC rejects 48 genuine edges on manhattan.g2o and takes 9 s. An
edge is an inlier when its error is below chi2(3, inlier_probability) / 2. The final weights
(TLS: 1 inlier, 0 outlier) are returned in `diagnostics["weights"]` (edges, in edge order),
with `outliers` and `rejected_edges` (their indices below `outlier_weight`, the latter a sorted
list scored by `precision` and `recall` against the labels) and `gps_weights`. The registry
runs the path-composition removal (`linslam.outliers`) first with `outlier_removal`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Literal

import gtsam
import numpy as np

from baselines.gtsam_graph import factor_costs, poses_from_values
from baselines.gtsam_optim import (
    FloatArray,
    LMConfig,
    Outcome,
    build_problem,
    estimate_from,
    lm_params,
)
from linslam.config import check_fields
from linslam.estimate import Estimate
from linslam.graph import EdgeKind, PoseGraph
from linslam.outliers import detection_diagnostics


@dataclass(frozen=True)
class GncConfig(LMConfig):
    """Graduated non-convexity around LM (`gtsam.GncLMOptimizer`), GTSAM's GNC defaults."""

    loss: Literal["TLS", "GM"] = "TLS"
    """Robust loss: truncated least squares or Geman-McClure."""
    inlier_probability: float = 0.99
    """An edge is an inlier when its error is below chi2(3, p)/2 (GTSAM default p = 0.99)."""
    gnc_max_iterations: int = 100
    """Maximum GNC outer iterations (GTSAM default 100)."""
    mu_step: float = 1.4
    """Factor by which GNC's control parameter mu changes per outer iteration (default 1.4)."""
    gnc_relative_cost_tol: float = 1e-5
    """GNC stops when the weighted cost changes by less than this fraction (default 1e-5)."""
    weights_tol: float = 1e-4
    """TLS: GNC stops when every weight is within this of 0 or 1 (default 1e-4)."""
    known_inliers: Literal["prior", "prior+odometry"] = "prior+odometry"
    """Factors GNC may not down-weight: the anchor prior, and (default) the odometry edges
    (`graph.kinds()`: the labels, else consecutive poses)."""
    outlier_weight: float = 0.5
    """Edges whose final weight is below this are reported as outliers in diagnostics."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(
            self,
            open_unit=("inlier_probability",),
            counts=("gnc_max_iterations",),
            above_one=("mu_step",),
            non_negative=("gnc_relative_cost_tol", "weights_tol"),
            closed_unit=("outlier_weight",),
        )


def solve_gnc(
    graph: PoseGraph,
    config: GncConfig | None = None,
    initial: FloatArray | Estimate | None = None,
    *,
    method: str = "gtsam-gnc",
) -> Estimate:
    """GNC around LM; the final weights (1 inlier, 0 outlier for TLS) go to diagnostics.

    `iterations` counts the inner LM iterations over all GNC rounds and `cost_history` their
    errors in order (each round re-weights, so the history is not monotone across rounds);
    `diagnostics["gnc_rounds"]` is the number of inner LM solves. `cost` is the weighted
    Gaussian error sum_k w_k e_k at the result, the objective of GNC's last round.
    """
    config = config or GncConfig()
    problem = build_problem(graph, config, initial, method)
    base = lm_params(config)
    hooks: list[tuple[int, float]] = []
    base.iterationHook = lambda it, _before, after: hooks.append((int(it), float(after)))
    params = gtsam.GncLMParams(base)
    params.setLossType(getattr(gtsam.GncLossType, config.loss))
    params.maxIterations = int(config.gnc_max_iterations)  # the setter prints a warning
    params.setLambdaStep(float(config.mu_step))  # GTSAM calls mu's step "lambdaStep"
    params.setRelativeCostTol(float(config.gnc_relative_cost_tol))
    params.setWeightsTol(float(config.weights_tol))
    inliers = [] if problem.layout.prior is None else [problem.layout.prior]
    if config.known_inliers == "prior+odometry":
        inliers += np.flatnonzero(graph.kinds() == EdgeKind.ODOMETRY).tolist()
    params.setKnownInliers(inliers)
    t0 = time.perf_counter()
    optimizer = gtsam.GncLMOptimizer(problem.fg, problem.values, params)
    optimizer.setInlierCostThresholdsAtProbability(float(config.inlier_probability))
    history = [float(problem.fg.error(problem.values))]
    try:
        result = optimizer.optimize()
    except RuntimeError as err:
        failed = Outcome(
            problem.poses0,
            time.perf_counter() - t0,
            len(hooks),
            math.nan,
            history + [h[1] for h in hooks],
            "failed",
            f"GTSAM raised: {' '.join(str(err).split())}",
            {},
        )
        return estimate_from(graph, method, config, problem, failed)
    optimize_s = time.perf_counter() - t0
    history += [h[1] for h in hooks]
    poses = poses_from_values(result, graph.n_poses)
    weights = np.asarray(optimizer.getWeights(), dtype=np.float64)
    cost = float(weights @ factor_costs(graph, poses, problem.prior, problem.gps))
    rounds = sum(1 for it, _ in hooks if it == 1)
    edge_w = weights[: graph.n_edges]
    extra = {
        "weights": edge_w,
        "outliers": np.flatnonzero(edge_w < config.outlier_weight),
        "n_outliers": int((edge_w < config.outlier_weight).sum()),
        **detection_diagnostics(graph, np.flatnonzero(edge_w < config.outlier_weight)),
        "gps_weights": weights[problem.layout.gps],
        "gnc_rounds": rounds,
        "inlier_thresholds": float(np.asarray(optimizer.getInlierCostThresholds())[0])
        if graph.n_edges
        else math.nan,
    }
    if not math.isfinite(cost):
        status, message = "failed", f"the weighted error became {cost}"
    elif rounds - 1 >= config.gnc_max_iterations:
        status, message = "max_iterations", f"stopped at gnc_max_iterations={rounds - 1}"
    else:
        status = "converged"
        message = (
            f"GNC ({config.loss}) converged after {max(rounds - 1, 0)} rounds, "
            f"{extra['n_outliers']} edges with weight < {config.outlier_weight}"
        )
    out = Outcome(poses, optimize_s, len(hooks), cost, history, status, message, extra)
    return estimate_from(graph, method, config, problem, out)
