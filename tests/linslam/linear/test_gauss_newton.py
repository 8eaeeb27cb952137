"""The refinements beyond the paper: the linear position solve and the Gauss-Newton step."""

from __future__ import annotations

import numpy as np
import pytest

from linslam import se2
from linslam.cost import graph_cost
from linslam.linear.gauss_newton import (
    gauss_newton_delta,
    gauss_newton_step,
    refine_positions_linear,
)
from linslam.se2 import right_jacobian
from tests.linslam.linear.builders import grid_with_loops, tree_with_chords


def correlated_information(rng: np.random.Generator, m: int) -> np.ndarray:
    X = rng.normal(size=(m, 3, 3)) * np.array([0.1, 0.1, 0.03])[:, None]
    cov = X @ X.transpose(0, 2, 1) + np.diag([1e-3, 1e-3, 1e-4])
    return np.linalg.inv(cov)


def test_right_jacobian_by_finite_differences():
    rng = np.random.default_rng(0)
    xi = np.concatenate([rng.normal(size=(20, 3)), [[0.3, -0.2, 1e-6], [1.0, 2.0, 0.0]]])
    J = right_jacobian(xi)
    h = 1e-6
    for a in range(3):
        d = np.zeros(3)
        d[a] = h
        # Exp(xi + d) = Exp(xi) Exp(Jr d)  =>  Jr[:, a] = Log(Exp(xi)^-1 Exp(xi + d)) / h
        col = se2.log(se2.between(se2.exp(xi), se2.exp(xi + d))) / h
        assert np.allclose(col, J[:, :, a], atol=1e-5)


def test_right_jacobian_inverse_is_gtsams_logmap_derivative():
    gtsam = pytest.importorskip("gtsam")
    # (away from omega = 0, where GTSAM switches to a first-order formula that drops the
    # +-omega/2 terms; the finite-difference test above covers that region)
    rng = np.random.default_rng(1)
    xi = np.concatenate([rng.normal(size=(10, 3)), [[0.5, 0.1, 1e-3]]])
    Jinv = np.linalg.inv(right_jacobian(xi))
    for k in range(len(xi)):
        assert np.allclose(Jinv[k], gtsam.Pose2.LogmapDerivative(xi[k]), atol=1e-9)


def test_linear_refinement_is_exact_on_noise_free_data():
    rng = np.random.default_rng(2)
    g = tree_with_chords(40, 30, rng, information=correlated_information(rng, 69))
    theta = g.truth[:, 2]
    p = refine_positions_linear(g, theta, 3, complex(g.truth[3, 0], g.truth[3, 1]))
    assert np.abs(p - se2.position_complex(g.truth)).max() < 1e-10


def conditional_residuals(graph, theta, xy):
    """The refinement's whitened residuals written out directly, edge by edge: GTSAM's residual
    e = Log(z^-1 T_i^-1 T_j) at the poses (xy, theta), its translation part completed with the
    rotation part through the information's cross term."""
    out = []
    for e in range(graph.n_edges):
        i, j = graph.i[e], graph.j[e]
        z, info = graph.measurement[e], graph.information[e]
        T_i, T_j = np.array([*xy[i], theta[i]]), np.array([*xy[j], theta[j]])
        res = se2.log(se2.between(z, se2.between(T_i, T_j)))
        r = res[:2] + np.linalg.solve(info[:2, :2], info[:2, 2]) * res[2]
        out.append(np.linalg.cholesky(info[:2, :2]).T @ r)
    return np.concatenate(out)


def dense_position_solve(graph, theta, anchor):
    """The positions minimising `conditional_residuals` with the anchor at 0 (dense lstsq)."""
    n = graph.n_poses
    free = [k for k in range(n) if k != anchor]
    xy0 = np.zeros((n, 2))
    r0 = conditional_residuals(graph, theta, xy0)
    J = np.zeros((len(r0), 2 * len(free)))
    for c, (k, a) in enumerate((k, a) for k in free for a in range(2)):
        xy = xy0.copy()
        xy[k, a] = 1.0
        J[:, c] = conditional_residuals(graph, theta, xy) - r0  # the residual is affine
    x, *_ = np.linalg.lstsq(J, -r0, rcond=None)
    ref = np.zeros(n, dtype=complex)
    ref[free] = x[0::2] + 1j * x[1::2]
    return ref


def test_linear_refinement_minimises_the_conditional_objective():
    """Against a dense least-squares solve of the same objective written independently."""
    rng = np.random.default_rng(3)
    n = 15
    g = tree_with_chords(n, 12, rng, information=correlated_information(rng, 26), noise_rng=rng)
    theta = g.truth[:, 2] + rng.normal(0, 0.05, n)
    p = refine_positions_linear(g, theta, 4, 0j)
    assert np.abs(p - dense_position_solve(g, theta, 4)).max() < 1e-9


def test_linear_refinement_is_gtsams_minimum_over_the_positions():
    """With the rotations held, the positions are a stationary point of GTSAM's objective
    (central differences of `graph_cost` in each coordinate), even with large rotation
    residuals where Log's V(omega)^-1 matters."""
    rng = np.random.default_rng(4)
    n = 20
    g = tree_with_chords(n, 15, rng, information=correlated_information(rng, 34), noise_rng=rng)
    theta = g.truth[:, 2] + rng.normal(0, 0.3, n)
    p = refine_positions_linear(g, theta, 0, complex(*g.truth[0, :2]))
    poses = se2.from_complex(p, np.exp(1j * theta))
    h = 1e-6
    for k in range(1, n):
        for a in range(2):
            plus, minus = poses.copy(), poses.copy()
            plus[k, a] += h
            minus[k, a] -= h
            slope = (graph_cost(g, plus) - graph_cost(g, minus)) / (2 * h)
            assert abs(slope) < 1e-5 * (1 + graph_cost(g, poses))


def gtsam_delta(graph, poses, anchor):
    import gtsam

    fg = gtsam.NonlinearFactorGraph()
    for e in range(graph.n_edges):
        z = gtsam.Pose2(*graph.measurement[e])
        noise = gtsam.noiseModel.Gaussian.Information(graph.information[e])
        fg.add(gtsam.BetweenFactorPose2(int(graph.i[e]), int(graph.j[e]), z, noise))
    prior = gtsam.noiseModel.Isotropic.Sigma(3, 1e-9)
    fg.add(gtsam.PriorFactorPose2(anchor, gtsam.Pose2(*poses[anchor]), prior))
    values = gtsam.Values()
    for k, p in enumerate(poses):
        values.insert(k, gtsam.Pose2(*p))
    delta = fg.linearize(values).optimize()
    return np.array([delta.at(k) for k in range(len(poses))]), fg, values


def test_gauss_newton_step_is_gtsams():
    pytest.importorskip("gtsam")
    rng = np.random.default_rng(4)
    g = grid_with_loops(4, 5, noise_rng=rng)
    g = g.replace(information=correlated_information(rng, g.n_edges))
    start = se2.compose(g.truth, se2.exp(rng.normal(0, [0.1, 0.1, 0.05], (g.n_poses, 3))))
    start[0] = g.truth[0]
    ours = gauss_newton_delta(g, start, 0)
    ref, fg, values = gtsam_delta(g, start, 0)
    assert np.abs(ours - ref).max() < 1e-7
    assert graph_cost(g, start) == pytest.approx(fg.error(values), rel=1e-9)
    new, before, after, alpha = gauss_newton_step(g, start, 0)
    assert after < before and alpha == 1.0
    assert np.all(new[0] == start[0])
    assert after == pytest.approx(graph_cost(g, new))


def test_gauss_newton_step_is_halved_until_the_cost_drops():
    rng = np.random.default_rng(5)
    g = grid_with_loops(4, 5, noise_rng=rng)
    # rotations far off: the full step overshoots
    start = se2.compose(g.truth, se2.exp(rng.normal(0, [0.5, 0.5, 0.8], (g.n_poses, 3))))
    start[0] = g.truth[0]
    delta = gauss_newton_delta(g, start, 0)
    full = graph_cost(g, se2.compose(start, se2.exp(delta)))
    new, before, after, alpha = gauss_newton_step(g, start, 0)
    assert before == pytest.approx(graph_cost(g, start))
    if full < before:
        assert alpha == 1.0
    else:
        assert 0 < alpha < 1 and after < before
        assert np.allclose(new, se2.compose(start, se2.exp(alpha * delta)))


def test_the_written_out_normal_blocks_equal_the_batched_products():
    from linslam.linear.gauss_newton import (
        difference_normal_upper,
        edge_normal_blocks,
        edge_normal_upper,
    )
    from linslam.linear.structure import upper_flat

    rng = np.random.default_rng(12)
    m = 50
    B = rng.normal(size=(m, 2, 2))
    W = B @ np.swapaxes(B, 1, 2) + np.eye(2)
    A = rng.normal(size=(m, 2, 2))
    full = edge_normal_blocks(-A, A, W).reshape(m, -1)[:, upper_flat(2)]
    np.testing.assert_allclose(difference_normal_upper(A, W), full, rtol=1e-12,
                               atol=1e-12 * np.abs(full).max())
    Ai, Aj = rng.normal(size=(m, 3, 3)), rng.normal(size=(m, 3, 3))
    W3 = np.tile(np.diag([2.0, 3.0, 5.0]), (m, 1, 1))
    J = np.concatenate([Ai, Aj], axis=2)
    ref = np.einsum("mar,mab,mbc->mrc", J, W3, J).reshape(m, -1)[:, upper_flat(3)]
    np.testing.assert_allclose(edge_normal_upper(Ai, Aj, W3), ref, rtol=1e-12,
                               atol=1e-12 * np.abs(ref).max())


def test_the_pose_normal_triangles_equal_the_batched_products_on_se2_jacobians():
    from linslam.linear.gauss_newton import edge_normal_upper, pose_normal_upper

    rng = np.random.default_rng(13)
    n, m = 30, 80
    poses = np.column_stack([rng.normal(0, 5, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    i, j = rng.integers(0, n, m), rng.integers(0, n, m)
    z = np.column_stack([rng.normal(0, 2, (m, 2)), rng.uniform(-np.pi, np.pi, m)])
    z[:5, 2] = 1e-6  # the small-angle branch of the Jacobians
    _, Ai, Aj = se2.residual_jacobians_at(poses, i, j, z)
    B = rng.normal(size=(m, 3, 3))
    W = B @ np.swapaxes(B, 1, 2) + np.eye(3)  # full, correlated information
    ref = edge_normal_upper(Ai, Aj, W)
    got = pose_normal_upper(Ai, Aj, W)
    assert got.shape == ref.shape and got.flags.c_contiguous
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


def test_the_gauss_newton_system_carries_gtsams_objective_at_its_linearisation_point():
    from linslam.linear.gauss_newton import gauss_newton_system

    rng = np.random.default_rng(6)
    g = grid_with_loops(4, 5, noise_rng=rng)
    g = g.replace(information=correlated_information(rng, g.n_edges))
    start = se2.compose(g.truth, se2.exp(rng.normal(0, [0.1, 0.1, 0.05], (g.n_poses, 3))))
    system = gauss_newton_system(g, start, 0)
    # the same residuals the step linearises: graph_cost's figure, bit for bit
    assert system.cost == graph_cost(g, start)
    # and the step's "before" is that figure, as when computed afresh
    _, before, _, _ = gauss_newton_step(g, start, 0)
    assert before == graph_cost(g, start)
