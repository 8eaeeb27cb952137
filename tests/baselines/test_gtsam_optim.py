"""GTSAM LM / GN / Dogleg / robust kernels (`baselines.gtsam_optim`) against known optima."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.gtsam_optim import (
    DoglegConfig,
    GaussNewtonConfig,
    LMConfig,
    solve_dogleg,
    solve_gn,
    solve_lm,
)
from baselines.gtsam_robust import CauchyLMConfig, HuberLMConfig, solve_lm_cauchy, solve_lm_huber
from linslam import se2
from linslam.cost import edge_residuals, graph_cost
from linslam.errors import SolverError
from linslam.graph import GpsFixes, PoseGraph
from tests.baselines.test_gtsam_graph import (
    chain_with_loops,
    make_graph,
    noisy_graph,
    pose_diff,
    random_truth,
    relative_to_first,
)

SOLVERS = {
    "lm": lambda g, **kw: solve_lm(g, LMConfig(**kw)),
    "gn": lambda g, **kw: solve_gn(g, GaussNewtonConfig(**kw)),
    "dogleg": lambda g, **kw: solve_dogleg(g, DoglegConfig(**kw)),
    "huber": lambda g, **kw: solve_lm_huber(g, HuberLMConfig(**kw)),
    "cauchy": lambda g, **kw: solve_lm_cauchy(g, CauchyLMConfig(**kw)),
}
TIGHT = {"relative_error_tol": 1e-12, "absolute_error_tol": 1e-14, "max_iterations": 200}


def dense_gauss_newton(graph: PoseGraph, poses0: np.ndarray, iters: int = 100) -> np.ndarray:
    """Reference optimum: dense GN with central-difference Jacobians, pose 0 held fixed.

    Poses are perturbed on the right, T * Exp(delta), as GTSAM does; the fixed point of GN is
    where J^T W r = 0, which central differences (error ~1e-10) do not move measurably.
    """
    n = graph.n_poses
    W = np.linalg.cholesky(graph.information).transpose(0, 2, 1)  # I = W^T W

    def whitened(p: np.ndarray) -> np.ndarray:
        return np.einsum("mij,mj->mi", W, edge_residuals(graph, p)).ravel()

    poses = poses0.copy()
    h = 1e-6
    for _ in range(iters):
        r = whitened(poses)
        J = np.zeros((len(r), 3 * (n - 1)))
        for k in range(1, n):
            for d in range(3):
                step = np.zeros(3)
                step[d] = h
                plus, minus = poses.copy(), poses.copy()
                plus[k] = se2.compose(poses[k], se2.exp(step))
                minus[k] = se2.compose(poses[k], se2.exp(-step))
                J[:, 3 * (k - 1) + d] = (whitened(plus) - whitened(minus)) / (2 * h)
        delta = np.linalg.lstsq(J, -r, rcond=None)[0].reshape(n - 1, 3)
        poses[1:] = se2.compose(poses[1:], se2.exp(delta))
        if np.abs(delta).max() < 1e-13:
            break
    return poses


# ----- exact recovery and analytic optima -----------------------------------------------------


@pytest.mark.parametrize("name", sorted(SOLVERS))
def test_noise_free_graph_gives_the_truth_up_to_gauge(name):
    truth = random_truth(20, seed=11)
    graph = make_graph(truth, chain_with_loops(20, 12, seed=11), seed=11)
    est = SOLVERS[name](graph)
    assert est.status == "converged"
    assert pose_diff(relative_to_first(est.poses), relative_to_first(truth)) < 1e-6
    assert est.cost < 1e-8
    assert est.poses[0] == pytest.approx(np.zeros(3), abs=1e-9)  # spanning-tree anchor: origin


def test_two_parallel_edges_optimum_is_the_midpoint():
    # 0.5|Log(z1^-1 x)|^2 + 0.5|Log(z2^-1 x)|^2, z1, z2 sharing the rotation theta: the error
    # of either is |x_t - t_k| / |V(psi)|, psi = x_theta - theta, and |V| <= 1 with equality
    # at psi = 0, so the optimum is x = (midpoint, theta) with cost w |t1 - t2|^2 / 4.
    w, theta = 4.0, 2.9
    z = np.array([[1.0, 2.0, theta], [1.6, 1.2, theta]])
    graph = PoseGraph(2, [0, 0], [1, 1], z, np.stack([w * np.eye(3)] * 2))
    for name in ("lm", "gn", "dogleg"):
        est = SOLVERS[name](graph, **TIGHT)
        np.testing.assert_allclose(est.poses[1], [1.3, 1.6, theta], atol=1e-8)
        assert est.cost == pytest.approx(w * (0.6**2 + 0.8**2) / 4, rel=1e-9)


def test_rotation_only_loop_spreads_the_closure_error_equally():
    # all positions equal: the translation residuals vanish and the rotations form a 3-cycle
    # whose closure error delta is spread as delta/3 per edge: cost = w delta^2 / 6
    w, (a, b, c) = 9.0, (2.5, 2.8, 1.2)
    delta = a + b + c - 2 * math.pi
    z = np.array([[0, 0, a], [0, 0, b], [0, 0, c]], dtype=float)
    graph = PoseGraph(3, [0, 1, 2], [1, 2, 0], se2.exp(se2.log(z)), np.stack([w * np.eye(3)] * 3))
    start = np.array([[0, 0, 0], [0.2, -0.1, a], [-0.1, 0.15, a + b]])  # positions off
    for name in ("lm", "gn", "dogleg"):
        solver = {"lm": solve_lm, "gn": solve_gn, "dogleg": solve_dogleg}[name]
        cfg = {"lm": LMConfig, "gn": GaussNewtonConfig, "dogleg": DoglegConfig}[name](**TIGHT)
        est = solver(graph, cfg, start)  # type: ignore[operator]
        np.testing.assert_allclose(est.poses[:, :2], 0.0, atol=1e-7)
        expect = se2.wrap_angle(np.array([0.0, a - delta / 3, a + b - 2 * delta / 3]))
        np.testing.assert_allclose(se2.wrap_angle(est.poses[:, 2] - expect), 0.0, atol=1e-7)
        assert est.cost == pytest.approx(w * delta**2 / 6, rel=1e-7)


@pytest.mark.parametrize("name", ["lm", "gn", "dogleg", "huber"])
def test_noisy_graph_agrees_with_dense_gauss_newton(name):
    graph = noisy_graph(n=10, n_loops=8, seed=3, sigma=0.01)
    ref = dense_gauss_newton(graph, graph.truth)
    est = SOLVERS[name](graph, **TIGHT)
    if name == "huber":  # Huber is least squares while every whitened residual is below k
        r = edge_residuals(graph, est.poses)
        assert np.sqrt(np.einsum("mi,mij,mj->m", r, graph.information, r)).max() < 1.345
    assert pose_diff(relative_to_first(est.poses), relative_to_first(ref)) < 1e-6
    assert graph_cost(graph, est.poses) == pytest.approx(graph_cost(graph, ref), rel=1e-8)


def test_cauchy_down_weights_an_outlier_more_than_least_squares():
    truth = random_truth(15, seed=21)
    pairs = chain_with_loops(15, 10, seed=21)
    noise = np.random.default_rng(21).normal(0, 0.01, (len(pairs), 3))
    noise[-1] = [3.0, -2.0, 1.0]  # one gross loop closure
    info = np.stack([np.diag([1e4, 1e4, 1e4])] * len(pairs))
    graph = make_graph(truth, pairs, information=info, noise=noise)
    clean = relative_to_first(solve_lm(graph.with_edges(np.arange(len(pairs) - 1))).poses)
    ls = solve_lm(graph)
    cauchy = solve_lm_cauchy(graph)
    err = [pose_diff(relative_to_first(e.poses), clean) for e in (ls, cauchy)]
    assert err[0] > 0.5  # least squares is dragged by the outlier
    assert err[1] < 0.01 * err[0]  # Cauchy stays at the inlier optimum


# ----- the record: history, status, timings, config ---------------------------------------------


def test_cost_history_from_the_iteration_hook():
    graph = noisy_graph(sigma=0.1)
    est = solve_lm(graph)
    h = np.array(est.cost_history)
    assert len(h) == est.iterations + 1
    assert np.all(np.diff(h) <= 1e-9 * h[:-1])  # LM only accepts decreasing steps
    assert h[-1] == pytest.approx(est.cost, rel=1e-12)
    # the first entry is the initial error: the edge cost of the guess (the prior adds 0)
    assert h[0] == pytest.approx(est.diagnostics["initial_edge_cost"], rel=1e-12)
    assert est.diagnostics["edge_cost"] == pytest.approx(est.cost, rel=1e-6)
    assert est.setup_s > 0 and est.solve_s > 0
    assert est.phases["optimize"] == pytest.approx(est.solve_s)
    assert est.config["max_iterations"] == 100 and est.config["initial"] == "spanning-tree"


def test_status_max_iterations_and_converged():
    graph = noisy_graph(sigma=0.2)
    assert solve_gn(graph, GaussNewtonConfig(max_iterations=1)).status == "max_iterations"
    est = solve_gn(graph)
    assert est.status == "converged", est.message
    assert est.iterations < 100


def test_initial_argument_accepts_poses_or_an_estimate():
    graph = noisy_graph()
    first = solve_lm(graph, LMConfig(**TIGHT))
    again = solve_lm(graph, LMConfig(**TIGHT), first)
    assert again.diagnostics["initial"] == "argument"
    assert again.iterations <= 2
    assert pose_diff(again.poses, first.poses) < 1e-6
    with pytest.raises(SolverError, match="shape"):
        solve_lm(graph, LMConfig(), np.zeros((3, 3)))


def test_file_initial_needs_vertex_poses():
    graph = noisy_graph()
    with pytest.raises(SolverError, match="no initial poses"):
        solve_lm(graph, LMConfig(initial="file"))
    start = graph.truth + 0.01
    est = solve_lm(graph.replace(initial=start), LMConfig(initial="file"))
    assert est.diagnostics["initial"] == "file"
    np.testing.assert_allclose(est.poses[0], start[0], atol=1e-5)  # anchor held at its pose


def test_disconnected_graph_is_refused():
    truth = random_truth(6, seed=2)
    graph = make_graph(truth, np.array([[0, 1], [1, 2], [3, 4], [4, 5]]))
    for solver in SOLVERS.values():
        with pytest.raises(SolverError, match="disconnected"):
            solver(graph)


def test_duplicate_edges_are_kept_and_count_twice():
    truth = random_truth(8, seed=5)
    pairs = chain_with_loops(8, 4, seed=5)
    noise = np.random.default_rng(5).normal(0, 0.05, (len(pairs), 3))
    graph = make_graph(truth, pairs, noise=noise, seed=5)
    doubled = PoseGraph(
        8,
        np.r_[graph.i, graph.i[:1]],
        np.r_[graph.j, graph.j[:1]],
        np.r_[graph.measurement, graph.measurement[:1]],
        np.r_[graph.information, graph.information[:1]],
    )
    heavier = graph.replace(information=np.r_[2 * graph.information[:1], graph.information[1:]])
    a, b = solve_lm(doubled, LMConfig(**TIGHT)), solve_lm(heavier, LMConfig(**TIGHT))
    assert pose_diff(a.poses, b.poses) < 1e-8
    assert a.cost == pytest.approx(b.cost, rel=1e-9)


# ----- GPS ------------------------------------------------------------------------------------


def _gps(truth: np.ndarray, nodes: np.ndarray, sigma: float, noise: float = 0.0) -> GpsFixes:
    k = len(nodes)
    xy = truth[nodes, :2] + np.random.default_rng(1).normal(0, noise, (k, 2))
    return GpsFixes(nodes, np.zeros(k), np.zeros(k), np.full(k, sigma), planar=xy)


def test_gps_fixes_put_the_estimate_in_the_gps_frame():
    truth = se2.compose(np.array([40.0, -25.0, 2.2]), random_truth(16, seed=8))
    graph = make_graph(truth, chain_with_loops(16, 6, seed=8), seed=8)
    graph = graph.replace(gps=_gps(truth, np.arange(0, 16, 5), sigma=2.0))
    est = solve_lm(graph, LMConfig(**TIGHT))
    assert est.diagnostics["gps_factors"] == 4 and not est.diagnostics["anchor_prior"]
    assert pose_diff(est.poses, truth) < 1e-6  # noise-free: the truth itself, no gauge left
    off = solve_lm(graph, LMConfig(use_gps=False))
    assert off.diagnostics["gps_factors"] == 0 and off.diagnostics["anchor_prior"]
    assert off.poses[0] == pytest.approx(np.zeros(3), abs=1e-9)


def test_noisy_gps_enters_the_cost():
    truth = random_truth(16, seed=9)
    pairs = chain_with_loops(16, 6, seed=9)
    noise = np.random.default_rng(9).normal(0, 0.02, (len(pairs), 3))
    graph = make_graph(truth, pairs, noise=noise, seed=9)
    graph = graph.replace(gps=_gps(truth, np.arange(0, 16, 3), sigma=0.5, noise=0.5))
    est = solve_lm(graph, LMConfig(**TIGHT))
    d = est.poses[graph.gps.node, :2] - graph.gps.planar
    gps_cost = 0.5 * float((d * d).sum()) / 0.5**2
    assert gps_cost > 1e-3
    assert est.cost == pytest.approx(est.diagnostics["edge_cost"] + gps_cost, rel=1e-9)


def test_one_gps_fix_keeps_the_anchor_prior():
    truth = random_truth(10, seed=10)
    graph = make_graph(truth, chain_with_loops(10, 4, seed=10), seed=10)
    graph = graph.replace(gps=_gps(truth, np.array([4]), sigma=1.0))
    est = solve_lm(graph)
    assert est.diagnostics["anchor_prior"] and est.diagnostics["gps_factors"] == 1
    np.testing.assert_allclose(est.poses[4, :2], truth[4, :2], atol=1e-6)
    assert pose_diff(relative_to_first(est.poses), relative_to_first(truth)) < 1e-6


@pytest.mark.parametrize(
    "start",
    ["spanning-tree", "odometry", "lago", "lago-conditional", "fastsync", "shonan", "linear-best"],
)
def test_every_start_reaches_lms_optimum_on_an_easy_graph(start):
    import warnings

    graph = noisy_graph(n=14, n_loops=8, seed=5, sigma=0.03)
    reference = solve_lm(graph, LMConfig(**TIGHT))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # LAGO's diagonalisation caveat
        est = solve_lm(graph, LMConfig(initial=start, **TIGHT))
    assert est.diagnostics["initial"] == start
    assert est.cost == pytest.approx(reference.cost, rel=1e-8)


def test_the_default_start_is_the_spanning_tree_bit_for_bit():
    from linslam.spanning import spanning_tree_guess

    graph = noisy_graph(n=14, n_loops=8, seed=6)
    default = solve_lm(graph)
    assert LMConfig().initial == "spanning-tree"
    np.testing.assert_array_equal(default.poses, solve_lm(graph, LMConfig()).poses)
    given = solve_lm(graph, initial=spanning_tree_guess(graph))
    np.testing.assert_array_equal(default.poses, given.poses)


def test_the_odometry_start_needs_an_unbroken_chain():
    from linslam.errors import SolverInputError

    truth = random_truth(8, seed=1)
    pairs = np.array([[0, 1], [1, 2], [2, 3], [4, 5], [5, 6], [6, 7], [1, 5], [3, 4 + 3]])
    graph = make_graph(truth, pairs, seed=1)
    with pytest.raises(SolverInputError, match="initial=odometry"):
        solve_lm(graph, LMConfig(initial="odometry"))
