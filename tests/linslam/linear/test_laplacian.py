"""The isotropic translation Laplacian and the exact position solve it gives."""

from __future__ import annotations

import numpy as np
import pytest

from linslam import se2
from linslam.linear.gauss_newton import position_system
from linslam.linear.laplacian import is_isotropic, translation_laplacian, translation_weights
from tests.linslam.linear.builders import tree_with_chords
from tests.linslam.linear.test_gauss_newton import dense_position_solve


def isotropic_information(rng: np.random.Generator, m: int) -> np.ndarray:
    """w I in translation, a random rotation weight, no cross terms: city10000's form."""
    info = np.zeros((m, 3, 3))
    w = rng.uniform(10.0, 200.0, m)
    info[:, 0, 0] = info[:, 1, 1] = w
    info[:, 2, 2] = rng.uniform(50.0, 500.0, m)
    return info


def test_the_laplacian_is_the_weighted_graph_laplacian():
    rng = np.random.default_rng(0)
    g = tree_with_chords(25, 15, rng, information=isotropic_information(rng, 39))
    lap = translation_laplacian(g, 4, "cholmod")
    L = np.zeros((g.n_poses, g.n_poses))
    for e in range(g.n_edges):  # the textbook definition, edge by edge
        a, b, w = g.i[e], g.j[e], g.information[e, 0, 0]
        L[a, a] += w
        L[b, b] += w
        L[a, b] -= w
        L[b, a] -= w
    keep = np.arange(g.n_poses) != 4
    rhs = rng.normal(size=(g.n_poses, 2))
    rhs[4] = 0.0
    x = lap.pattern.expand(lap.solve(lap.pattern.gather(rhs)))
    np.testing.assert_allclose(x[keep], np.linalg.solve(L[keep][:, keep], rhs[keep]), rtol=1e-9)
    assert np.all(x[4] == 0.0)


def test_isotropy_is_detected_to_rounding():
    rng = np.random.default_rng(1)
    info = isotropic_information(rng, 10)
    assert is_isotropic(info)
    info[3, 0, 0] *= 1 + 1e-9
    assert not is_isotropic(info)
    info = isotropic_information(rng, 10)
    info[2, 0, 1] = info[2, 1, 0] = 1e-3
    assert not is_isotropic(info)
    np.testing.assert_allclose(translation_weights(info), info[:, 0, 0])


@pytest.mark.parametrize("solver", ["cholmod", "scipy"])
def test_isotropic_position_solve_is_the_dense_least_squares_solution(solver):
    if solver == "cholmod":
        pytest.importorskip("sksparse")
    rng = np.random.default_rng(2)
    info = isotropic_information(rng, 39)
    info[:, 0, 2] = info[:, 2, 0] = rng.uniform(-5.0, 5.0, 39)  # I_tr shifts the target
    g = tree_with_chords(20, 20, rng, information=info, noise_rng=rng)
    theta = g.truth[:, 2] + rng.normal(0.0, 0.2, g.n_poses)  # V(omega)^-1 far from I
    p_lap, factored = position_system(g, theta, 7, 0j, solver)
    assert factored is None  # solved by the Laplacian, no 2n system
    ref = dense_position_solve(g, theta, 7)
    np.testing.assert_allclose(p_lap, ref, atol=1e-9 * np.abs(ref).max())


def test_anisotropic_information_takes_the_general_solve():
    rng = np.random.default_rng(3)
    g = tree_with_chords(20, 10, rng)
    info = g.information.copy()
    info[:, 1, 1] *= 3.0
    g = g.replace(information=info)
    p, factored = position_system(g, g.truth[:, 2], 0, complex(*g.truth[0, :2]))
    assert factored is not None
    assert np.abs(p - se2.position_complex(g.truth)).max() < 1e-10  # noise-free: exact
