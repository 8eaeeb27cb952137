"""LAGO (`baselines.lago`): exactness, the broken-odometry fallback, the diagonal-noise warning."""

from __future__ import annotations

import warnings

import gtsam
import numpy as np
import pytest

from baselines.gtsam_graph import AnchorPrior, build_factor_graph, diagonal_models
from baselines.lago import (
    LagoConfig,
    LagoNoiseWarning,
    lago_poses,
    missing_odometry,
    solve_lago,
)
from linslam.cost import graph_cost
from linslam.errors import SolverError
from linslam.spanning import spanning_tree_guess
from tests.baselines.test_gtsam_graph import (
    chain_with_loops,
    loop_pairs,
    make_graph,
    pose_diff,
    random_information,
    random_truth,
    relative_to_first,
)


def broken_chain_graph(seed: int = 5, n: int = 14):
    """Odometry with (4, 5) and (9, 10) missing; loop closures keep the graph connected."""
    truth = random_truth(n, seed)
    odo = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)
    odo = odo[~np.isin(odo[:, 0], [4, 9])]
    bridges = np.array([[3, 6], [2, 5], [8, 11], [7, 10]])
    pairs = np.concatenate([odo, bridges, loop_pairs(n, 4, seed)])
    info = random_information(len(pairs), seed, correlated=False)
    return make_graph(truth, pairs, information=info), truth


def test_noise_free_graph_is_recovered_exactly():
    truth = random_truth(25, seed=1)  # headings wind through +-pi: LAGO's 2k*pi regularisation
    graph = make_graph(truth, chain_with_loops(25, 15, seed=1), seed=1)
    with pytest.warns(LagoNoiseWarning):
        est = solve_lago(graph)
    assert est.diagnostics["lago_tree"] == "odometry"
    assert pose_diff(relative_to_first(est.poses), relative_to_first(truth)) < 1e-6
    assert est.poses[0] == pytest.approx(np.zeros(3), abs=1e-9)
    assert graph_cost(graph, est.poses) < 1e-8 and est.status == "ok" and est.iterations == 0
    assert est.cost is None  # a direct method evaluates no objective: the harness scores it


def test_a_tree_is_solved_exactly_even_with_noise():
    # without loops every measurement can be met: LAGO equals the composed odometry
    truth = random_truth(12, seed=2)
    pairs = chain_with_loops(12, 0, seed=2)
    noise = np.random.default_rng(2).normal(0, 0.1, (len(pairs), 3))
    graph = make_graph(truth, pairs, information=random_information(11, 2, False), noise=noise)
    est = solve_lago(graph)
    assert pose_diff(est.poses, spanning_tree_guess(graph)) < 1e-6


def test_gtsam_odometric_path_fails_on_a_broken_chain():
    # the reproduction: GTSAM's default LAGO throws map::at when some (k, k+1) is missing
    graph, _ = broken_chain_graph()
    sig = np.sqrt(1.0 / np.diagonal(graph.information, axis1=1, axis2=2))
    fg, _ = build_factor_graph(graph, diagonal_models(sig), AnchorPrior(0, np.zeros(3), 1e-6))
    with pytest.raises(IndexError, match="map::at"):
        gtsam.lago.initialize(fg, True)


def test_broken_chain_falls_back_to_the_minimum_spanning_tree():
    graph, truth = broken_chain_graph()
    assert missing_odometry(graph).tolist() == [4, 9]
    est = solve_lago(graph)
    assert est.diagnostics["lago_tree"] == "mst"
    assert "2 missing" in est.diagnostics["lago_fallback"] and "spanning tree" in est.message
    assert pose_diff(relative_to_first(est.poses), relative_to_first(truth)) < 1e-6


def test_forcing_the_odometric_path_on_a_broken_chain_is_a_clear_error():
    graph, _ = broken_chain_graph()
    with pytest.raises(SolverError, match=r"edge \(4, 5\) is missing"):
        solve_lago(graph, LagoConfig(spanning_tree="odometry"))


def test_anchor_other_than_pose_zero_uses_the_spanning_tree():
    truth = random_truth(15, seed=3)
    pairs = chain_with_loops(15, 6, seed=3)
    info = random_information(len(pairs), 3, correlated=False)
    graph = make_graph(truth, pairs, information=info, fixed=np.array([6]))
    est = solve_lago(graph)
    assert est.diagnostics["lago_tree"] == "mst"
    assert est.poses[6] == pytest.approx(np.zeros(3), abs=1e-9)
    assert pose_diff(relative_to_first(est.poses), relative_to_first(truth)) < 1e-6
    with pytest.raises(SolverError, match="anchor is pose 6"):
        solve_lago(graph, LagoConfig(spanning_tree="odometry"))


def test_both_trees_agree_on_a_complete_chain():
    truth = random_truth(20, seed=4)
    pairs = chain_with_loops(20, 8, seed=4)
    noise = np.random.default_rng(4).normal(0, 0.02, (len(pairs), 3))
    graph = make_graph(
        truth, pairs, information=random_information(len(pairs), 4, False), noise=noise
    )
    a, _ = lago_poses(graph, LagoConfig(spanning_tree="odometry"))
    b, _ = lago_poses(graph, LagoConfig(spanning_tree="mst"))
    assert pose_diff(a, b) < 1e-9


def test_correlated_information_warns_once_per_solve():
    truth = random_truth(10, seed=6)
    graph = make_graph(truth, chain_with_loops(10, 5, seed=6), seed=6)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est = solve_lago(graph)
    lago_warnings = [w for w in caught if issubclass(w.category, LagoNoiseWarning)]
    assert len(lago_warnings) == 1  # one per solve, not one per edge
    assert "diagonal of each covariance" in str(lago_warnings[0].message)
    assert est.diagnostics["diagonalised_edges"] == graph.n_edges
    assert 0 < est.diagnostics["max_dropped_correlation"] < 1


def test_diagonal_information_does_not_warn():
    truth = random_truth(10, seed=7)
    pairs = chain_with_loops(10, 5, seed=7)
    graph = make_graph(truth, pairs, information=random_information(len(pairs), 7, False))
    with warnings.catch_warnings():
        warnings.simplefilter("error", LagoNoiseWarning)
        est = solve_lago(graph)
    assert est.diagnostics["diagonalised_edges"] == 0


def test_disconnected_graph_is_refused():
    truth = random_truth(6, seed=2)
    graph = make_graph(truth, np.array([[0, 1], [1, 2], [3, 4], [4, 5]]))
    with pytest.raises(SolverError, match="disconnected"):
        solve_lago(graph)


@pytest.mark.parametrize("diagonal", ["marginal", "conditional"])
def test_each_diagonalisation_recovers_noise_free_data_exactly(diagonal):
    truth = random_truth(20, seed=4)
    graph = make_graph(truth, chain_with_loops(20, 10, seed=4), seed=4)  # correlated information
    with pytest.warns(LagoNoiseWarning, match="covariance" if diagonal == "marginal" else
                      "information matrix"):
        est = solve_lago(graph, LagoConfig(diagonal=diagonal))
    assert pose_diff(relative_to_first(est.poses), relative_to_first(truth)) < 1e-6
    assert est.diagnostics["lago_diagonal"] == diagonal
    assert est.config["diagonal"] == diagonal


def test_diagonalisations_agree_without_correlations_and_differ_with_them():
    truth = random_truth(16, seed=6)
    pairs = chain_with_loops(16, 8, seed=6)
    noise = np.random.default_rng(6).normal(0, 0.05, (len(pairs), 3))
    plain = make_graph(truth, pairs, random_information(len(pairs), 6, correlated=False), noise)
    a = solve_lago(plain, LagoConfig(diagonal="marginal")).poses
    b = solve_lago(plain, LagoConfig(diagonal="conditional")).poses
    np.testing.assert_allclose(a, b, atol=1e-12)
    correlated = make_graph(truth, pairs, random_information(len(pairs), 6), noise)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LagoNoiseWarning)
        c = solve_lago(correlated, LagoConfig(diagonal="marginal")).poses
        d = solve_lago(correlated, LagoConfig(diagonal="conditional")).poses
        # a global scale of the information changes neither (weights are relative; only the
        # anchor prior's fixed sigma is not scaled, so scale down, keeping it the tighter)
        scaled = correlated.replace(information=correlated.information * 1e-2)
        d_scaled = solve_lago(scaled, LagoConfig(diagonal="conditional")).poses
    assert pose_diff(c, d) > 1e-6
    assert pose_diff(relative_to_first(d_scaled), relative_to_first(d)) < 1e-5


def test_default_diagonalisation_is_marginal():
    assert LagoConfig().diagonal == "marginal"
    graph = noisy_graph_for_lago()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LagoNoiseWarning)
        np.testing.assert_array_equal(
            solve_lago(graph).poses, solve_lago(graph, LagoConfig(diagonal="marginal")).poses
        )


def noisy_graph_for_lago():
    from tests.baselines.test_gtsam_graph import noisy_graph

    return noisy_graph(n=14, n_loops=6, seed=8)
