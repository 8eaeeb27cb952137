"""The heading solve: the rotation measurements' exact minimiser in the recovered basin."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from linslam import se2
from linslam.cost import graph_cost
from linslam.linear.backend import solve_linear
from linslam.linear.config import LinearConfig, best_preset
from linslam.linear.headings import heading_solve, heading_weights
from linslam.linear.sparse_solve import cholmod_available
from tests.linslam.linear.builders import grid_with_loops, tree_with_chords

SOLVERS = ["scipy", pytest.param("cholmod", marks=pytest.mark.skipif(
    not cholmod_available(), reason="scikit-sparse not installed"))]


def correlated_information(rng: np.random.Generator, m: int) -> np.ndarray:
    """Random positive definite 3x3 information matrices with heading-translation terms."""
    G = rng.normal(size=(m, 3, 3))
    return np.einsum("mab,mcb->mac", G, G) + np.diag([20.0, 20.0, 200.0])


def rotation_cost(g, theta):
    r = se2.wrap_angle(theta[g.j] - theta[g.i] - g.measurement[:, 2])
    return float(np.sum(heading_weights(g.information) * r**2))


def test_heading_weights_are_the_marginal_heading_information():
    rng = np.random.default_rng(0)
    info = correlated_information(rng, 6)
    for e in range(6):  # the Schur complement, written out
        I = info[e]
        marginal = I[2, 2] - I[2, :2] @ np.linalg.solve(I[:2, :2], I[:2, 2])
        assert heading_weights(info)[e] == pytest.approx(marginal, rel=1e-12)
    diagonal = np.tile(np.diag([5.0, 7.0, 300.0]), (3, 1, 1))
    np.testing.assert_allclose(heading_weights(diagonal), 300.0, rtol=1e-14)


@pytest.mark.parametrize("solver", SOLVERS)
def test_noise_free_headings_are_recovered_exactly_from_perturbed_ones(solver):
    rng = np.random.default_rng(1)
    g = grid_with_loops(5, 6)
    truth = g.truth[:, 2]
    theta = truth + rng.uniform(-0.3, 0.3, g.n_poses) + 2 * np.pi * rng.integers(-2, 3, g.n_poses)
    theta[0] = truth[0]
    got = heading_solve(g, theta, 0, solver)
    np.testing.assert_allclose(se2.wrap_angle(got - truth), 0.0, atol=1e-10)
    assert got[0] == theta[0]


@pytest.mark.parametrize("solver", SOLVERS)
def test_heading_solve_is_the_dense_least_squares_solution(solver):
    """Against a scalar transcription: one row per edge, d_j - d_i = -r_e, weight w_e."""
    rng = np.random.default_rng(2)
    g = tree_with_chords(30, 20, rng, information=correlated_information(rng, 49),
                         noise_rng=rng)
    theta = g.truth[:, 2] + rng.normal(0.0, 0.2, g.n_poses)
    held = 7
    rows, rhs = np.zeros((g.n_edges, g.n_poses)), np.zeros(g.n_edges)
    for e in range(g.n_edges):
        a, b = g.i[e], g.j[e]
        C = np.linalg.inv(g.information[e])
        s = 1.0 / np.sqrt(C[2, 2])
        residual = (theta[b] - theta[a] - g.measurement[e, 2] + np.pi) % (2 * np.pi) - np.pi
        rows[e, a], rows[e, b], rhs[e] = -s, s, -s * residual
    free = np.arange(g.n_poses) != held
    step = np.zeros(g.n_poses)
    step[free] = np.linalg.lstsq(rows[:, free], rhs, rcond=None)[0]
    np.testing.assert_allclose(heading_solve(g, theta, held, solver), theta + step,
                               rtol=0, atol=1e-10)


def test_heading_solve_follows_the_inputs_multiples_of_two_pi_and_lowers_the_rotation_cost():
    rng = np.random.default_rng(3)
    g = tree_with_chords(40, 30, rng, noise_rng=rng)
    theta = g.truth[:, 2] + rng.normal(0.0, 0.3, g.n_poses)
    turns = 2 * np.pi * rng.integers(-3, 4, g.n_poses)
    turns[5] = 0.0
    base = heading_solve(g, theta, 5)
    np.testing.assert_allclose(heading_solve(g, theta + turns, 5), base + turns, atol=1e-9)
    assert rotation_cost(g, base) < rotation_cost(g, theta)
    again = heading_solve(g, base, 5)  # a minimiser: the solve leaves it where it is
    np.testing.assert_allclose(again, base, atol=1e-10)


def test_the_back_end_with_heading_solve_recovers_a_noise_free_graph():
    g = grid_with_loops(6, 6)
    for config in (dataclasses.replace(best_preset(), heading_solve=True),
                   LinearConfig(position_refinement="linear", heading_solve=True)):
        est = solve_linear(g, config)
        assert graph_cost(g, est.poses) < 1e-16
        np.testing.assert_allclose(se2.between(g.truth[[0]], g.truth)[:, :2],
                                   se2.between(est.poses[[0]], est.poses)[:, :2], atol=1e-8)


def test_heading_solve_is_ignored_without_a_position_refinement():
    rng = np.random.default_rng(4)
    g = tree_with_chords(30, 20, rng, noise_rng=rng)
    plain = solve_linear(g, LinearConfig())
    est = solve_linear(g, LinearConfig(heading_solve=True))
    np.testing.assert_array_equal(est.poses, plain.poses)
