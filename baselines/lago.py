"""LAGO (`gtsam.lago.initialize`): linear orientation estimation, then a linear position solve.

GTSAM's LAGO (Carlone et al.) reads only the diagonal of each edge's noise model and throws on
anything else, so every edge is given **diagonal** sigmas (`diagonal`, see
`gtsam_graph.diagonal_sigmas`): `marginal` keeps the diagonal of the covariance,
sigma_k = sqrt((I^-1)_kk), each component's standard deviation with the others unknown;
`conditional` keeps the diagonal of the information, sigma_k = 1/sqrt(I_kk), each component's
standard deviation with the others known. LAGO weights its orientation step by the rotation
sigmas and its position step by the translation sigmas, so with correlated information the two
choices weight the edges differently and give different estimates; neither is LAGO's own (it
assumes diagonal noise), so both are offered and the config says which was used. When some
information matrix has off-diagonal terms a `LagoNoiseWarning` is issued once per solve (with a
fixed text, so Python's default filter shows it once per process); `diagnostics` count the
edges affected and the largest correlation dropped.

LAGO's orientation step needs a spanning tree. Its default (`useOdometricPath=True`) takes the
chain of edges (k, k+1) as the tree, with the prior on the smallest key as root, and fails with
`map::at` (an `IndexError`) when some (k, k+1) is missing or the prior is on another pose. Here
`spanning_tree="auto"` uses the odometric path when it is complete and the anchor is pose 0, and
GTSAM's minimum spanning tree (`useOdometricPath=False`) otherwise, and also falls back to the
minimum spanning tree if the odometric path throws; `"odometry"` insists on the odometric path
and raises a `SolverError` naming the first missing edge.

The prior (on `graph.anchor`, at the file's pose for it or the origin, as the spanning-tree guess
does) only fixes the gauge. GPS fixes are not used by LAGO (`lago+lm` adds them in LM).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Any, Literal

import gtsam
import numpy as np

from baselines.gtsam_graph import (
    AnchorPrior,
    build_factor_graph,
    diagonal_models,
    diagonal_sigmas,
    direct_estimate,
    poses_from_values,
)
from linslam.config import check_fields
from linslam.errors import InputError, SolverError, SolverInputError
from linslam.estimate import Estimate
from linslam.graph import PoseGraph, require_connected
from linslam.types import FloatArray, IntArray


class LagoNoiseWarning(UserWarning):
    """Full information matrices were reduced to diagonal noise models for LAGO."""


_DIAGONAL_MESSAGE = {
    "marginal": "LAGO needs diagonal noise models: the edges' correlations were dropped, "
    "keeping the diagonal of each covariance (sigma_k = sqrt((I^-1)_kk))",
    "conditional": "LAGO needs diagonal noise models: the edges' correlations were dropped, "
    "keeping the diagonal of each information matrix (sigma_k = 1/sqrt(I_kk))",
}


@dataclass(frozen=True)
class LagoConfig:
    """Options of `gtsam.lago.initialize`."""

    spanning_tree: Literal["auto", "odometry", "mst"] = "auto"
    """Tree for LAGO's orientation step: odometry (edges (k, k+1), LAGO's default), mst
    (GTSAM's minimum spanning tree), or auto (odometry when the chain is complete and the
    anchor is pose 0, else mst; mst also when the odometric path throws)."""
    prior_sigma: float = 1e-6
    """Sigma (m and rad) of the prior on the anchor pose."""
    diagonal: Literal["marginal", "conditional"] = "marginal"
    """How a full information matrix becomes LAGO's diagonal noise: marginal (keep the
    covariance's diagonal, sigma_k = sqrt((I^-1)_kk)) or conditional (keep the information's
    diagonal, sigma_k = 1/sqrt(I_kk)); equal when the information has no correlations."""

    def __post_init__(self) -> None:
        check_fields(self, positive=("prior_sigma",))


def missing_odometry(graph: PoseGraph) -> IntArray:
    """Poses k whose edge (k, k+1) (either direction) is missing from the graph."""
    n = graph.n_poses
    lo = np.minimum(graph.i, graph.j)
    hi = np.maximum(graph.i, graph.j)
    has = np.zeros(max(n - 1, 0), dtype=bool)
    has[lo[hi - lo == 1]] = True
    return np.flatnonzero(~has)


def anchor_pose(graph: PoseGraph) -> FloatArray:
    """The pose the anchor is held at: the file's pose for it, else the origin."""
    if graph.initial is not None:
        return graph.initial[graph.anchor].copy()
    return np.zeros(3)


def _warn_if_correlated(information: FloatArray, rule: str) -> dict[str, Any]:
    d = np.sqrt(np.diagonal(information, axis1=1, axis2=2))
    corr = np.abs(information) / (d[:, :, None] * d[:, None, :])
    off = corr * (1.0 - np.eye(3))
    affected = int((off.reshape(len(off), 9).max(axis=1, initial=0.0) > 0).sum())
    if affected:
        warnings.warn(_DIAGONAL_MESSAGE[rule], LagoNoiseWarning, stacklevel=3)
    return {
        "diagonalised_edges": affected,
        "max_dropped_correlation": float(off.max(initial=0.0)),
    }


def lago_poses(graph: PoseGraph, config: LagoConfig) -> tuple[FloatArray, dict[str, Any]]:
    """LAGO's poses (n, 3) and diagnostics (tree used, fallback, diagonalisation, timings)."""
    require_connected(graph, "lago")
    t0 = time.perf_counter()
    diag = _warn_if_correlated(graph.information, config.diagonal)
    prior = AnchorPrior(graph.anchor, anchor_pose(graph), config.prior_sigma)
    sigmas = diagonal_sigmas(graph.information, config.diagonal)
    fg, _ = build_factor_graph(graph, diagonal_models(sigmas), prior)
    t1 = time.perf_counter()
    missing = missing_odometry(graph)
    chain_ok = len(missing) == 0 and graph.anchor == 0
    tree = config.spanning_tree
    if tree == "odometry" and not chain_ok:
        where = (
            f"edge ({missing[0]}, {missing[0] + 1}) is missing ({len(missing)} gaps)"
            if len(missing)
            else f"the anchor is pose {graph.anchor}, not 0"
        )
        raise SolverInputError(
            f"lago: the odometric path needs an edge (k, k+1) for every k and the anchor at "
            f"pose 0, but {where}; use spanning_tree=mst or auto"
        )
    if tree == "auto":
        tree = "odometry" if chain_ok else "mst"
        if not chain_ok:
            diag["lago_fallback"] = (
                f"odometric path incomplete ({len(missing)} missing (k, k+1) edges, anchor "
                f"{graph.anchor}): used the minimum spanning tree"
            )
    try:
        values = gtsam.lago.initialize(fg, tree == "odometry")
    except (IndexError, RuntimeError) as err:
        if config.spanning_tree != "auto" or tree == "mst":
            raise SolverError(f"lago ({tree} tree) failed: {' '.join(str(err).split())}") from err
        diag["lago_fallback"] = f"odometric path failed ({err}): used the minimum spanning tree"
        tree = "mst"
        try:
            values = gtsam.lago.initialize(fg, False)
        except (IndexError, RuntimeError) as err2:
            raise SolverError(f"lago (mst tree) failed: {' '.join(str(err2).split())}") from err2
    t2 = time.perf_counter()
    diag.update(lago_tree=tree, lago_diagonal=config.diagonal, build_s=t1 - t0, lago_s=t2 - t1)
    if graph.gps is not None and len(graph.gps):
        diag["gps_ignored"] = len(graph.gps)
    return poses_from_values(values, graph.n_poses), diag


def solve_lago(
    graph: PoseGraph,
    config: LagoConfig | None = None,
    initial: FloatArray | Estimate | None = None,
    *,
    method: str = "lago",
) -> Estimate:
    """LAGO as a back-end: a direct method (no iterations); cost is the Gaussian edge cost."""
    if initial is not None:
        raise InputError(f"{method}: a direct method takes no initial estimate")
    config = config or LagoConfig()
    poses, diag = lago_poses(graph, config)
    message = f"LAGO ({diag['lago_tree']} tree)"
    if "lago_fallback" in diag:
        message += f"; {diag['lago_fallback']}"
    return direct_estimate(graph, poses, diag, method, config, "lago", message)
