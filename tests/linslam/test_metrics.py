"""Alignment and ATE: invariance under the motions they factor out."""

from __future__ import annotations

import numpy as np

from linslam.metrics import align, relative_pose_error, trajectory_error


def test_ate_zero_under_rigid_motion_and_scale():
    rng = np.random.default_rng(1)
    ref = np.column_stack([rng.normal(size=(50, 2)) * 10, rng.uniform(-3, 3, 50)])
    z = ref[:, 0] + 1j * ref[:, 1]
    w = 2.5 * np.exp(0.7j) * z + (3 - 4j)
    moved = np.column_stack([w.real, w.imag, ref[:, 2] + 0.7])
    assert trajectory_error(moved, ref, with_scale=True).ate_rmse < 1e-9
    al = align(moved, ref, with_scale=True)
    assert np.isclose(al.scale, 1 / 2.5)
    rigid = np.column_stack([(w / 2.5).real, (w / 2.5).imag, ref[:, 2] + 0.7])
    err = trajectory_error(rigid, ref)
    assert err.ate_rmse < 1e-9 and err.rot_rmse < 1e-9


def test_ate_of_known_offset():
    ref = np.column_stack([np.arange(8.0), np.zeros(8), np.zeros(8)])
    est = ref.copy()
    # offsets symmetric about the centre with zero mean: no rigid motion reduces them
    est[:, 1] += [1, -1, -1, 1, 1, -1, -1, 1]
    assert np.isclose(trajectory_error(est, ref).ate_rmse, 1.0)
    assert relative_pose_error(ref, ref)[0] == 0.0
