"""FAST-Sync (`gtsam.fastSyncPose2`): the sparse chordal relaxation of SE(2) synchronisation.

FAST-Sync solves, for every edge, min |X_j - X_i Z_ij|_F^2 / sigma_ij^2 over unconstrained 3x3
matrices X, fixes the last key of its elimination ordering to the identity, and then projects
each X to SE(2) (closest rotation, translation kept). Per edge the chordal residual is
|R_j - R_i R_ij|_F^2 + |t_j - t_i - R_i t_ij|^2 ~ 2 dtheta^2 + |dt|^2: the two columns of the
rotation act like two virtual points at distance 1 along the pose's axes, which is the linear
back-end's virtual-point construction with axis length L = 1.

GTSAM accepts only isotropic noise (`noiseModel.Isotropic`), one sigma per edge. The sigma is
chosen from the edge's information after translation scaling (`sigma_rule`):

- `geometric` (default): sigma = det(I)^(-1/6), the inverse square root of the geometric mean
  of the information's eigenvalues: the isotropic model whose uncertainty ellipsoid has the
  same volume; invariant to the basis and to rotating the frame.
- `trace`: sigma = sqrt(3 / trace(I)), from the arithmetic mean eigenvalue (dominated by the
  most certain component).
- `unit`: sigma = 1 for every edge (all edges equal).

On graphs whose edges all share one information matrix (intel, manhattan) the rule only sets a
global weight and does not change the result; what matters there is `translation_scale` s:
translations are multiplied by s before the sync and divided by s after, which weights
translation against rotation by s^2 in the chordal cost. It corresponds to the linear
back-end's axis length L = 1/s (s = 1: GTSAM as is). `translation_scale=none` picks the s
that makes the chordal weighting match the information's: 2 I_tt / s^2 = I_thth with the
medians of the translation (mean of the xx and yy entries) and rotation information.

The estimate depends on the sigmas only through their ratios (the minimiser of a weighted
least-squares cost does not change when every weight is multiplied by one factor), so the
sigmas handed to GTSAM are divided by the geometric midpoint of the smallest and the largest:
information of 1e300 or 1e-300, whose 1/sigma^2 GTSAM cannot form, gives the same estimate as
information of 1 (`diagnostics["sigma_min"]`/`["sigma_max"]` keep the edges' own sigmas).
Only sigmas spanning a ratio of more than `MAX_SIGMA_RATIO` are refused.

The result depends on the ordering (its last key is the gauge of the relaxation, which is only
invariant to rigid motions), so the ordering is part of the config. A prior on `graph.anchor`
left-aligns the result (it does not enter the relaxation). GPS fixes are not used.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Literal

import gtsam
import numpy as np

from baselines.gtsam_graph import (
    AnchorPrior,
    build_factor_graph,
    direct_estimate,
    isotropic_models,
    poses_from_values,
)
from baselines.lago import anchor_pose
from linslam.config import check_fields
from linslam.errors import InputError, SolverError, SolverInputError
from linslam.estimate import Estimate
from linslam.graph import PoseGraph, require_connected
from linslam.types import FloatArray

MAX_SIGMA_RATIO = 1e150
"""Largest ratio of the largest to the smallest edge sigma: the weights 1/sigma^2 around their
midpoint then stay within 1e-150..1e150, far from overflow and underflow."""


@dataclass(frozen=True)
class FastSyncConfig:
    """Options of `gtsam.fastSyncPose2` and how the isotropic noise is chosen."""

    sigma_rule: Literal["geometric", "trace", "unit"] = "geometric"
    """Isotropic sigma per edge from its (scaled) information: geometric (det^(-1/6)), trace
    (sqrt(3/trace)) or unit (1)."""
    translation_scale: float | None = 1.0
    """Multiply translations by this before the sync and divide after (the linear back-end's
    axis length is 1/scale); none: the information-matched scale sqrt(2 I_tt / I_thth)."""
    ordering: Literal["METIS", "COLAMD", "NATURAL"] = "METIS"
    """Elimination ordering; its last key is fixed to the identity (GTSAM default METIS)."""
    prior_sigma: float = 1e-6
    """Sigma of the prior on the anchor that left-aligns the result."""

    def __post_init__(self) -> None:
        check_fields(self, positive=("prior_sigma", "translation_scale"))


def information_matched_scale(information: FloatArray) -> float:
    """The translation scale s with 2 I_tt / s^2 = I_thth (medians over the edges)."""
    i_tt = float(np.median(0.5 * (information[:, 0, 0] + information[:, 1, 1])))
    i_rr = float(np.median(information[:, 2, 2]))
    return float(np.sqrt(2.0 * i_tt / i_rr))


def scaled_information(information: FloatArray, scale: float) -> FloatArray:
    """Information of the measurement with translations multiplied by `scale`."""
    d = np.array([1.0 / scale, 1.0 / scale, 1.0])
    return information * d[None, :, None] * d[None, None, :]


def isotropic_sigmas(information: FloatArray, rule: str) -> FloatArray:
    """One sigma per edge, shape (m,), by `rule` (see the module docstring).

    Each matrix is divided by its largest entry first (and the sigma scaled back), so that
    information near the limits of a double (1e300, 1e-300) gives a finite sigma: its
    determinant or trace alone would overflow or underflow.
    """
    if rule == "unit":
        return np.ones(len(information))
    if rule not in ("geometric", "trace"):
        raise ValueError(f"unknown sigma rule {rule!r}")
    if len(information) == 0:
        return np.zeros(0)
    peak = np.abs(information).reshape(len(information), -1).max(axis=1)
    unit = information / peak[:, None, None]
    if rule == "geometric":
        spread = np.linalg.det(unit) ** (-1.0 / 6.0)
    else:
        spread = np.sqrt(3.0 / np.trace(unit, axis1=1, axis2=2))
    return np.asarray(spread / np.sqrt(peak), dtype=np.float64)


def relative_sigmas(graph: PoseGraph, sigma: FloatArray) -> FloatArray:
    """`sigma` divided by the geometric midpoint of its extremes (the estimate is the same,
    see the module docstring); `SolverInputError` naming the two edges when they span more
    than `MAX_SIGMA_RATIO`."""
    lo, hi = int(np.argmin(sigma)), int(np.argmax(sigma))
    ratio = sigma[hi] / sigma[lo]
    if not ratio <= MAX_SIGMA_RATIO:
        raise SolverInputError(
            f"fastsync: the isotropic sigmas of {edge_name(graph, lo)} ({sigma[lo]:.3g}) and "
            f"{edge_name(graph, hi)} ({sigma[hi]:.3g}) differ by a factor {ratio:.3g} > "
            f"{MAX_SIGMA_RATIO:.0e}: their weights cannot be represented together"
        )
    return np.asarray(sigma / (np.sqrt(sigma[lo]) * np.sqrt(sigma[hi])), dtype=np.float64)


def edge_name(graph: PoseGraph, e: int) -> str:
    """`edge a-b (line N)` by the file's vertex ids (the line when the graph came from a file)."""
    ids, lines = graph.ids, graph.edge_lines()
    where = f" (line {lines[e]})" if lines is not None else ""
    return f"edge {ids[graph.i[e]]}-{ids[graph.j[e]]}{where}"


def fastsync_poses(graph: PoseGraph, config: FastSyncConfig) -> tuple[FloatArray, dict[str, Any]]:
    """FAST-Sync's poses (n, 3) in the graph's units, and diagnostics."""
    require_connected(graph, "fastsync")
    if graph.n_edges == 0:  # connected: one pose, which the anchor prior puts where it is held
        return anchor_pose(graph)[None, :], {"translation_scale": 1.0, "build_s": 0.0,
                                              "fastsync_s": 0.0}
    t0 = time.perf_counter()
    scale = config.translation_scale
    if scale is None:
        scale = information_matched_scale(graph.information)
    if not scale > 0:
        raise SolverInputError(f"fastsync: translation_scale must be positive, got {scale}")
    meas = graph.measurement.copy()
    meas[:, :2] *= scale
    sigma = isotropic_sigmas(scaled_information(graph.information, scale), config.sigma_rule)
    pose_a = anchor_pose(graph)
    pose_a[:2] *= scale
    prior = AnchorPrior(graph.anchor, pose_a, config.prior_sigma)
    models = isotropic_models(relative_sigmas(graph, sigma))
    fg, _ = build_factor_graph(graph, models, prior, measurement=meas)
    t1 = time.perf_counter()
    ordering = getattr(gtsam.Ordering.OrderingType, config.ordering)
    try:
        values = gtsam.fastSyncPose2(fg, ordering)
    except RuntimeError as err:
        raise SolverError(f"fastsync failed: {' '.join(str(err).split())}") from err
    t2 = time.perf_counter()
    poses = poses_from_values(values, graph.n_poses).copy()
    poses[:, :2] /= scale
    diag: dict[str, Any] = {
        "translation_scale": float(scale),
        "sigma_min": float(sigma.min()),
        "sigma_max": float(sigma.max()),
        "build_s": t1 - t0,
        "fastsync_s": t2 - t1,
    }
    if graph.gps is not None and len(graph.gps):
        diag["gps_ignored"] = len(graph.gps)
    return poses, diag


def solve_fastsync(
    graph: PoseGraph,
    config: FastSyncConfig | None = None,
    initial: FloatArray | Estimate | None = None,
    *,
    method: str = "fastsync",
) -> Estimate:
    """FAST-Sync as a back-end: a direct method; cost is the Gaussian edge cost."""
    if initial is not None:
        raise InputError(f"{method}: a direct method takes no initial estimate")
    config = config or FastSyncConfig()
    poses, diag = fastsync_poses(graph, config)
    message = (
        f"FAST-Sync ({config.sigma_rule} sigma, translation scale {diag['translation_scale']:.4g})"
    )
    return direct_estimate(graph, poses, diag, method, config, "fastsync", message)
