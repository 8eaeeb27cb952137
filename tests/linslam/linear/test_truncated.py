"""Truncated Gauss-Newton steps by preconditioned conjugate gradients."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp

from linslam import se2
from linslam.cost import graph_cost
from linslam.linear.backend import solve_linear
from linslam.linear.config import LinearConfig, best_preset
from linslam.linear.gauss_newton import (
    assemble_normal,
    gauss_newton_delta,
    gauss_newton_step,
    position_system,
)
from linslam.linear.gps import gps_equations
from linslam.linear.laplacian import translation_laplacian
from linslam.linear.truncated import (
    conjugate_gradients,
    factor_preconditioner,
    laplacian_preconditioner,
    pcg_delta,
)
from linslam.metrics import trajectory_error
from tests.linslam.linear.builders import tree_with_chords
from tests.linslam.linear.test_gauss_newton import correlated_information
from tests.linslam.linear.test_gps import with_gps


def noisy_start(seed: int = 0, n: int = 30, chords: int = 25):
    """A noisy graph with correlated (anisotropic) information and a perturbed start."""
    rng = np.random.default_rng(seed)
    m = n - 1 + chords
    g = tree_with_chords(n, chords, rng, information=correlated_information(rng, m),
                         noise_rng=rng)
    start = g.truth + rng.normal(0.0, [0.05, 0.05, 0.02], (n, 3))
    return g, start


def test_conjugate_gradients_solve_a_dense_system():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(40, 40))
    A = X @ X.T + 40 * np.eye(40)
    b = rng.normal(size=40)
    d = np.diag(A)
    x, count, residual = conjugate_gradients(sp.csr_matrix(A), b, lambda r: r / d, 200, 1e-13)
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-10)
    assert count <= 40 and residual <= 1e-13
    # truncated: exactly the requested iterations, and the residual it reports is the true one
    x3, count3, residual3 = conjugate_gradients(sp.csr_matrix(A), b, lambda r: r / d, 3)
    assert count3 == 3
    assert residual3 == pytest.approx(np.linalg.norm(b - A @ x3) / np.linalg.norm(b), rel=1e-9)
    assert conjugate_gradients(sp.csr_matrix(A), np.zeros(40), lambda r: r, 5)[1:] == (0, 0.0)


@pytest.mark.parametrize("preconditioner", ["laplacian", "factor"])
def test_many_iterations_give_the_exact_gauss_newton_step(preconditioner):
    g, start = noisy_start()
    anchor = 3
    _, factored = position_system(g, start[:, 2], anchor, complex(*start[anchor, :2]))
    assert factored is not None  # anisotropic information: the 2n system is factored
    precondition = (laplacian_preconditioner(translation_laplacian(g, anchor))
                    if preconditioner == "laplacian" else factor_preconditioner(factored))
    exact = gauss_newton_delta(g, start, anchor)
    step = pcg_delta(g, start, anchor, precondition, 1000)
    np.testing.assert_allclose(step.delta, exact, atol=1e-9 * np.abs(exact).max())
    assert np.all(step.delta[anchor] == 0.0)
    assert step.relative_residual < 1e-9


def test_a_truncated_step_is_a_descent_direction_whose_model_decreases():
    g, start = noisy_start(1, 60, 60)
    anchor = 0
    precondition = laplacian_preconditioner(translation_laplacian(g, anchor))
    e, Ai, Aj = se2.residual_jacobians(start[g.i], start[g.j], g.measurement)
    H, grad = assemble_normal(g.i, g.j, Ai, Aj, g.information, e, g.n_poses)
    H = H.toarray()

    def model(delta):  # the Gauss-Newton model's change, 0.5 x^T H x + g^T x
        x = delta.reshape(-1)
        return 0.5 * x @ H @ x + grad @ x

    values = []
    for k in (1, 2, 3, 5, 8):
        step = pcg_delta(g, start, anchor, precondition, k)
        assert step.iterations == k
        assert grad @ step.delta.reshape(-1) < 0
        values.append(model(step.delta))
    assert all(b <= a + 1e-12 * abs(a) for a, b in zip(values, values[1:], strict=False))
    new, before, after, alpha = gauss_newton_step(
        g, start, anchor, delta_at=lambda T: pcg_delta(g, T, anchor, precondition, 3).delta
    )
    assert after < before and alpha > 0
    assert after == pytest.approx(graph_cost(g, new), rel=1e-12)


def test_the_gps_rows_enter_the_truncated_step():
    rng = np.random.default_rng(12)
    g = with_gps(tree_with_chords(30, 20, rng, noise_rng=rng), 30.0, 120.0, every=4)
    rows = gps_equations(g, LinearConfig(gps_mode="absolute")).rows
    assert rows is not None
    start = g.truth + rng.normal(0.0, [0.05, 0.05, 0.02], (g.n_poses, 3))
    _, factored = position_system(g, start[:, 2], None, 0j, extra=rows)
    assert factored is not None
    exact = gauss_newton_delta(g, start, None, extra=rows)
    step = pcg_delta(g, start, None, factor_preconditioner(factored), 1000, extra=rows)
    np.testing.assert_allclose(step.delta, exact, atol=1e-8 * np.abs(exact).max())


def test_linear_best_with_pcg_recovers_noise_free_graphs_exactly():
    rng = np.random.default_rng(5)
    g = tree_with_chords(40, 40, rng, information=correlated_information(rng, 79))
    cfg = dataclasses.replace(best_preset(), gauss_newton_solver="pcg", gauss_newton_steps=2)
    est = solve_linear(g, cfg)
    assert est.cost is not None and est.cost < 1e-16
    assert trajectory_error(est.poses, g.truth).ate_rmse < 1e-9
    assert len(est.diagnostics["gn_cg_iterations"]) == len(est.diagnostics["gn_steps"])


def test_pcg_is_deterministic_and_close_to_the_exact_steps_on_a_noisy_graph():
    g, _ = noisy_start(2, 80, 80)
    exact = solve_linear(g, dataclasses.replace(best_preset(), gauss_newton_steps=3))
    cfg = dataclasses.replace(best_preset(), gauss_newton_solver="pcg", gauss_newton_steps=3,
                              gauss_newton_cg_iterations=40)
    a, b = solve_linear(g, cfg), solve_linear(g, cfg)
    np.testing.assert_array_equal(a.poses, b.poses)
    assert a.cost is not None and exact.cost is not None
    assert a.cost == pytest.approx(exact.cost, rel=1e-6)


def test_pcg_knobs_are_checked():
    with pytest.raises(ValueError, match="gauss_newton_cg_iterations"):
        dataclasses.replace(best_preset(), gauss_newton_cg_iterations=0)
    with pytest.raises(ValueError, match="gauss_newton_solver"):
        dataclasses.replace(best_preset(), gauss_newton_solver="qr")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="gauss_newton_update"):
        dataclasses.replace(best_preset(), gauss_newton_update="both")  # type: ignore[arg-type]
