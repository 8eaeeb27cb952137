"""Procedure 9: exact rotations from noise-free data, proper rotations from degenerate sets."""

from __future__ import annotations

import numpy as np
import pytest

from linslam import se2
from linslam.linear.rotations import (
    closed_form_angles,
    correspondences,
    kabsch_angles,
    kabsch_rotations,
    registration_matrices,
    rotations_direct,
    rotations_svd,
)
from tests.linslam.linear.builders import grid_with_loops, tree_with_chords


def truth_inputs(poses: np.ndarray, L: float):
    p = se2.position_complex(poses)
    r = np.exp(1j * poses[:, 2])
    return p, p + L * r, p + 1j * L * r


@pytest.mark.parametrize("L", [1.0, 5.0])
def test_exact_rotations_from_noise_free_data(L):
    rng = np.random.default_rng(0)
    for g in (tree_with_chords(40, 30, rng), grid_with_loops(4, 6)):
        p, px, py = truth_inputs(g.truth, L)
        theta = rotations_svd(g, p, px, py, L)
        assert np.abs(se2.wrap_angle(theta - g.truth[:, 2])).max() < 1e-12
        assert np.abs(se2.wrap_angle(rotations_direct(p, px) - g.truth[:, 2])).max() < 1e-12
        # under a global similarity (the linear solve's gauge) the rotation is offset only
        s = 2.5 * np.exp(0.7j)
        theta_s = rotations_svd(g, s * p + 3, s * px + 3, s * py + 3, L)
        assert np.abs(se2.wrap_angle(theta_s - g.truth[:, 2] - 0.7)).max() < 1e-12


def test_closed_form_matches_the_papers_svd_registration_on_noisy_data():
    rng = np.random.default_rng(1)
    g = tree_with_chords(60, 50, rng)
    p, px, py = truth_inputs(g.truth, 1.0)
    noise = lambda: 0.2 * (rng.normal(size=60) + 1j * rng.normal(size=60))  # noqa: E731
    p, px, py = p + noise(), px + noise(), py + noise()
    node, P, Q = correspondences(g, p, px, py, 1.0)
    ref = closed_form_angles(node, P, Q, g.n_poses)
    kabsch = kabsch_angles(node, P, Q, g.n_poses)
    assert np.abs(se2.wrap_angle(kabsch - ref)).max() < 1e-10
    assert np.abs(se2.wrap_angle(rotations_svd(g, p, px, py, 1.0) - kabsch)).max() < 1e-10
    # and the result minimises sum |e^{-i theta} P - Q|^2 over a grid of angles
    phis = np.linspace(-np.pi, np.pi, 20001)
    for k in range(5):
        sel = node == k
        cost = np.abs(np.exp(-1j * phis)[:, None] * P[sel][None] - Q[sel][None]) ** 2
        best = phis[np.argmin(cost.sum(axis=1))]
        assert abs(se2.wrap_angle(ref[k] - best)) < 2 * (phis[1] - phis[0])


def score(H: np.ndarray, phi):
    """tr(R(phi) H) = sum_k (R p_k) . q_k for H = sum_k p_k q_k^T: what Kabsch maximises."""
    return np.cos(phi) * (H[0, 0] + H[1, 1]) + np.sin(phi) * (H[0, 1] - H[1, 0])


def brute_force_rotation(H: np.ndarray) -> float:
    """The angle phi maximising `score` over a fine grid."""
    phis = np.linspace(-np.pi, np.pi, 200001)
    return float(phis[np.argmax(score(H, phis))])


def test_degenerate_point_sets_give_proper_rotations():
    rng = np.random.default_rng(2)
    Hs = []
    for _ in range(50):
        # collinear P and Q (rank-1 H), and mirrored sets that make V U^T a reflection
        d = rng.normal(size=2)
        P = np.outer(rng.normal(size=4), d)
        turn = se2.to_matrix([0, 0, rng.uniform(-3, 3)])[:2, :2]
        Q = P @ np.array([[1.0, 0.0], [0.0, -1.0]]) @ turn
        Hs.append(P.T @ Q)
        P2 = rng.normal(size=(5, 2))
        Q2 = P2 @ np.array([[-1.0, 0.0], [0.0, 1.0]])
        Hs.append(P2.T @ Q2)
    H = np.array(Hs)
    R = kabsch_rotations(H)
    assert np.allclose(np.linalg.det(R), 1.0, atol=1e-12)
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(2), atol=1e-12)
    # without the fix, many of these would be reflections
    U, _, Vt = np.linalg.svd(H)
    assert np.mean(np.linalg.det(np.swapaxes(Vt, 1, 2) @ np.swapaxes(U, 1, 2)) < 0) > 0.3
    # and the proper rotation is the best one: R maximises tr(R H)... as the brute force does
    for k in range(0, 100, 7):
        phi = np.arctan2(R[k, 1, 0], R[k, 0, 0])
        best = brute_force_rotation(H[k])
        assert score(H[k], phi) >= score(H[k], best) - 1e-9 * np.abs(H[k]).sum()


def test_registration_matrix_is_the_sum_of_outer_products():
    rng = np.random.default_rng(3)
    node = rng.integers(0, 4, 30)
    P = rng.normal(size=30) + 1j * rng.normal(size=30)
    Q = rng.normal(size=30) + 1j * rng.normal(size=30)
    H = registration_matrices(node, P, Q, 4)
    for k in range(4):
        Pk = np.stack([P[node == k].real, P[node == k].imag])
        Qk = np.stack([Q[node == k].real, Q[node == k].imag])
        assert np.allclose(H[k], Pk @ Qk.T)
