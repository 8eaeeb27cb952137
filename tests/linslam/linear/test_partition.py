"""Local anchors (`linslam.linear.partition`): the cells, the anchored solves against dense
references, exact recovery where Procedure 9's basin is wrong, and invariance."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components, dijkstra

from datasets.manhattan import ManhattanConfig, generate_manhattan
from datasets.noise import NoiseModel
from linslam import se2
from linslam.cost import graph_cost
from linslam.linear.backend import finish_linear, solve_linear, solve_virtual
from linslam.linear.config import best_preset
from linslam.linear.equations import node_positions
from linslam.linear.headings import heading_solve, heading_weights, rotation_cost
from linslam.linear.partition import (
    anchored_synchronisation,
    hop_cells,
    hops_from,
    local_anchor_basin,
    local_anchor_headings,
)
from linslam.linear.rotations import rotations_svd
from tests.linslam.linear.builders import adjacency, graph_from_truth, random_walk


def manhattan(n: int, sigma_r: float, seed: int = 0):
    config = ManhattanConfig(n_poses=n, noise=NoiseModel.from_sigmas(0.0224, 0.0224, sigma_r))
    return generate_manhattan(config, seed=seed)


def exact(graph):
    """The graph with every measurement replaced by the truth's."""
    return graph.replace(measurement=se2.between(graph.truth[graph.i], graph.truth[graph.j]))


def procedure9_rotations(graph):
    config = best_preset()
    v = solve_virtual(graph, config).solution.virtual1
    return rotations_svd(graph, node_positions(v), v[0::2], v[1::2], config.axis_length)


def same_up_to_rotation(a, b):
    return np.abs(se2.wrap_angle(a - b - (a[0] - b[0]))).max()


@pytest.mark.parametrize("radius", [3, 10, 40])
def test_hop_cells_are_connected_and_within_the_radius(radius):
    g = manhattan(1500, 0.02)
    cells = hop_cells(g, g.anchor, radius)
    assert cells.first == g.anchor and g.anchor in cells.seeds
    assert np.array_equal(cells.cell[cells.seeds], np.arange(cells.n_cells))
    inside = cells.cell[g.i] == cells.cell[g.j]
    A = adjacency(g.i[inside], g.j[inside], g.n_poses)
    n_parts, label = connected_components(A, directed=False)
    assert n_parts == cells.n_cells  # every cell one component of its own edges
    hops = dijkstra(A, indices=cells.seeds, unweighted=True, min_only=True)
    assert hops.max() <= radius and np.array_equal(hops, cells.hops)


def test_hops_from_agrees_with_a_breadth_first_search():
    g = manhattan(1500, 0.02)
    A = adjacency(g.i, g.j, g.n_poses)
    for root in (0, 700, 1499):
        np.testing.assert_array_equal(hops_from(A, root),
                                      dijkstra(A, indices=root, unweighted=True))


@pytest.mark.parametrize("solver, ordered", [("scipy", False), ("auto", False), ("auto", True)])
def test_anchored_synchronisation_agrees_with_a_dense_least_squares(solver, ordered):
    rng = np.random.default_rng(3)
    n, m = 30, 80
    i, j = rng.integers(0, n, m), rng.integers(0, n, m)
    keep = i != j
    i, j = i[keep], j[keep]
    angle, w = rng.uniform(-np.pi, np.pi, len(i)), rng.uniform(0.5, 2.0, len(i))
    i, j = np.r_[np.arange(n - 1), i], np.r_[np.arange(1, n), j]  # connected
    angle, w = np.r_[rng.uniform(-np.pi, np.pi, n - 1), angle], np.r_[np.ones(n - 1), w]
    fixed = np.array([0, 17])
    order = rng.permutation(n) if ordered else None  # an elimination order given, kept as is
    z = anchored_synchronisation(i, j, angle, w, n, fixed, solver, order=order)
    # dense: rows sqrt(w) (z_j - r z_i), the fixed columns (z = 1) moved to the right
    J = np.zeros((len(i), n), dtype=complex)
    J[np.arange(len(i)), j] += np.sqrt(w)
    J[np.arange(len(i)), i] -= np.sqrt(w) * np.exp(1j * angle)
    free = np.setdiff1d(np.arange(n), fixed)
    ref = np.linalg.lstsq(J[:, free], -J[:, fixed].sum(axis=1), rcond=None)[0]
    np.testing.assert_allclose(z[free], ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(z[fixed], 1.0)


def test_the_heading_solve_of_several_candidates_agrees_with_a_dense_reference():
    rng = np.random.default_rng(5)
    truth = random_walk(40, rng)
    i = np.r_[np.arange(39), rng.integers(0, 40, 30)]
    j = np.r_[np.arange(1, 40), rng.integers(0, 40, 30)]
    keep = i != j
    g = graph_from_truth(truth, i[keep], j[keep], noise_rng=rng)
    candidates = np.stack([truth[:, 2], rng.uniform(-np.pi, np.pi, 40)], axis=1)
    solved = heading_solve(g, candidates, 0, solver="scipy")
    w = heading_weights(g.information)
    for c in range(2):
        theta = candidates[:, c]
        # the multiples of 2 pi fixed at the candidate, then a dense weighted least squares
        target = theta[g.j] - theta[g.i] - se2.wrap_angle(
            theta[g.j] - theta[g.i] - g.measurement[:, 2])
        D = np.zeros((g.n_edges, 40))
        D[np.arange(g.n_edges), g.j], D[np.arange(g.n_edges), g.i] = 1.0, -1.0
        s = np.sqrt(w)[:, None]
        x = np.linalg.lstsq((s * D)[:, 1:], s[:, 0] * (target - D[:, 0] * theta[0]),
                            rcond=None)[0]
        np.testing.assert_allclose(solved[1:, c], x, rtol=1e-9, atol=1e-9)
        assert solved[0, c] == theta[0]
        np.testing.assert_allclose(heading_solve(g, theta, 0, solver="scipy"), solved[:, c])
    assert rotation_cost(g, solved).shape == (2,)


@pytest.mark.parametrize("radius", [2, 8, 30])
def test_local_anchors_recover_exact_headings_on_a_noise_free_graph(radius):
    g = exact(manhattan(1500, 0.02))
    cells = hop_cells(g, g.anchor, radius)
    assert cells.n_cells > 1
    theta = local_anchor_headings(g, cells)
    assert same_up_to_rotation(theta, g.truth[:, 2]) < 1e-9


def test_local_anchors_find_the_true_basin_where_procedure_9_does_not():
    g = manhattan(5000, 0.2)
    truth_basin = heading_solve(g, g.truth[:, 2], g.anchor)
    theta = procedure9_rotations(g)
    # the constructed case: Procedure 9's rotations give a wrong multiple of 2 pi somewhere
    assert rotation_cost(g, heading_solve(g, theta, g.anchor)) > rotation_cost(g, truth_basin)
    basin = local_anchor_basin(g, theta, g.anchor, 50)
    assert basin is not None and basin.local_kept
    assert basin.theta[g.anchor] == theta[g.anchor]  # in the given estimate's frame
    assert same_up_to_rotation(basin.theta, truth_basin) < 1e-9
    assert basin.costs[1] == pytest.approx(float(rotation_cost(g, truth_basin)), rel=1e-12)


def test_no_cells_within_the_radius_leaves_the_headings_alone():
    g = manhattan(1500, 0.02)
    far = int(dijkstra(adjacency(g.i, g.j, g.n_poses), indices=g.anchor, unweighted=True).max())
    assert local_anchor_basin(g, g.truth[:, 2], g.anchor, far) is None
    config = dataclasses.replace(best_preset(), local_anchor_hops=far)
    est = solve_linear(g, config)
    assert not any(k.startswith("local_anchor") for k in est.diagnostics)
    off = solve_linear(g, dataclasses.replace(best_preset(), local_anchor_hops=None))
    np.testing.assert_array_equal(est.poses, off.poses)


def test_linear_best_with_local_anchors_is_invariant_under_a_global_rotation():
    g = manhattan(5000, 0.2)
    config = dataclasses.replace(best_preset(), local_anchor_hops=50)
    turn = np.array([3.0, -2.0, 1.1])
    rotated = g.replace(initial=se2.compose(np.broadcast_to(turn, g.truth.shape), g.truth))
    plain = g.replace(initial=g.truth.copy())
    a, b = solve_linear(plain, config), solve_linear(rotated, config)
    assert a.diagnostics["local_anchor_kept"] and b.diagnostics["local_anchor_kept"]
    np.testing.assert_allclose(b.poses, se2.compose(np.broadcast_to(turn, a.poses.shape),
                                                    a.poses), atol=1e-7)


def test_local_anchor_hops_is_validated():
    with pytest.raises(ValueError, match="local_anchor_hops"):
        dataclasses.replace(best_preset(), local_anchor_hops=0)


def test_solve_linear_beyond_the_radius_skips_the_virtual_solve_and_agrees_with_it():
    """Where the local anchors' basin is kept, the path without the global virtual-point solve
    gives the poses of the path that also solves it and compares the two starts."""
    g = manhattan(5000, 0.2)
    g = g.replace(initial=g.truth.copy())
    config = dataclasses.replace(best_preset(), local_anchor_hops=50)
    est = solve_linear(g, config)
    assert est.diagnostics["virtual_solve"] is False and est.diagnostics["local_anchor_kept"]
    assert "factorize" not in est.phases
    both = finish_linear(g, config, solve_virtual(g, config))
    assert both.diagnostics["local_anchor_kept"]
    # the same heading minimiser, reached in two frames (the compared path turns the local
    # headings to Procedure 9's at the anchor): the same objective where the Gauss-Newton step
    # starts, and after it (whose ill-conditioned system on this noisy graph amplifies the
    # frames' rounding in the poses, not in the objective)
    start, after = est.diagnostics["gn_cost_before"], both.diagnostics["gn_cost_before"]
    assert start == pytest.approx(after, rel=1e-12)
    assert graph_cost(g, est.poses) == pytest.approx(graph_cost(g, both.poses), rel=1e-9)


def test_solve_linear_from_local_anchors_recovers_exact_measurements():
    g = exact(manhattan(3000, 0.02))
    g = g.replace(initial=g.truth.copy())
    est = solve_linear(g, dataclasses.replace(best_preset(), local_anchor_hops=20))
    assert est.diagnostics["virtual_solve"] is False and est.diagnostics["local_anchor_cells"] > 1
    np.testing.assert_allclose(est.poses[:, :2], g.truth[:, :2], atol=1e-7)
    assert np.abs(se2.wrap_angle(est.poses[:, 2] - g.truth[:, 2])).max() < 1e-9


def test_the_partition_reads_the_orderings_cached_node_adjacency():
    from linslam.linear import structure

    g = manhattan(1500, 0.02)
    structure.clear_caches()
    cells = hop_cells(g, g.anchor, 10)
    assert cells.n_cells > 1
    A = structure.node_adjacency(g.i, g.j, g.n_poses)
    assert structure.node_adjacency(g.i, g.j, g.n_poses) is A  # one per structure
    # the diagonal's self-loops change no hop: the hops are those of the plain adjacency
    expected = dijkstra(adjacency(g.i, g.j, g.n_poses), indices=cells.seeds, unweighted=True,
                        min_only=True)
    np.testing.assert_array_equal(cells.hops, expected)
    structure.clear_caches()
