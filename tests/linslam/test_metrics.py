"""Alignment, ATE, RPE and the accuracy records: invariance under the motions they factor
out, hand-computed errors of known perturbations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from datasets.generate import generate
from linslam import se2
from linslam.cost import graph_cost
from linslam.errors import InputError
from linslam.metrics import (
    accuracy_against_optimum,
    accuracy_against_truth,
    align,
    map_extent,
    relative_pose_error,
    trajectory_error,
)
from linslam.optimum import BestKnownOptimum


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


# ----- accuracy against the best-known optimum and against the truth ------------------------

OPTIMUM_KEYS = {"f", "f_star", "f_ratio", "optimum_start", "ate_rmse", "rot_rmse", "rpe_1",
                "rpe_10", "flat_optimum"}


@pytest.fixture(scope="module")
def graph():
    return generate("manhattan", n=60, seed=3)


def _optimum(graph, poses, flat=False):
    return BestKnownOptimum(
        poses=poses, f_star=graph_cost(graph, poses), start="spanning-tree",
        start_costs={"spanning-tree": graph_cost(graph, poses)},
        start_ate={"spanning-tree": 0.0}, flat=flat, extent=map_extent(poses),
        graph_hash="x", gtsam_version="x",
    )


def test_rpe_of_a_known_perturbation():
    ref = np.column_stack([np.arange(11.0), np.zeros(11), np.zeros(11)])
    est = ref.copy()
    est[5, 1] += 0.1  # two of ten one-step motions are off by 0.1 m sideways
    trans, rot = relative_pose_error(est, ref, 1)
    assert trans == pytest.approx(math.sqrt(2 * 0.1**2 / 10)) and rot == 0.0
    assert relative_pose_error(est, ref, 10) == (0.0, 0.0)  # 0 -> 10 is untouched
    est[5, 2] += 0.05  # turning pose 5 turns the motions 4->5 and 5->6 by -+0.05 rad
    assert relative_pose_error(est, ref, 1)[1] == pytest.approx(math.sqrt(2 * 0.05**2 / 10))
    assert all(math.isnan(v) for v in relative_pose_error(est, ref, 11))


def test_accuracy_against_optimum_invariant_under_global_motion(graph):
    opt = _optimum(graph, graph.truth)
    moved = se2.compose([3.0, -2.0, 1.1], graph.truth)  # a global SE(2) motion
    acc = accuracy_against_optimum(moved, graph, opt)
    assert OPTIMUM_KEYS <= set(acc)
    assert acc["f_ratio"] == pytest.approx(1.0, rel=1e-9)  # the cost is gauge invariant
    for key in ("ate_rmse", "rot_rmse", "rpe_1", "rpe_10"):
        assert acc[key] == pytest.approx(0.0, abs=1e-9), key
    assert acc["optimum_start"] == "spanning-tree" and acc["flat_optimum"] is False
    assert accuracy_against_optimum(moved, graph, _optimum(graph, graph.truth, True))[
        "flat_optimum"] is True


def test_accuracy_against_optimum_of_a_known_offset(graph):
    opt = _optimum(graph, graph.truth)
    est = graph.truth.copy()
    # offsets with zero mean and no rotational part: no rigid motion reduces them
    est[:, 1] += np.where(np.arange(60) % 2 == 0, 0.2, -0.2)
    acc = accuracy_against_optimum(est, graph, opt)
    assert acc["f"] == pytest.approx(graph_cost(graph, est))
    assert acc["f_ratio"] == pytest.approx(graph_cost(graph, est) / opt.f_star)
    assert acc["f_ratio"] > 1.0
    assert acc["ate_rmse"] == pytest.approx(0.2, rel=0.02)
    with pytest.raises(InputError, match="shape"):
        accuracy_against_optimum(est[:10], graph, opt)


def test_accuracy_against_truth(graph):
    acc = accuracy_against_truth(se2.compose([1.0, 1.0, -0.4], graph.truth), graph)
    assert acc["ate_rmse"] == pytest.approx(0.0, abs=1e-9)
    assert acc["scale_error"] == pytest.approx(0.0, abs=1e-9)
    assert acc["f"] == pytest.approx(acc["f_truth"]) and acc["f_ratio_truth"] == pytest.approx(1)
    doubled = graph.truth.copy()
    doubled[:, :2] *= 2.0
    acc = accuracy_against_truth(doubled, graph)
    assert acc["scale_error"] == pytest.approx(0.5)  # Sim(2) maps it back at scale 1/2
    assert acc["ate_rmse_sim2"] == pytest.approx(0.0, abs=1e-9)
    assert acc["ate_rmse"] > 0.1
    with pytest.raises(InputError, match="no truth"):
        accuracy_against_truth(graph.truth, graph.replace(truth=None))


def test_map_extent_is_the_box_diagonal_in_any_orientation():
    corners = np.array([[0, 0, 0], [3, 0, 0], [3, 4, 0], [0, 4, 0], [1.5, 2, 0.0]])
    for angle in (0.0, 0.3, 2.0):
        assert map_extent(se2.compose([5.0, -1.0, angle], corners)) == pytest.approx(5.0)
