"""Shonan rotation averaging (`gtsam.ShonanAveraging2`), then a linear position solve.

Shonan averaging (Dellaert et al.) solves rotation averaging over SO(2)^n by a Riemannian
staircase: it optimises the rotations lifted to SO(p), p = p_min, p_min + 1, ..., and at each
level computes the minimum eigenvalue of the certificate matrix; when that eigenvalue is above
`optimality_threshold` (a small negative number, for round-off) the rounded solution is the
global optimum of the rotation problem (certified); otherwise it descends along the eigenvector
into SO(p + 1). `ShonanAveraging2.run(p_min, p_max)` runs the staircase from GTSAM's own start
and raises when no level certifies (`Shonan::run did not converge for given pMax`) or an
eigenvalue cannot be computed (`SparseMinimumEigenValue failed`); then the rotations are those
of one uncertified solve at SO(p_min). `diagnostics["certified"]` says which happened: an
uncertified result is a diagnostic (status "ok", the message says why), never an exception.

GTSAM's g2o constructor refuses correlated information, so the problem is built from a list of
`BetweenFactorPose2`; Shonan reads only the rotation variance of each factor's covariance, so
each factor gets an isotropic model whose sigma is the edge's rotation sigma (`rotation_sigma`):
`marginal` sqrt((I^-1)_thth), the rotation's standard deviation with the translation unknown
(what GTSAM itself reads from a full covariance), or `conditional` 1/sqrt(I_thth), its standard
deviation were the translation known.

Positions given the rotations are the weighted linear least-squares solution of the edges'
translation residuals with the rotations held fixed: per edge, t_j - t_i = R_i t_ij plus the
shift that the translation-rotation correlation of I implies for the edge's fixed rotation
residual, weighted by the translation block of I rotated into the world frame; the anchor's
position is held at its pose, the rotations are turned so the anchor's heading is its pose's.
This is the exact minimiser of the Gaussian edge cost over the positions when the rotation
residuals are small (it neglects Pose2's Logmap coupling), and exact on noise-free data.

Shonan's time grows quickly with the graph (the eigenvalue solve), so graphs above `max_poses`
are refused with a `SolverInputError` naming the size and the knob; the default keeps the
staircase within the budget stated at `DEFAULT_MAX_POSES`. GPS fixes are not used
(`shonan+lm` adds them in LM).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Literal

import gtsam
import numpy as np
import scipy.sparse
import scipy.sparse.linalg

from baselines.gtsam_graph import direct_estimate
from baselines.lago import anchor_pose
from linslam import se2
from linslam.config import check_fields
from linslam.errors import InputError, SolverError, SolverInputError
from linslam.estimate import Estimate
from linslam.graph import PoseGraph, require_connected
from linslam.types import FloatArray, IntArray

DEFAULT_MAX_POSES = 20000
"""Default size limit: the budget is 60 s for Shonan's staircase on one graph (one thread);
graphs up to this size were measured to finish within it, twice this size did not."""


@dataclass(frozen=True)
class ShonanConfig:
    """Options of `gtsam.ShonanAveraging2` and of the position solve after it."""

    rotation_sigma: Literal["marginal", "conditional"] = "marginal"
    """Rotation sigma per edge from its information: marginal sqrt((I^-1)_thth) (the
    translation unknown; what GTSAM reads from a full covariance) or conditional
    1/sqrt(I_thth) (the translation known)."""
    p_min: int = 2
    """First level SO(p_min) of the Riemannian staircase (2: the rotations themselves)."""
    p_max: int = 10
    """Last level of the staircase; reaching it without a certificate is "uncertified"."""
    optimality_threshold: float = -1e-4
    """A level is certified when the certificate's minimum eigenvalue exceeds this (GTSAM's
    default; slightly negative for round-off)."""
    max_poses: int = DEFAULT_MAX_POSES
    """Refuse graphs with more poses than this (Shonan's time grows quickly with size)."""
    max_iterations: int = 50
    """Most LM iterations per staircase level (GTSAM's Shonan default)."""
    relative_error_tol: float = 1e-6
    """LM at each level stops when the cost decreases by less than this fraction."""

    def __post_init__(self) -> None:
        check_fields(
            self,
            counts=("p_min", "p_max", "max_poses", "max_iterations"),
            non_negative=("relative_error_tol",),
        )
        if self.p_min < 2 or self.p_max < self.p_min:
            raise ValueError(
                f"p_min must be >= 2 and p_max >= p_min, got p_min={self.p_min}, "
                f"p_max={self.p_max}"
            )
        if not self.optimality_threshold <= 0:
            raise ValueError(
                f"optimality_threshold must be a number <= 0, got {self.optimality_threshold}"
            )


def rotation_sigmas(information: FloatArray, rule: str) -> FloatArray:
    """Per-edge rotation sigma (m,) by `rule` (marginal or conditional, see the module)."""
    if rule == "marginal":
        return np.sqrt(np.linalg.inv(information)[:, 2, 2])
    if rule == "conditional":
        return np.asarray(1.0 / np.sqrt(information[:, 2, 2]), dtype=np.float64)
    raise ValueError(f"unknown rotation sigma rule {rule!r}")


def shonan_factors(graph: PoseGraph, config: ShonanConfig) -> list[gtsam.BetweenFactorPose2]:
    """One `BetweenFactorPose2` per edge with an isotropic model of the edge's rotation sigma."""
    sigma = rotation_sigmas(graph.information, config.rotation_sigma)
    return [
        gtsam.BetweenFactorPose2(a, b, gtsam.Pose2(*z), gtsam.noiseModel.Isotropic.Sigma(3, s))
        for a, b, z, s in zip(
            graph.i.tolist(), graph.j.tolist(), graph.measurement.tolist(), sigma.tolist(),
            strict=True,
        )
    ]


def shonan_problem(
    factors: list[gtsam.BetweenFactorPose2], config: ShonanConfig, certify: bool = True
) -> gtsam.ShonanAveraging2:
    """The `ShonanAveraging2` problem of the factors' rotations."""
    lm = gtsam.LevenbergMarquardtParams.CeresDefaults()
    lm.setMaxIterations(int(config.max_iterations))
    lm.setRelativeErrorTol(float(config.relative_error_tol))
    params = gtsam.ShonanAveragingParameters2(lm)
    params.setOptimalityThreshold(float(config.optimality_threshold))
    params.setCertifyOptimality(certify)
    return gtsam.ShonanAveraging2(factors, params)


def staircase(
    factors: list[gtsam.BetweenFactorPose2], config: ShonanConfig
) -> tuple[gtsam.Values, dict[str, Any]]:
    """Rot2 values and what certified them (or did not).

    `ShonanAveraging2.run(p_min, p_max)` (GTSAM's own start) returns only certified rotations
    and raises otherwise; then the rotations are those of one uncertified solve at SO(p_min)."""
    try:
        values, min_eigenvalue = shonan_problem(factors, config).run(
            int(config.p_min), int(config.p_max)
        )
        return values, {"certified": True, "min_eigenvalue": float(min_eigenvalue)}
    except RuntimeError as err:
        diag: dict[str, Any] = {"certified": False, "min_eigenvalue": float("nan"),
                                "certificate_error": " ".join(str(err).split())}
    level = int(config.p_min)
    values, _ = shonan_problem(factors, config, certify=False).run(level, level)
    return values, diag


def rotations_from_values(values: gtsam.Values, n: int) -> FloatArray:
    """Headings (n,) of the Rot2 keys 0..n-1 (GTSAM's Python API reads one key at a time)."""
    return np.array([values.atRot2(k).theta() for k in range(n)], dtype=np.float64)


def positions_given_rotations(
    graph: PoseGraph, theta: FloatArray, anchor_xy: FloatArray
) -> FloatArray:
    """Positions (n, 2) minimising the edges' translation cost with the headings held fixed.

    Per edge the world-frame target of t_j - t_i is R_i t_ij + R_i R_ij s, where
    s = -W^-1 c e_r is the translation shift the correlation c = I[:2, 2] implies for the fixed
    rotation residual e_r, weighted by the translation block W = I[:2, :2] rotated by R_i R_ij
    (the frame of GTSAM's between error). The anchor's position is held at `anchor_xy`.
    """
    n, i, j = graph.n_poses, graph.i, graph.j
    z, info = graph.measurement, graph.information
    w_local = info[:, :2, :2]
    e_r = se2.wrap_angle(theta[j] - theta[i] - z[:, 2])
    shift = -np.linalg.solve(w_local, info[:, :2, 2:3])[:, :, 0] * e_r[:, None]
    rot_i, rot_e = _rotations(theta[i]), _rotations(theta[i] + z[:, 2])
    target = np.einsum("mab,mb->ma", rot_i, z[:, :2]) + np.einsum("mab,mb->ma", rot_e, shift)
    weight = np.einsum("mab,mbc,mdc->mad", rot_e, w_local, rot_e)
    rhs_e = np.einsum("mab,mb->ma", weight, target)
    rows, cols, vals = _block_entries(i, j, weight)
    hessian = scipy.sparse.coo_matrix((vals, (rows, cols)), shape=(2 * n, 2 * n)).tocsc()
    rhs = np.zeros(2 * n)
    np.add.at(rhs, 2 * j[:, None] + np.arange(2), rhs_e)
    np.add.at(rhs, 2 * i[:, None] + np.arange(2), -rhs_e)
    fixed = 2 * graph.anchor + np.arange(2)
    free = np.setdiff1d(np.arange(2 * n), fixed)
    xy = np.zeros(2 * n)
    xy[fixed] = anchor_xy
    if len(free):
        reduced = rhs[free] - hessian[free][:, fixed] @ anchor_xy
        xy[free] = scipy.sparse.linalg.spsolve(hessian[free][:, free], reduced)
    return xy.reshape(n, 2)


def _rotations(theta: FloatArray) -> FloatArray:
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def _block_entries(
    i: IntArray, j: IntArray, weight: FloatArray
) -> tuple[IntArray, IntArray, FloatArray]:
    """COO entries of sum_e B_e^T W_e B_e, B_e = [-I, I] on the (i, j) position blocks."""
    two = np.arange(2)
    pairs = ((i, i, 1.0), (j, j, 1.0), (i, j, -1.0), (j, i, -1.0))
    rows = [np.broadcast_to(2 * a[:, None, None] + two[:, None], weight.shape) for a, _, _ in pairs]
    cols = [np.broadcast_to(2 * b[:, None, None] + two[None, :], weight.shape) for _, b, _ in pairs]
    vals = [sign * weight for _, _, sign in pairs]
    return (np.concatenate([r.ravel() for r in rows]), np.concatenate([c.ravel() for c in cols]),
            np.concatenate([v.ravel() for v in vals]))


def shonan_poses(graph: PoseGraph, config: ShonanConfig) -> tuple[FloatArray, dict[str, Any]]:
    """Shonan's rotations and the positions given them (n, 3), and diagnostics."""
    require_connected(graph, "shonan")
    if graph.n_poses > config.max_poses:
        raise SolverInputError(
            f"shonan: the graph has {graph.n_poses} poses, above max_poses={config.max_poses} "
            f"(Shonan's time grows quickly with size); raise it with --set max_poses=N"
        )
    anchor = anchor_pose(graph)
    if graph.n_edges == 0:
        return anchor[None, :], {"certified": True, "min_eigenvalue": 0.0, "build_s": 0.0,
                                 "shonan_s": 0.0, "rotations_s": 0.0, "positions_s": 0.0}
    t0 = time.perf_counter()
    factors = shonan_factors(graph, config)
    t1 = time.perf_counter()
    try:
        values, diag = staircase(factors, config)
        theta = rotations_from_values(values, graph.n_poses)
    except RuntimeError as err:
        raise SolverError(f"shonan failed: {' '.join(str(err).split())}") from err
    theta = se2.wrap_angle(theta + (anchor[2] - theta[graph.anchor]))
    t2 = time.perf_counter()
    xy = positions_given_rotations(graph, theta, anchor[:2])
    t3 = time.perf_counter()
    if not np.all(np.isfinite(xy)):
        raise SolverError("shonan: the position solve gave non-finite positions")
    diag.update(build_s=t1 - t0, rotations_s=t2 - t1, positions_s=t3 - t2, shonan_s=t3 - t1)
    if graph.gps is not None and len(graph.gps):
        diag["gps_ignored"] = len(graph.gps)
    return np.column_stack([xy, theta]), diag


def solve_shonan(
    graph: PoseGraph,
    config: ShonanConfig | None = None,
    initial: FloatArray | Estimate | None = None,
    *,
    method: str = "shonan",
) -> Estimate:
    """Shonan as a back-end: a direct method; `diagnostics["certified"]`, `["min_eigenvalue"]`
and `["certificate_error"]` report the certificate."""
    if initial is not None:
        raise InputError(f"{method}: a direct method takes no initial estimate")
    config = config or ShonanConfig()
    poses, diag = shonan_poses(graph, config)
    est = direct_estimate(graph, poses, diag, method, config, "shonan", _message(diag))
    est.phases.update(rotations=diag["rotations_s"], positions=diag["positions_s"])
    return est


def _message(diag: dict[str, Any]) -> str:
    if diag["certified"]:
        return f"Shonan certified, minimum eigenvalue {diag['min_eigenvalue']:.3g}"
    return (f"Shonan not certified ({diag['certificate_error']}): rotations of an uncertified "
            "SO(p_min) solve")
