"""The numpy objective equals GTSAM's graph.error()."""

from __future__ import annotations

import gtsam
import numpy as np

from linslam import se2
from linslam.cost import edge_costs, edge_residuals, graph_cost
from linslam.graph import PoseGraph


def random_graph(rng, n=12, extra=8):
    truth = np.column_stack([rng.normal(size=(n, 2)) * 5, rng.uniform(-np.pi, np.pi, n)])
    i = np.concatenate([np.arange(n - 1), rng.integers(0, n // 2, extra)])
    j = np.concatenate([np.arange(1, n), rng.integers(n // 2, n, extra)])
    z = se2.compose(se2.between(truth[i], truth[j]), rng.normal(scale=0.2, size=(len(i), 3)))
    A = rng.normal(size=(len(i), 3, 3))
    info = A @ A.transpose(0, 2, 1) + 3 * np.eye(3)
    return PoseGraph(n, i, j, z, info), truth


def test_cost_matches_gtsam():
    rng = np.random.default_rng(3)
    g, truth = random_graph(rng)
    poses = se2.compose(truth, rng.normal(scale=0.3, size=truth.shape))
    fg = gtsam.NonlinearFactorGraph()
    for k in range(g.n_edges):
        fg.add(gtsam.BetweenFactorPose2(int(g.i[k]), int(g.j[k]), gtsam.Pose2(*g.measurement[k]),
                                        gtsam.noiseModel.Gaussian.Information(g.information[k])))
    values = gtsam.Values()
    for k in range(g.n_poses):
        values.insert(k, gtsam.Pose2(*poses[k]))
    assert np.isclose(graph_cost(g, poses), fg.error(values), rtol=1e-12)


def test_residual_zero_at_noise_free_truth():
    rng = np.random.default_rng(4)
    n = 6
    truth = np.column_stack([rng.normal(size=(n, 2)), rng.uniform(-3, 3, n)])
    i, j = np.arange(n - 1), np.arange(1, n)
    g = PoseGraph(n, i, j, se2.between(truth[i], truth[j]), np.tile(np.eye(3), (n - 1, 1, 1)))
    assert np.abs(edge_residuals(g, truth)).max() < 1e-12
    assert graph_cost(g, truth) < 1e-24


def test_edge_costs_are_the_quadratic_form_of_the_composed_residual():
    rng = np.random.default_rng(9)
    g, truth = random_graph(rng, n=40, extra=30)
    poses = se2.compose(truth, rng.normal(scale=0.5, size=truth.shape))
    e = se2.log(se2.between(g.measurement, se2.between(poses[g.i], poses[g.j])))
    ref = 0.5 * np.einsum("mi,mij,mj->m", e, g.information, e)
    np.testing.assert_allclose(edge_costs(g, poses), ref, rtol=1e-12)
    np.testing.assert_allclose(edge_residuals(g, poses), e, atol=1e-12)
