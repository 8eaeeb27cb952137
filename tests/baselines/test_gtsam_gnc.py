"""GNC (`baselines.gtsam_gnc`): planted gross outliers are found by their weights."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.gtsam_gnc import GncConfig, solve_gnc
from baselines.gtsam_optim import LMConfig, solve_lm
from linslam import se2
from linslam.cost import edge_costs
from linslam.graph import EdgeKind
from tests.baselines.test_gtsam_graph import (
    chain_with_loops,
    loop_pairs,
    make_graph,
    pose_diff,
    random_truth,
    relative_to_first,
)

N, N_BAD = 40, 4


def planted_graph(seed: int = 0):
    """Edges (k, k+1), (k, k+2), (k, k+3) and 10 random loops, sigma 0.01 m / 0.005 rad;
    4 of the non-odometry edges are replaced by junk (uniform +-8 m, any angle)."""
    truth = random_truth(N, seed)
    k = np.arange(N)
    local = [np.stack([k[:-d], k[d:]], axis=1) for d in (1, 2, 3)]
    pairs = np.unique(np.concatenate(local + [loop_pairs(N, 10, seed)]), axis=0)
    sig = np.array([0.01, 0.01, 0.005])
    rng = np.random.default_rng(seed)
    noise = rng.normal(0, sig, (len(pairs), 3))
    info = np.stack([np.diag(1 / sig**2)] * len(pairs))
    graph = make_graph(truth, pairs, information=info, noise=noise)
    bad = np.sort(rng.choice(np.flatnonzero(pairs[:, 1] - pairs[:, 0] > 1), N_BAD, replace=False))
    meas = graph.measurement.copy()
    meas[bad] = np.c_[rng.uniform(-8, 8, (N_BAD, 2)), rng.uniform(-np.pi, np.pi, N_BAD)]
    kind = graph.kinds().copy()
    kind[bad] = EdgeKind.OUTLIER
    return graph.replace(measurement=meas, kind=kind), bad


@pytest.fixture(scope="module", params=[0, 1, 2])
def planted(request):
    return planted_graph(request.param)


def test_tls_weights_reject_the_planted_outliers(planted):
    graph, bad = planted
    est = solve_gnc(graph)
    assert est.status == "converged", est.message
    w = est.diagnostics["weights"]
    assert w.shape == (graph.n_edges,)
    assert np.all((w < 1e-4) | (w > 1 - 1e-4))  # TLS weights end binary
    rejected = est.diagnostics["outliers"]
    assert set(bad.tolist()) <= set(rejected.tolist())
    # TLS's rule holds at the result: kept edges below the inlier threshold chi2(3, .99)/2,
    # rejected ones above it. (An inlier may be rejected too: 1% of them exceed it by design.)
    cost = edge_costs(graph, est.poses)
    th = est.diagnostics["inlier_thresholds"]
    assert th == pytest.approx(0.5 * 11.3448667, rel=1e-6)
    assert cost[w > 0.5].max() < th < cost[w < 0.5].min()
    assert len(rejected) - len(bad) <= 0.02 * (graph.n_edges - len(bad)) + 1
    # the estimate is least squares on the kept edges; cost is GNC's weighted objective
    kept = solve_lm(graph.with_edges(w > 0.5), LMConfig(relative_error_tol=1e-10))
    assert pose_diff(relative_to_first(est.poses), relative_to_first(kept.poses)) < 1e-4
    assert est.cost == pytest.approx(kept.cost, rel=1e-4)
    assert est.diagnostics["gnc_rounds"] >= 2
    assert len(est.cost_history) == est.iterations + 1


def test_gm_loss_also_singles_out_the_planted_outliers(planted):
    graph, bad = planted
    est = solve_gnc(graph, GncConfig(loss="GM"))
    assert est.config["loss"] == "GM"
    # GM weights (mu c^2 / (r^2 + mu c^2))^2 never reach 0, but a gross residual
    # (r^2 ~ 1e4..1e6 c^2) puts them orders of magnitude below every inlier's
    w = est.diagnostics["weights"]
    assert w[bad].max() < 1e-3 * np.delete(w, bad).min()


def test_plain_least_squares_is_ruined_by_them(planted):
    # the reason GNC exists: LM on the same graph is far from the inlier optimum
    graph, bad = planted
    clean = solve_lm(graph.with_edges(np.setdiff1d(np.arange(graph.n_edges), bad)))
    ls = solve_lm(graph, LMConfig())
    assert pose_diff(relative_to_first(ls.poses), relative_to_first(clean.poses)) > 1.0


def test_odometry_as_known_inliers_keeps_their_weight_at_one(planted):
    graph, bad = planted
    est = solve_gnc(graph, GncConfig(known_inliers="prior+odometry"))
    w = est.diagnostics["weights"]
    odo = graph.kinds() == EdgeKind.ODOMETRY
    np.testing.assert_array_equal(w[odo], 1.0)
    assert set(bad.tolist()) <= set(est.diagnostics["outliers"].tolist())


def test_outlier_free_graph_keeps_every_edge():
    truth = random_truth(20, seed=4)
    pairs = chain_with_loops(20, 10, seed=4)
    sig = np.array([0.01, 0.01, 0.005])
    noise = np.random.default_rng(4).normal(0, sig, (len(pairs), 3))
    graph = make_graph(
        truth, pairs, information=np.stack([np.diag(1 / sig**2)] * len(pairs)), noise=noise
    )
    est = solve_gnc(graph)
    assert est.diagnostics["n_outliers"] == 0
    lm = solve_lm(graph)
    assert pose_diff(est.poses, lm.poses) < 1e-4
    assert np.all(np.abs(se2.wrap_angle(est.poses[:, 2] - lm.poses[:, 2])) < 1e-4)
