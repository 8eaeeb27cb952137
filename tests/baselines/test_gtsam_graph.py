"""Factor-graph construction (`baselines.gtsam_graph`), and the small graphs the GTSAM tests share.

The helpers at the top (`random_truth`, `make_graph`, `relative_to_first`, ...) are imported by
the other `tests/baselines/test_gtsam_*.py`, `test_lago.py` and `test_fastsync.py` files.
"""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from baselines.gtsam_graph import (
    AnchorPrior,
    GpsPriors,
    align_to_gps,
    build_factor_graph,
    diagonal_models,
    diagonal_sigmas,
    factor_costs,
    full_models,
    gps_fixes_gauge,
    gps_priors,
    isotropic_models,
    poses_from_values,
    values_from_poses,
)
from linslam import se2
from linslam.cost import graph_cost
from linslam.errors import SolverError
from linslam.graph import GpsFixes, PoseGraph

# ----- shared small graphs ------------------------------------------------------------------


def random_truth(n: int, seed: int, step: float = 1.0) -> np.ndarray:
    """A random walk whose heading winds through +-pi several times."""
    rng = np.random.default_rng(seed)
    turn = rng.uniform(-1.2, 1.2, n)
    theta = np.cumsum(turn)
    steps = np.stack([step * rng.uniform(0.5, 1.5, n), rng.normal(0, 0.2, n), turn], axis=1)
    steps[0] = [rng.normal(), rng.normal(), theta[0]]
    poses = np.zeros((n, 3))
    poses[0] = steps[0]
    for k in range(1, n):
        poses[k] = se2.compose(poses[k - 1], steps[k])
    return poses


def random_information(m: int, seed: int, correlated: bool = True) -> np.ndarray:
    """(m, 3, 3) SPD information with correlations (or diagonal) and a 10-1000 spread."""
    rng = np.random.default_rng(seed)
    if not correlated:
        return np.einsum("mi,ij->mij", rng.uniform(10, 1000, (m, 3)), np.eye(3))
    A = rng.normal(size=(m, 3, 3))
    scale = rng.uniform(3, 30, (m, 3))
    A = A * scale[:, :, None]
    return A @ A.transpose(0, 2, 1) + 10 * np.eye(3)


def loop_pairs(n: int, n_loops: int, seed: int) -> np.ndarray:
    """n_loops distinct non-consecutive pairs (i < j)."""
    rng = np.random.default_rng(seed)
    pairs: set[tuple[int, int]] = set()
    while len(pairs) < n_loops:
        a, b = sorted(rng.choice(n, 2, replace=False).tolist())
        if b - a > 1:
            pairs.add((a, b))
    return np.array(sorted(pairs), dtype=np.int64).reshape(-1, 2)


def make_graph(
    truth: np.ndarray,
    pairs: np.ndarray,
    information: np.ndarray | None = None,
    noise: np.ndarray | None = None,
    seed: int = 0,
    **kwargs: object,
) -> PoseGraph:
    """Edges `pairs` (k, 2) measuring between(truth_i, truth_j), perturbed by Exp(noise);
    `graph.truth` is `truth`."""
    i, j = pairs[:, 0], pairs[:, 1]
    meas = se2.between(truth[i], truth[j])
    if noise is not None:
        meas = se2.compose(meas, se2.exp(noise))
    info = information if information is not None else random_information(len(i), seed)
    return PoseGraph(len(truth), i, j, meas, info, truth=truth, **kwargs)  # type: ignore[arg-type]


def chain_with_loops(n: int, n_loops: int, seed: int) -> np.ndarray:
    """Odometry (k, k+1) for every k followed by random loop closures."""
    odo = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)
    return np.concatenate([odo, loop_pairs(n, n_loops, seed)])


def noisy_graph(n: int = 12, n_loops: int = 8, seed: int = 3, sigma: float = 0.05) -> PoseGraph:
    """A small loopy graph with correlated information and noisy measurements."""
    truth = random_truth(n, seed)
    pairs = chain_with_loops(n, n_loops, seed)
    noise = np.random.default_rng(seed + 100).normal(0, sigma, (len(pairs), 3))
    return make_graph(truth, pairs, noise=noise, seed=seed)


def relative_to_first(poses: np.ndarray) -> np.ndarray:
    """Poses in the frame of pose 0: the gauge-free part of an estimate."""
    return se2.between(np.broadcast_to(poses[0], poses.shape), poses)


def pose_diff(a: np.ndarray, b: np.ndarray) -> float:
    """Largest |difference| of positions and wrapped angles."""
    d = np.abs(a - b)
    d[:, 2] = np.abs(se2.wrap_angle(a[:, 2] - b[:, 2]))
    return float(d.max())


def gtsam_error_without_prior(graph: PoseGraph, poses: np.ndarray) -> float:
    fg, _ = build_factor_graph(graph, full_models(graph.information), None)
    return float(fg.error(values_from_poses(poses)))


# ----- tests ----------------------------------------------------------------------------------


def test_graph_cost_equals_gtsam_error_on_random_graph():
    truth = random_truth(15, seed=1)
    pairs = chain_with_loops(15, 10, seed=1)
    noise = np.random.default_rng(5).normal(0, 0.5, (len(pairs), 3))  # large: angles wrap
    graph = make_graph(truth, pairs, noise=noise, seed=1)
    poses = truth + np.random.default_rng(6).normal(0, [0.3, 0.3, 1.0], truth.shape)
    expected = gtsam_error_without_prior(graph, poses)
    assert graph_cost(graph, poses) == pytest.approx(expected, rel=1e-12)


def test_factor_layout_and_factor_costs_match_gtsam():
    graph = noisy_graph()
    poses = graph.truth + np.random.default_rng(2).normal(0, 0.1, (graph.n_poses, 3))
    prior = AnchorPrior(0, np.array([0.1, -0.2, 3.0]), 0.5)
    gps = GpsPriors(
        np.array([2, 5, 7]),
        np.array([[1.0, 2.0], [3.0, -1.0], [0.0, 0.5]]),
        np.array([1.0, 2.0, 0.5]),
    )
    fg, layout = build_factor_graph(graph, full_models(graph.information), prior, gps)
    assert fg.size() == graph.n_edges + 1 + 3
    assert layout.prior == graph.n_edges
    assert layout.gps.tolist() == [graph.n_edges + 1, graph.n_edges + 2, graph.n_edges + 3]
    values = values_from_poses(poses)
    per_factor = np.array([fg.at(k).error(values) for k in range(fg.size())])
    np.testing.assert_allclose(factor_costs(graph, poses, prior, gps), per_factor, rtol=1e-10)
    assert float(factor_costs(graph, poses, prior, gps).sum()) == pytest.approx(fg.error(values))


def test_values_round_trip_and_key_order():
    poses = random_truth(7, seed=4)
    back = poses_from_values(values_from_poses(poses), 7)
    np.testing.assert_allclose(back[:, :2], poses[:, :2], atol=1e-12)
    np.testing.assert_allclose(se2.wrap_angle(back[:, 2] - poses[:, 2]), 0, atol=1e-12)
    with pytest.raises(SolverError):
        poses_from_values(values_from_poses(poses), 8)


def test_diagonal_sigmas_keep_the_covariance_diagonal():
    info = random_information(20, seed=7)
    sig = diagonal_sigmas(info)
    cov = np.linalg.inv(info)
    np.testing.assert_allclose(sig**2, np.diagonal(cov, axis1=1, axis2=2), rtol=1e-12)
    model = diagonal_models(sig)[0]
    np.testing.assert_allclose(np.asarray(model.sigmas()), sig[0], rtol=1e-12)
    iso = isotropic_models(np.array([0.5]))[0]
    np.testing.assert_allclose(np.asarray(iso.sigmas()), [0.5, 0.5, 0.5])


def test_robust_models_wrap_the_full_information():
    info = random_information(3, seed=8)
    kernel = gtsam.noiseModel.mEstimator.Huber.Create(1.345)
    models = full_models(info, kernel)
    assert all(isinstance(m, gtsam.noiseModel.Robust) for m in models)


def test_align_to_gps_recovers_a_rigid_motion():
    poses = random_truth(10, seed=9)
    motion = np.array([5.0, -3.0, 2.5])
    moved = se2.compose(motion, poses)
    nodes = np.array([0, 3, 6, 9])
    gps = GpsPriors(nodes, moved[nodes, :2], np.array([1.0, 0.5, 2.0, 1.0]))
    aligned = align_to_gps(poses, gps)
    assert pose_diff(aligned, moved) < 1e-10
    assert gps_fixes_gauge(gps)
    one = GpsPriors(np.array([3]), moved[[3], :2], np.array([1.0]))
    assert not gps_fixes_gauge(one)
    shifted = align_to_gps(poses, one)
    np.testing.assert_allclose(shifted[3, :2], moved[3, :2], atol=1e-12)
    np.testing.assert_allclose(shifted[:, 2], poses[:, 2])


def test_gps_priors_need_planar_positions():
    graph = noisy_graph()
    k = 3
    geodetic = GpsFixes(np.arange(k), np.full(k, 30.0), np.full(k, 120.0), np.ones(k))
    with pytest.raises(SolverError, match="planar"):
        gps_priors(graph.replace(gps=geodetic))
    planar = GpsFixes(np.arange(k), np.zeros(k), np.zeros(k), np.ones(k), planar=np.ones((k, 2)))
    priors = gps_priors(graph.replace(gps=planar))
    assert priors is not None and priors.xy.shape == (k, 2)
    assert gps_priors(graph) is None


def test_conditional_and_marginal_sigmas_on_a_known_matrix():
    # x and y correlated (block [[2, 1], [1, 2]], inverse [[2, -1], [-1, 2]] / 3), theta alone
    info = np.array([[[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 4.0]]])
    np.testing.assert_allclose(
        diagonal_sigmas(info, "marginal"), [[np.sqrt(2 / 3), np.sqrt(2 / 3), 0.5]], rtol=1e-15
    )
    np.testing.assert_allclose(
        diagonal_sigmas(info, "conditional"), [[np.sqrt(0.5), np.sqrt(0.5), 0.5]], rtol=1e-15
    )
    np.testing.assert_array_equal(diagonal_sigmas(info), diagonal_sigmas(info, "marginal"))
    # without correlations the two agree; with them the conditional sigma is never larger
    diag = np.diag([4.0, 9.0, 100.0])[None]
    np.testing.assert_allclose(diagonal_sigmas(diag, "conditional"),
                               diagonal_sigmas(diag, "marginal"), rtol=1e-15)
    many = random_information(50, seed=9)
    assert np.all(diagonal_sigmas(many, "conditional") <= diagonal_sigmas(many) * (1 + 1e-12))
    with pytest.raises(ValueError, match="diagonalisation"):
        diagonal_sigmas(info, "trace")
