"""Shonan (`baselines.shonan`) and `shonan+lm`: exact recovery, certification, the position
solve against a dense reference, LM's optimum from it, the size limit."""

from __future__ import annotations

import numpy as np
import pytest

from baselines import shonan as shonan_mod
from baselines.gtsam_optim import LMConfig, solve_lm
from baselines.shonan import (
    ShonanConfig,
    positions_given_rotations,
    rotation_sigmas,
    solve_shonan,
)
from linslam import se2
from linslam.cost import graph_cost
from linslam.errors import InputError, SolverInputError
from linslam.io import read_graph
from linslam.methods import get_method
from tests.baselines.test_gtsam_graph import (
    chain_with_loops,
    make_graph,
    noisy_graph,
    pose_diff,
    random_information,
    random_truth,
    relative_to_first,
)

TIGHT = {"relative_error_tol": 1e-12, "absolute_error_tol": 1e-14, "max_iterations": 200}


def test_noise_free_graph_is_recovered_up_to_the_gauge_and_certified():
    truth = random_truth(30, seed=2)
    graph = make_graph(truth, chain_with_loops(30, 15, seed=2), seed=2)
    est = solve_shonan(graph)
    assert pose_diff(relative_to_first(est.poses), relative_to_first(truth)) < 1e-6
    assert est.poses[0] == pytest.approx(np.zeros(3), abs=1e-9)  # anchor at its (origin) pose
    assert est.diagnostics["certified"] is True
    assert est.diagnostics["min_eigenvalue"] > ShonanConfig().optimality_threshold
    assert est.status == "ok" and est.cost is None and "certified" in est.message
    assert set(est.phases) >= {"build", "shonan", "rotations", "positions"}


def test_rotation_sigmas_marginal_and_conditional():
    info = np.array([[[4.0, 0.0, 1.0], [0.0, 4.0, 0.0], [1.0, 0.0, 1.0]]])
    # (I^-1)_thth = 1 / (1 - 1/4) = 4/3 (Schur complement of the x-theta block)
    np.testing.assert_allclose(rotation_sigmas(info, "marginal"), [np.sqrt(4 / 3)], rtol=1e-14)
    np.testing.assert_allclose(rotation_sigmas(info, "conditional"), [1.0], rtol=1e-14)


def dense_positions(graph, theta, anchor_xy):
    """The position solve as a dense loop over edges: the reference for the vectorised one."""
    n = graph.n_poses
    h = np.zeros((2 * n, 2 * n))
    g = np.zeros(2 * n)
    for e in range(graph.n_edges):
        i, j = graph.i[e], graph.j[e]
        z, info = graph.measurement[e], graph.information[e]
        w = info[:2, :2]
        e_r = se2.wrap_angle(theta[j] - theta[i] - z[2])
        shift = -np.linalg.solve(w, info[:2, 2]) * e_r
        ri = se2.to_matrix([0, 0, theta[i]])[:2, :2]
        re = se2.to_matrix([0, 0, theta[i] + z[2]])[:2, :2]
        target = ri @ z[:2] + re @ shift
        ww = re @ w @ re.T
        b = np.zeros((2, 2 * n))
        b[:, 2 * i:2 * i + 2] = -np.eye(2)
        b[:, 2 * j:2 * j + 2] = np.eye(2)
        h += b.T @ ww @ b
        g += b.T @ ww @ target
    a = graph.anchor
    free = [k for k in range(2 * n) if k // 2 != a]
    fixed = [2 * a, 2 * a + 1]
    xy = np.zeros(2 * n)
    xy[fixed] = anchor_xy
    xy[free] = np.linalg.solve(h[np.ix_(free, free)], g[free] - h[np.ix_(free, fixed)] @ anchor_xy)
    return xy.reshape(n, 2)


def test_position_solve_equals_a_dense_weighted_least_squares():
    graph = noisy_graph(n=15, n_loops=10, seed=4, sigma=0.1)
    theta = graph.truth[:, 2] + np.random.default_rng(1).normal(0, 0.05, graph.n_poses)
    anchor_xy = np.array([0.3, -0.2])
    np.testing.assert_allclose(positions_given_rotations(graph, theta, anchor_xy),
                               dense_positions(graph, theta, anchor_xy), atol=1e-10)


def test_position_solve_minimises_the_edge_cost_when_translation_is_decoupled():
    # without translation-rotation correlation the solve is the exact minimiser over positions
    # at the given headings (to first order in the rotation residuals): no position step helps
    truth = random_truth(12, seed=5)
    pairs = chain_with_loops(12, 8, seed=5)
    noise = np.random.default_rng(5).normal(0, 0.02, (len(pairs), 3))
    graph = make_graph(truth, pairs, random_information(len(pairs), 5, correlated=False), noise)
    theta = truth[:, 2]
    xy = positions_given_rotations(graph, theta, truth[0, :2])
    f0 = graph_cost(graph, np.column_stack([xy, theta]))
    step = np.random.default_rng(6).normal(0, 1e-3, xy.shape)
    step[0] = 0
    assert graph_cost(graph, np.column_stack([xy + step, theta])) > f0


def test_shonan_lm_reaches_lms_optimum_on_a_noisy_graph():
    graph = noisy_graph(n=20, n_loops=12, seed=7, sigma=0.05)
    reference = solve_lm(graph, LMConfig(**TIGHT))
    est = solve_lm(graph, LMConfig(initial="shonan", **TIGHT), method="shonan+lm")
    assert est.status == "converged"
    assert est.cost == pytest.approx(reference.cost, rel=1e-9)
    assert est.diagnostics["initial"] == "shonan"
    assert est.diagnostics["initial_certified"] is True
    assert est.phases["initial"] > 0 and est.solve_s >= est.phases["initial"]  # a solver start


def test_registered_methods():
    assert isinstance(get_method("shonan").config(), ShonanConfig)
    lm = get_method("shonan+lm")
    assert lm.config().initial == "shonan"
    graph = noisy_graph(n=10, n_loops=5, seed=2)
    assert get_method("shonan+lm").solve(graph).status == "converged"


def test_graphs_above_max_poses_are_refused_naming_the_knob():
    graph = noisy_graph(n=10, n_loops=4, seed=1)
    with pytest.raises(SolverInputError, match=r"10 poses, above max_poses=9"):
        solve_shonan(graph, ShonanConfig(max_poses=9))
    with pytest.raises(InputError, match="direct method"):
        solve_shonan(graph, initial=graph.truth)


def test_a_failed_certificate_is_a_diagnostic_not_a_crash(monkeypatch):
    real = shonan_mod.shonan_problem

    class Refusing:
        def __init__(self, inner):
            self.inner = inner

        def run(self, p_min, p_max):
            raise RuntimeError("SparseMinimumEigenValue failed to compute minimum eigenvalue.")

    def problem(factors, config, certify=True):
        inner = real(factors, config, certify)
        return Refusing(inner) if certify else inner

    monkeypatch.setattr(shonan_mod, "shonan_problem", problem)
    truth = random_truth(15, seed=3)
    graph = make_graph(truth, chain_with_loops(15, 6, seed=3), seed=3)
    est = solve_shonan(graph)
    assert est.diagnostics["certified"] is False
    assert "SparseMinimumEigenValue" in est.diagnostics["certificate_error"]
    assert est.status == "ok" and "not certified" in est.message
    # the uncertified SO(2) solve still recovers noise-free rotations
    assert pose_diff(relative_to_first(est.poses), relative_to_first(truth)) < 1e-6


def test_config_refuses_a_staircase_that_cannot_run():
    with pytest.raises(ValueError, match="p_min"):
        ShonanConfig(p_min=1)
    with pytest.raises(ValueError, match="p_max"):
        ShonanConfig(p_min=4, p_max=3)
    with pytest.raises(ValueError, match="optimality_threshold"):
        ShonanConfig(optimality_threshold=1e-3)


def test_shonan_lm_reaches_the_best_known_optimum_on_manhattan(shared_data):
    graph = read_graph(shared_data / "manhattan.g2o")
    shonan = solve_shonan(graph)
    assert shonan.diagnostics["certified"] is True
    est = get_method("shonan+lm").solve(graph)
    assert est.status == "converged"
    assert graph_cost(graph, est.poses) == pytest.approx(1774.5, rel=1e-4)
