"""Spanning-tree initial guess: exact on noise-free graphs, robust to broken odometry chains."""

from __future__ import annotations

import numpy as np

from linslam import se2
from linslam.graph import EdgeKind, PoseGraph
from linslam.spanning import spanning_tree_edges, spanning_tree_guess


def graph_from_truth(truth, i, j, kind=None):
    z = se2.between(truth[i], truth[j])
    return PoseGraph(len(truth), i, j, z, np.tile(np.eye(3), (len(i), 1, 1)), kind=kind)


def relative_close(P, truth):
    # same up to a rigid motion: compare relative poses to pose 0
    a = se2.between(P[:1], P)
    b = se2.between(truth[:1], truth)
    d = a - b
    d[:, 2] = se2.wrap_angle(d[:, 2])
    return np.abs(d).max()


def test_noise_free_exact_with_broken_chain():
    rng = np.random.default_rng(0)
    n = 200
    truth = np.column_stack([np.cumsum(rng.normal(size=(n, 2)), 0), rng.uniform(-3, 3, n)])
    i = np.arange(n - 1)
    keep = np.ones(n - 1, bool)
    keep[[50, 120, 121]] = False  # the odometry chain breaks three times
    i_loop = np.array([10, 100, 110, 119, 3, 121])
    j_loop = np.array([60, 130, 125, 122, 199, 140])
    g = graph_from_truth(truth, np.r_[i[keep], i_loop], np.r_[i[keep] + 1, j_loop])
    P = spanning_tree_guess(g)
    assert relative_close(P, truth) < 1e-9
    assert np.allclose(P[0], 0)


def test_prefers_odometry_edges():
    n = 5
    truth = np.column_stack([np.arange(n, dtype=float), np.zeros(n), np.zeros(n)])
    i = np.array([0, 1, 2, 3, 0])
    j = np.array([1, 2, 3, 4, 4])
    kind = np.array([EdgeKind.ODOMETRY] * 4 + [EdgeKind.LOOP], dtype=np.int8)
    g = graph_from_truth(truth, i, j, kind)
    parent, edge = spanning_tree_edges(g)
    assert list(parent) == [-1, 0, 1, 2, 3]
    assert 4 not in edge


def test_reversed_edges_and_initial_anchor():
    truth = np.array([[1.0, 2.0, 0.3], [2.0, 2.5, 1.0], [0.0, 4.0, -2.0]])
    g = graph_from_truth(truth, np.array([1, 2]), np.array([0, 1]))
    g = g.replace(initial=truth)
    P = spanning_tree_guess(g)
    assert np.abs(P - truth).max() < 1e-12
