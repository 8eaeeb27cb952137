"""Trajectory metrics as pure functions over (n, 3) pose arrays.

Alignment is the closed-form least-squares fit of positions (Umeyama in complex form): SE(2)
(rotation + translation) or Sim(2) (with scale). ATE is the RMSE of the aligned positions; the
rotation error is the RMSE of the wrapped heading differences after the same alignment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from linslam import se2
from linslam.types import FloatArray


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
    """(translation RMSE, rotation RMSE) of relative motions over `delta` steps."""
    e = se2.between(poses_est[:-delta], poses_est[delta:])
    r = se2.between(poses_ref[:-delta], poses_ref[delta:])
    d = se2.between(r, e)
    trans = float(np.sqrt(np.mean(d[:, 0] ** 2 + d[:, 1] ** 2)))
    return trans, float(np.sqrt(np.mean(d[:, 2] ** 2)))
