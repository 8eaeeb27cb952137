"""GTSAM factor graphs and values built from a `PoseGraph`, and poses read back from values.

Factor layout (every builder here keeps it, so factor indices mean the same thing everywhere):
factors 0..m-1 are the graph's edges in edge order (`BetweenFactorPose2`), then the anchor prior
(`PriorFactorPose2`, when there is one), then one `PoseTranslationPrior2D` per GPS fix.

Constructing the factors is the one place where a Python loop over edges is accepted (GTSAM's
Python API has no batch constructor); callers time it separately as setup.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gtsam
import numpy as np

from linslam import se2
from linslam.config import to_dict
from linslam.cost import edge_costs
from linslam.errors import SolverError
from linslam.estimate import Estimate
from linslam.graph import PoseGraph
from linslam.types import FloatArray, IntArray


@dataclass(frozen=True)
class AnchorPrior:
    """A tight isotropic prior that fixes the gauge at one pose."""

    key: int
    """Pose index the prior is on (normally `graph.anchor`)."""
    pose: FloatArray
    """The pose (x, y, theta) the prior holds it at, shape (3,)."""
    sigma: float
    """Standard deviation of the prior in metres and radians alike."""


@dataclass(frozen=True)
class GpsPriors:
    """GPS fixes as planar position priors."""

    node: IntArray
    """Pose index of each fix, shape (k,)."""
    xy: FloatArray
    """Planar position of each fix in metres, shape (k, 2)."""
    sigma_m: FloatArray
    """Isotropic standard deviation of each fix in metres, shape (k,)."""


@dataclass(frozen=True)
class FactorLayout:
    """Where each kind of factor sits in a built factor graph."""

    n_edges: int
    """Factors 0..n_edges-1 are the edges, in the graph's edge order."""
    prior: int | None
    """Index of the anchor prior factor, or None."""
    gps: IntArray
    """Indices of the GPS factors, in the order of `GpsPriors.node`."""


def gps_priors(graph: PoseGraph) -> GpsPriors | None:
    """The graph's GPS fixes in its planar frame, or None when it has none.

    Back-ends work in the planar frame of `GpsFixes.planar`; geodetic fixes without planar
    positions are refused (project them first, with `linslam.geo`).
    """
    gps = graph.gps
    if gps is None or len(gps) == 0:
        return None
    if gps.planar is None:
        raise SolverError(
            f"graph {graph.name or ''} has {len(gps)} GPS fixes without planar positions; "
            "project them to the graph's planar frame first (linslam.geo.LocalProjection)"
        )
    return GpsPriors(
        node=np.asarray(gps.node, dtype=np.int64),
        xy=np.asarray(gps.planar, dtype=np.float64),
        sigma_m=np.asarray(gps.sigma_m, dtype=np.float64),
    )


def align_to_gps(poses: FloatArray, gps: GpsPriors) -> FloatArray:
    """`poses` moved by the rigid motion that best fits their positions to the GPS fixes.

    With fixes at two or more distinct places this is the weighted 2D Kabsch fit; with one
    place only a translation. Used to bring a spanning-tree guess (in the anchor's frame) into
    the GPS frame before optimising with GPS factors.
    """
    w = 1.0 / gps.sigma_m**2
    p = poses[gps.node, :2]
    p_mean = (w[:, None] * p).sum(0) / w.sum()
    q_mean = (w[:, None] * gps.xy).sum(0) / w.sum()
    a = p - p_mean
    b = gps.xy - q_mean
    # rotation angle maximising sum w <R a, b>: atan2 of the cross and dot sums
    cross = float((w * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])).sum())
    dot = float((w * (a * b).sum(1)).sum())
    angle = float(np.arctan2(cross, dot)) if gps_spread(gps) > 0 else 0.0
    c, s = np.cos(angle), np.sin(angle)
    t = q_mean - np.array([c * p_mean[0] - s * p_mean[1], s * p_mean[0] + c * p_mean[1]])
    return se2.compose(np.array([t[0], t[1], angle]), poses)


def gps_spread(gps: GpsPriors) -> float:
    """Largest distance of a fix from the first one (0 when all fixes are at one place)."""
    return float(np.max(np.linalg.norm(gps.xy - gps.xy[0], axis=1)))


def gps_fixes_gauge(gps: GpsPriors | None) -> bool:
    """Whether the GPS fixes alone fix the gauge: fixes on two distinct poses at distinct places."""
    if gps is None:
        return False
    return len(np.unique(gps.node)) >= 2 and gps_spread(gps) > 0


# ----- noise models ---------------------------------------------------------------------------


def full_models(information: FloatArray, robust: Any | None = None) -> list[Any]:
    """`Gaussian.Information` per edge, wrapped in `Robust.Create(robust, ...)` when given."""
    models: list[Any] = []
    for info in information:
        model = gtsam.noiseModel.Gaussian.Information(info)
        models.append(model if robust is None else gtsam.noiseModel.Robust.Create(robust, model))
    return models


def diagonal_sigmas(information: FloatArray, rule: str = "marginal") -> FloatArray:
    """Per-edge diagonal sigmas (x, y, theta) of full information matrices, shape (m, 3).

    `marginal`: sigma_k = sqrt((I^-1)_kk), each component's marginal standard deviation (the
    other components unknown): the diagonal of the covariance is kept. `conditional`:
    sigma_k = 1/sqrt(I_kk), each component's standard deviation were the others known: the
    diagonal of the information is kept, which is smaller when components are correlated and so
    weights the edge more. Either way the correlations are dropped; without correlations the
    two agree.
    """
    if rule == "marginal":
        cov = np.linalg.inv(information)
        return np.sqrt(np.diagonal(cov, axis1=1, axis2=2)).copy()
    if rule == "conditional":
        return np.asarray(1.0 / np.sqrt(np.diagonal(information, axis1=1, axis2=2)))
    raise ValueError(f"unknown diagonalisation {rule!r}")


def diagonal_models(sigmas: FloatArray) -> list[Any]:
    """`Diagonal.Sigmas` per edge from (m, 3) sigmas."""
    return [gtsam.noiseModel.Diagonal.Sigmas(np.ascontiguousarray(s)) for s in sigmas]


def isotropic_models(sigma: FloatArray) -> list[Any]:
    """`Isotropic.Sigma(3, s)` per edge from (m,) sigmas."""
    return [gtsam.noiseModel.Isotropic.Sigma(3, float(s)) for s in sigma]


# ----- graphs and values ----------------------------------------------------------------------


def build_factor_graph(
    graph: PoseGraph,
    models: Sequence[Any],
    prior: AnchorPrior | None,
    gps: GpsPriors | None = None,
    measurement: FloatArray | None = None,
) -> tuple[gtsam.NonlinearFactorGraph, FactorLayout]:
    """The factor graph of `graph` with one noise model per edge, the prior and GPS factors.

    `measurement` replaces the graph's measurements (FAST-Sync scales the translations).
    """
    meas = graph.measurement if measurement is None else measurement
    if len(models) != graph.n_edges:
        raise ValueError(f"{len(models)} noise models for {graph.n_edges} edges")
    fg = gtsam.NonlinearFactorGraph()
    edges = zip(graph.i.tolist(), graph.j.tolist(), meas.tolist(), models, strict=True)
    for a, b, z, model in edges:
        fg.add(gtsam.BetweenFactorPose2(a, b, gtsam.Pose2(*z), model))
    prior_index = None
    if prior is not None:
        prior_index = int(fg.size())
        fg.add(
            gtsam.PriorFactorPose2(
                int(prior.key),
                gtsam.Pose2(*np.asarray(prior.pose, dtype=float).tolist()),
                gtsam.noiseModel.Isotropic.Sigma(3, float(prior.sigma)),
            )
        )
    gps_index = np.zeros(0, dtype=np.int64)
    if gps is not None:
        start = int(fg.size())
        for node, xy, sigma in zip(gps.node.tolist(), gps.xy, gps.sigma_m.tolist(), strict=True):
            fg.add(
                gtsam.PoseTranslationPrior2D(
                    node, np.ascontiguousarray(xy), gtsam.noiseModel.Isotropic.Sigma(2, sigma)
                )
            )
        gps_index = np.arange(start, int(fg.size()), dtype=np.int64)
    return fg, FactorLayout(graph.n_edges, prior_index, gps_index)


def values_from_poses(poses: FloatArray) -> gtsam.Values:
    """`gtsam.Values` with `Pose2` keys 0..n-1."""
    values = gtsam.Values()
    for k, (x, y, th) in enumerate(np.asarray(poses, dtype=float).tolist()):
        values.insert(k, gtsam.Pose2(x, y, th))
    return values


def poses_from_values(values: gtsam.Values, n: int) -> FloatArray:
    """(n, 3) poses of keys 0..n-1 from values holding exactly those `Pose2` keys."""
    poses = np.asarray(gtsam.utilities.extractPose2(values), dtype=np.float64)
    if poses.shape != (n, 3):
        raise SolverError(f"GTSAM returned {poses.shape[0]} poses, expected {n}")
    keys = np.asarray(values.keys(), dtype=np.int64)
    if not np.array_equal(keys, np.arange(n)):
        # extractPose2 follows the values' key order; put the rows in pose order
        out = np.empty_like(poses)
        out[keys] = poses
        return out
    return poses


def factor_costs(
    graph: PoseGraph,
    poses: FloatArray,
    prior: AnchorPrior | None,
    gps: GpsPriors | None,
) -> FloatArray:
    """Gaussian error of every factor in layout order, vectorised (no GTSAM call).

    Edges: `linslam.cost.edge_costs`; the prior: 0.5 |Log(prior^-1 T)|^2 / sigma^2; a GPS fix:
    0.5 |p - xy|^2 / sigma^2. Their sum is GTSAM's `graph.error` of the non-robust graph.
    """
    parts = [edge_costs(graph, poses)]
    if prior is not None:
        r = se2.log(se2.between(np.asarray(prior.pose, dtype=float), poses[prior.key]))
        parts.append(np.array([0.5 * float(r @ r) / prior.sigma**2]))
    if gps is not None:
        d = poses[gps.node, :2] - gps.xy
        parts.append(0.5 * (d * d).sum(1) / gps.sigma_m**2)
    return np.concatenate(parts)


def direct_estimate(
    graph: PoseGraph,
    poses: FloatArray,
    diag: dict[str, Any],
    method: str,
    config: Any,
    phase: str,
    message: str,
) -> Estimate:
    """The `Estimate` of a direct (non-iterative) GTSAM method such as LAGO or FAST-Sync.

    `diag` must hold `build_s` and `<phase>_s`. A direct method evaluates no objective, so the
    cost is None: the harness scores the poses (`linslam.cost.graph_cost`) outside its timing.
    """
    return Estimate(
        poses=poses,
        method=method,
        config=to_dict(config),
        setup_s=diag["build_s"],
        solve_s=diag[f"{phase}_s"],
        phases={"build": diag["build_s"], phase: diag[f"{phase}_s"]},
        iterations=0,
        cost=None,
        cost_history=(),
        status="ok",
        message=message,
        diagnostics=diag,
    )
