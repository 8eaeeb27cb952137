"""FAST-Sync (`baselines.fastsync`): exactness, a dense chordal reference, the isotropic sigma."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.fastsync import (
    FastSyncConfig,
    information_matched_scale,
    isotropic_sigmas,
    scaled_information,
    solve_fastsync,
)
from linslam import se2
from linslam.cost import graph_cost
from linslam.errors import SolverError
from linslam.graph import PoseGraph
from tests.baselines.test_gtsam_graph import (
    chain_with_loops,
    make_graph,
    noisy_graph,
    pose_diff,
    random_information,
    random_truth,
    relative_to_first,
)


def chordal_reference(graph: PoseGraph, sigma: np.ndarray, scale: float, gauge: int) -> np.ndarray:
    """Dense FAST-Sync: min sum |Y_j - Y_i Z_ij|_F^2 / sigma^2 over the top 2x3 blocks Y of the
    pose matrices, Y_gauge = [I | 0]; round each rotation block to the closest rotation, keep
    the translation, move the anchor to the origin, undo the translation scale.

    (The bottom rows decouple: e3 Z = e3, so [0 0 1] is their exact solution.)
    """
    n = graph.n_poses
    Z = se2.to_matrix(np.c_[graph.measurement[:, :2] * scale, graph.measurement[:, 2]])
    free = [k for k in range(n) if k != gauge]
    col = {k: 6 * c for c, k in enumerate(free)}
    Y_gauge = np.eye(2, 3).ravel(order="F")
    A = np.zeros((6 * graph.n_edges, 6 * len(free)))
    b = np.zeros(6 * graph.n_edges)
    for e in range(graph.n_edges):
        rows = slice(6 * e, 6 * e + 6)
        # vec (column-major) of Y_j - Y_i Z = vec(Y_j) - (Z^T kron I2) vec(Y_i)
        for node, K in ((graph.j[e], np.eye(6)), (graph.i[e], -np.kron(Z[e].T, np.eye(2)))):
            if node == gauge:
                b[rows] -= K @ Y_gauge / sigma[e]
            else:
                A[rows, col[node] : col[node] + 6] += K / sigma[e]
    y = np.linalg.lstsq(A, b, rcond=None)[0]
    Y = {k: y[col[k] : col[k] + 6].reshape(2, 3, order="F") for k in free}
    Y[gauge] = np.eye(2, 3)
    poses = np.zeros((n, 3))
    for k in range(n):
        U, _, Vt = np.linalg.svd(Y[k][:, :2])
        R = U @ np.diag([1.0, np.linalg.det(U @ Vt)]) @ Vt
        poses[k] = [Y[k][0, 2], Y[k][1, 2], np.arctan2(R[1, 0], R[0, 0])]
    out = se2.compose(se2.inverse(poses[graph.anchor]), poses)
    out[:, :2] /= scale
    return out


@pytest.mark.parametrize("scale", [0.1, 1.0, 10.0, None])
@pytest.mark.parametrize("ordering", ["METIS", "COLAMD"])
def test_noise_free_graph_is_recovered_exactly(scale, ordering):
    truth = random_truth(20, seed=1)
    graph = make_graph(truth, chain_with_loops(20, 10, seed=1), seed=1)
    est = solve_fastsync(graph, FastSyncConfig(translation_scale=scale, ordering=ordering))
    assert pose_diff(relative_to_first(est.poses), relative_to_first(truth)) < 1e-8
    assert est.poses[0] == pytest.approx(np.zeros(3), abs=1e-9)  # aligned to the anchor prior
    assert graph_cost(graph, est.poses) < 1e-10 and est.status == "ok" and est.cost is None


@pytest.mark.parametrize("scale", [1.0, 0.3, 4.0])
@pytest.mark.parametrize("rule", ["geometric", "trace"])
def test_matches_a_dense_chordal_relaxation(scale, rule):
    # NATURAL ordering: GTSAM fixes its last key (pose n-1) to the identity
    graph = noisy_graph(n=8, n_loops=6, seed=2, sigma=0.1)  # per-edge sigmas differ
    sigma = isotropic_sigmas(scaled_information(graph.information, scale), rule)
    assert sigma.std() > 0.1 * sigma.mean()
    ref = chordal_reference(graph, sigma, scale, gauge=graph.n_poses - 1)
    cfg = FastSyncConfig(ordering="NATURAL", translation_scale=scale, sigma_rule=rule)
    est = solve_fastsync(graph, cfg)
    assert pose_diff(est.poses, ref) < 1e-9
    assert est.diagnostics["translation_scale"] == scale


def test_the_gauge_node_changes_a_noisy_result():
    # the relaxation is invariant to rigid motions only, so fixing another node moves the result
    graph = noisy_graph(n=8, n_loops=6, seed=2, sigma=0.1)
    sigma = isotropic_sigmas(graph.information, "geometric")
    a = chordal_reference(graph, sigma, 1.0, gauge=7)
    b = chordal_reference(graph, sigma, 1.0, gauge=0)
    assert pose_diff(a, b) > 1e-3


def test_isotropic_sigma_rules():
    lam = 25.0
    iso = np.stack([lam * np.eye(3)] * 2)
    for rule in ("geometric", "trace"):
        np.testing.assert_allclose(isotropic_sigmas(iso, rule), 1 / np.sqrt(lam))
    diag = np.diag([4.0, 9.0, 100.0])[None]
    np.testing.assert_allclose(isotropic_sigmas(diag, "geometric"), (4 * 9 * 100) ** (-1 / 6))
    np.testing.assert_allclose(isotropic_sigmas(diag, "trace"), np.sqrt(3 / 113))
    np.testing.assert_allclose(isotropic_sigmas(diag, "unit"), 1.0)
    # the geometric rule does not depend on the frame the information is written in
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    info = random_information(1, seed=3)
    rotated = R @ info[0] @ R.T
    np.testing.assert_allclose(
        isotropic_sigmas(rotated[None], "geometric"), isotropic_sigmas(info, "geometric")
    )


def test_scaled_information_keeps_the_cost():
    # the cost of a residual is the same in scaled units with the scaled information
    info = random_information(5, seed=4)
    r = np.random.default_rng(4).normal(size=(5, 3))
    s = 3.0
    r_scaled = r * np.array([s, s, 1.0])
    a = np.einsum("mi,mij,mj->m", r, info, r)
    b = np.einsum("mi,mij,mj->m", r_scaled, scaled_information(info, s), r_scaled)
    np.testing.assert_allclose(a, b, rtol=1e-12)


def test_information_matched_scale():
    info = np.stack([np.diag([50.0, 50.0, 800.0])] * 3)
    s = information_matched_scale(info)
    assert s == pytest.approx(np.sqrt(2 * 50 / 800))
    # with it, 2 I_tt / s^2 equals I_theta: the chordal weighting of rotation vs translation
    scaled = scaled_information(info, s)
    assert 2 * scaled[0, 0, 0] == pytest.approx(scaled[0, 2, 2])


def test_sigma_rule_does_not_matter_when_all_edges_share_one_information():
    truth = random_truth(12, seed=5)
    pairs = chain_with_loops(12, 6, seed=5)
    noise = np.random.default_rng(5).normal(0, 0.05, (len(pairs), 3))
    info = np.stack([random_information(1, seed=5)[0]] * len(pairs))
    graph = make_graph(truth, pairs, information=info, noise=noise)
    runs = [
        solve_fastsync(graph, FastSyncConfig(sigma_rule=r)).poses
        for r in ("geometric", "trace", "unit")
    ]
    assert pose_diff(runs[0], runs[1]) < 1e-9 and pose_diff(runs[0], runs[2]) < 1e-9


def test_disconnected_graph_is_refused():
    truth = random_truth(6, seed=2)
    graph = make_graph(truth, np.array([[0, 1], [1, 2], [3, 4], [4, 5]]))
    with pytest.raises(SolverError, match="disconnected"):
        solve_fastsync(graph)
    with pytest.raises(ValueError, match="translation_scale must be a finite number > 0"):
        FastSyncConfig(translation_scale=-1.0)


@pytest.mark.parametrize("rule", ["geometric", "trace"])
@pytest.mark.parametrize("factor", [2.0**-900, 1e-300, 1e300, 2.0**900])
def test_information_near_the_limits_gives_the_same_estimate(rule, factor):
    # only the ratios of the sigmas matter: a power of two changes no bit, other factors
    # only round-off
    graph = noisy_graph(n=8, n_loops=6, seed=2, sigma=0.1)
    cfg = FastSyncConfig(sigma_rule=rule)
    plain = solve_fastsync(graph, cfg)
    scaled = solve_fastsync(graph.replace(information=graph.information * factor), cfg)
    assert pose_diff(scaled.poses, plain.poses) <= (0.0 if np.log2(factor) % 1 == 0 else 1e-12)
    np.testing.assert_allclose(
        scaled.diagnostics["sigma_min"], plain.diagnostics["sigma_min"] / np.sqrt(factor)
    )


def test_isotropic_sigmas_stay_finite_near_the_limits_of_a_double():
    info = random_information(4, seed=6)
    for factor in (1e-300, 1e300):
        for rule in ("geometric", "trace"):
            np.testing.assert_allclose(
                isotropic_sigmas(info * factor, rule),
                isotropic_sigmas(info, rule) / np.sqrt(factor), rtol=1e-12,
            )


def test_sigmas_no_double_can_weigh_together_are_refused():
    graph = noisy_graph(n=8, n_loops=6, seed=2, sigma=0.1)
    info = graph.information.copy()
    info[0] *= 1e-300
    info[1:] *= 1e300
    with pytest.raises(SolverError, match="differ by a factor"):
        solve_fastsync(graph.replace(information=info))


def test_one_pose_is_held_where_the_anchor_is():
    graph = PoseGraph(1, np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3)),
                      np.zeros((0, 3, 3)), initial=np.array([[1.0, 2.0, 0.5]]))
    assert solve_fastsync(graph).poses.tolist() == [[1.0, 2.0, 0.5]]
