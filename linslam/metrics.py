"""Trajectory metrics as pure functions over (n, 3) pose arrays.

Alignment is the closed-form least-squares fit of positions (Umeyama in complex form): SE(2)
(rotation + translation) or Sim(2) (with scale). ATE is the RMSE of the aligned positions; the
rotation error is the RMSE of the wrapped heading differences after the same alignment.

`accuracy_against_optimum` and `accuracy_against_truth` give the figures the harness reports:
on real graphs f/f* against the best-known optimum (`linslam.optimum`) is the headline and ATE
is marked unreliable when that optimum is flat; on generated graphs ATE against the truth is
the headline with f/f_truth beside it. RPE is over 1 and 10 steps of the pose index.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from linslam import se2
from linslam.cost import graph_cost
from linslam.errors import InputError
from linslam.graph import PoseGraph
from linslam.types import FloatArray


class Optimum(Protocol):
    """What `accuracy_against_optimum` reads of a best-known optimum
    (`linslam.optimum.BestKnownOptimum`, which imports this module)."""

    @property
    def poses(self) -> FloatArray: ...
    @property
    def f_star(self) -> float: ...
    @property
    def start(self) -> str: ...
    @property
    def flat(self) -> bool: ...
    @property
    def extent(self) -> float: ...


@dataclass(frozen=True)
class Alignment:
    """A planar similarity p -> scale * e^{i angle} p + t."""

    angle: float
    """Rotation, radians."""
    translation: complex
    """Translation as a complex number."""
    scale: float = 1.0
    """Scale factor (1 for an SE(2) alignment)."""

    def apply(self, poses: FloatArray) -> FloatArray:
        """Apply to poses (positions and headings)."""
        z = se2.position_complex(poses)
        w = self.scale * np.exp(1j * self.angle) * z + self.translation
        return np.stack([w.real, w.imag, se2.wrap_angle(poses[:, 2] + self.angle)], axis=-1)


def align(poses_est: FloatArray, poses_ref: FloatArray, with_scale: bool = False) -> Alignment:
    """The similarity (or rigid motion) that best maps est's positions onto ref's."""
    a = se2.position_complex(poses_est)
    b = se2.position_complex(poses_ref)
    ma, mb = a.mean(), b.mean()
    da, db = a - ma, b - mb
    cross = np.vdot(da, db)  # sum conj(a) b
    angle = float(np.angle(cross)) if abs(cross) > 0 else 0.0
    scale = 1.0
    if with_scale:
        var = float(np.vdot(da, da).real)
        scale = abs(cross) / var if var > 0 else 1.0
    t = mb - scale * np.exp(1j * angle) * ma
    return Alignment(angle, complex(t), scale)


@dataclass(frozen=True)
class TrajectoryError:
    """Errors of an estimate against a reference after alignment."""

    ate_rmse: float
    """RMSE of aligned positions, metres."""
    ate_max: float
    """Largest aligned position error, metres."""
    rot_rmse: float
    """RMSE of aligned heading errors, radians."""
    scale: float
    """Scale of the alignment (1 for SE(2)); for Sim(2) the scale error is |scale - 1|."""


def trajectory_error(
    poses_est: FloatArray, poses_ref: FloatArray, with_scale: bool = False
) -> TrajectoryError:
    """ATE and rotation error after an SE(2) (or Sim(2)) alignment of est onto ref."""
    al = align(poses_est, poses_ref, with_scale)
    aligned = al.apply(poses_est)
    d = np.hypot(aligned[:, 0] - poses_ref[:, 0], aligned[:, 1] - poses_ref[:, 1])
    dr = se2.wrap_angle(aligned[:, 2] - poses_ref[:, 2])
    return TrajectoryError(
        ate_rmse=float(np.sqrt(np.mean(d * d))),
        ate_max=float(d.max()),
        rot_rmse=float(np.sqrt(np.mean(dr * dr))),
        scale=al.scale,
    )


def relative_pose_error(
    poses_est: FloatArray, poses_ref: FloatArray, delta: int = 1
) -> tuple[float, float]:
    """(translation RMSE, rotation RMSE) of relative motions over `delta` steps (NaN for
    fewer than delta + 1 poses)."""
    if delta < 1:
        raise ValueError(f"delta must be >= 1, got {delta}")
    if len(poses_est) <= delta:
        return math.nan, math.nan
    e = se2.between(poses_est[:-delta], poses_est[delta:])
    r = se2.between(poses_ref[:-delta], poses_ref[delta:])
    d = se2.between(r, e)
    trans = float(np.sqrt(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2)))
    return trans, float(np.sqrt(np.mean(d[:, 2] ** 2)))


def map_extent(poses: FloatArray) -> float:
    """Diagonal of the positions' bounding box in their principal axes, metres.

    The principal axes make it independent of how the map is turned.
    """
    xy = np.asarray(poses, dtype=np.float64)[:, :2]
    centred = xy - xy.mean(axis=0)
    if len(xy) < 2:
        return 0.0
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    span = np.ptp(centred @ vt.T, axis=0)
    return float(np.hypot(*span)) if span.size == 2 else float(span.max(initial=0.0))


def _ratio(num: float, den: float) -> float:
    return num / den if den > 0 and math.isfinite(den) else math.nan


def _check_shape(poses_est: FloatArray, graph: PoseGraph) -> FloatArray:
    poses = np.asarray(poses_est, dtype=np.float64)
    if poses.shape != (graph.n_poses, 3):
        raise InputError(
            f"estimate has shape {poses.shape}, the graph {graph.name or ''} has "
            f"{graph.n_poses} poses"
        )
    return poses


def trajectory_metrics(poses_est: FloatArray, poses_ref: FloatArray) -> dict[str, float]:
    """ATE (RMSE and max, m) and rotation RMSE (rad) after SE(2) alignment, and RPE over 1 and
    10 steps (translation m, rotation rad) of `poses_est` against `poses_ref`."""
    err = trajectory_error(poses_est, poses_ref)
    rpe_1, rpe_1_rot = relative_pose_error(poses_est, poses_ref, 1)
    rpe_10, rpe_10_rot = relative_pose_error(poses_est, poses_ref, 10)
    return {
        "ate_rmse": err.ate_rmse,
        "ate_max": err.ate_max,
        "rot_rmse": err.rot_rmse,
        "rpe_1": rpe_1,
        "rpe_1_rot": rpe_1_rot,
        "rpe_10": rpe_10,
        "rpe_10_rot": rpe_10_rot,
    }


def accuracy_against_optimum(
    poses_est: FloatArray, graph: PoseGraph, optimum: Optimum
) -> dict[str, Any]:
    """f, f* and f/f*, and ATE / rotation RMSE (SE(2)-aligned) and RPE (1 and 10 steps; m, rad)
    against the best-known optimum; `flat_optimum` says the ATE is unreliable there."""
    poses = _check_shape(poses_est, graph)
    f = graph_cost(graph, poses)
    return {
        "f": f,
        "f_star": optimum.f_star,
        "f_ratio": _ratio(f, optimum.f_star),
        "optimum_start": optimum.start,
        **trajectory_metrics(poses, optimum.poses),
        "flat_optimum": optimum.flat,
        "extent": optimum.extent,
    }


def accuracy_against_truth(poses_est: FloatArray, graph: PoseGraph) -> dict[str, Any]:
    """ATE / rotation RMSE (SE(2)-aligned), RPE (1 and 10 steps), Sim(2) ATE and scale error
    against `graph.truth`, with f, f_truth = the cost of the truth and f / f_truth."""
    if graph.truth is None:
        raise InputError(f"graph {graph.name or ''} has no truth to measure against")
    poses = _check_shape(poses_est, graph)
    f = graph_cost(graph, poses)
    f_truth = graph_cost(graph, graph.truth)
    sim = trajectory_error(poses, graph.truth, with_scale=True)
    return {
        **trajectory_metrics(poses, graph.truth),
        "ate_rmse_sim2": sim.ate_rmse,
        "scale_error": abs(sim.scale - 1.0),
        "f": f,
        "f_truth": f_truth,
        "f_ratio_truth": _ratio(f, f_truth),
    }
