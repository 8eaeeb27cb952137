"""Procedure 7: the quartic J(rho), its cubic, and the chosen scale."""

from __future__ import annotations

import numpy as np
import pytest

from linslam.linear.config import LinearConfig
from linslam.linear.equations import node_positions
from linslam.linear.scale import choose_scale, quartic_of_distances, scale_polynomial
from tests.linslam.linear.builders import tree_with_chords


def J_direct(graph, v0, v1, L, rho, terms="J1+J2"):
    """J(rho) evaluated from its definition."""
    v = v0 + rho * v1
    p = node_positions(v)
    J1 = np.sum((np.abs(p - v[0::2]) ** 2 - L**2) ** 2 + (np.abs(p - v[1::2]) ** 2 - L**2) ** 2)
    t2 = graph.measurement[:, 0] ** 2 + graph.measurement[:, 1] ** 2
    J2 = np.sum((np.abs(p[graph.i] - p[graph.j]) ** 2 - t2) ** 2)
    return {"J1+J2": J1 + J2, "J1": J1, "J2": J2}[terms]


def noisy_solution(seed: int, L: float = 1.0):
    """Virtual points v0 + rho v1 of a noisy graph's anchored solve (v0 made non-zero)."""
    from linslam.linear.backend import solve_anchored
    from linslam.linear.equations import build_edge_equations

    rng = np.random.default_rng(seed)
    g = tree_with_chords(30, 25, rng, noise_rng=rng)
    sol = solve_anchored(build_edge_equations(g, L), 0, L)
    v0 = 0.05 * (rng.normal(size=len(sol.virtual1)) + 1j * rng.normal(size=len(sol.virtual1)))
    return g, v0, sol.virtual1


@pytest.mark.parametrize("terms", ["J1+J2", "J1", "J2"])
@pytest.mark.parametrize("L", [1.0, 3.0])
@pytest.mark.parametrize("homogeneous", [False, True])
def test_quartic_coefficients_reproduce_J(terms, L, homogeneous):
    g, v0, v1 = noisy_solution(0, L)
    if homogeneous:  # the even polynomial's own path
        v0 = np.zeros_like(v0)
    coeffs = scale_polynomial(g, v0, v1, L, terms)
    if homogeneous:
        assert coeffs[1] == 0 and coeffs[3] == 0
    for rho in (-1.3, 0.0, 0.4, 1.0, 2.7):
        direct = J_direct(g, v0, v1, L, rho, terms)
        assert np.polyval(coeffs, rho) == pytest.approx(direct, rel=1e-10)


@pytest.mark.parametrize("terms", ["J1+J2", "J1", "J2"])
@pytest.mark.parametrize("homogeneous", [True, False])
def test_cubic_root_is_the_brute_force_minimum(terms, homogeneous):
    g, v0, v1 = noisy_solution(1)
    if homogeneous:
        v0 = np.zeros_like(v0)
    choice = choose_scale(scale_polynomial(g, v0, v1, 1.0, terms))
    grid = np.linspace(0.01, 4.0, 400001)
    J_grid = np.polyval(choice.coefficients, grid)
    best = grid[np.argmin(J_grid)]
    assert abs(choice.rho - best) <= 2 * (grid[1] - grid[0])
    # and the grid agrees with J from its definition near the optimum
    at_grid = J_direct(g, v0, v1, 1.0, best, terms)
    assert J_direct(g, v0, v1, 1.0, choice.rho, terms) <= at_grid + 1e-9
    # every real root is reported with J and J'' at it; the chosen one is a minimum
    k = int(np.argmin(np.abs(choice.roots.real - choice.rho)))
    assert choice.is_real[k] and choice.second_derivative[k] > 0
    assert np.all(np.isfinite(choice.J_at_roots[choice.is_real]))
    assert np.all(np.isnan(choice.J_at_roots[~choice.is_real]))


def test_homogeneous_J_is_even_and_the_positive_root_is_taken():
    g, _, v1 = noisy_solution(2)
    coeffs = scale_polynomial(g, np.zeros_like(v1), v1, 1.0)
    assert abs(coeffs[1]) < 1e-12 * abs(coeffs[0]) and abs(coeffs[3]) < 1e-12 * abs(coeffs[0])
    choice = choose_scale(coeffs)
    assert choice.rho > 0
    real = np.sort(choice.roots.real[choice.is_real])
    assert len(real) == 3 and np.allclose(real, [-choice.rho, 0.0, choice.rho], atol=1e-9)


def test_both_J1_terms_of_a_node_are_equal():
    """p_i is defined so that |p_i - p_ix| = |p_i - p_iy| for any virtual points."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=20) + 1j * rng.normal(size=20)
    b = rng.normal(size=20) + 1j * rng.normal(size=20)
    pa, pb = node_positions(a), node_positions(b)
    cx = quartic_of_distances(pa - a[0::2], pb - b[0::2], np.ones(10))
    cy = quartic_of_distances(pa - a[1::2], pb - b[1::2], np.ones(10))
    assert np.allclose(cx, cy, rtol=1e-12)


def test_degenerate_polynomial_keeps_rho_one():
    choice = choose_scale(np.array([0.0, 0.0, 0.0, 0.0, 5.0]))
    assert choice.rho == 1.0 and "degenerate" in choice.message
    # a quadratic with its minimum at 2
    assert choose_scale(np.array([0.0, 0.0, 1.0, -4.0, 4.0])).rho == pytest.approx(2.0)


def test_scale_is_one_on_noise_free_graphs():
    from linslam.linear.backend import solve_linear

    g = tree_with_chords(25, 20, np.random.default_rng(4))
    for terms in ("J1+J2", "J1", "J2"):
        est = solve_linear(g, LinearConfig(scale_terms=terms))
        assert est.diagnostics["rho"] == pytest.approx(1.0, abs=1e-10)


def test_scale_terms_none_keeps_the_anchor_scale():
    """rho = 1 exactly, and (homogeneous equations) J's virtual points are rho times these."""
    from linslam.linear.backend import solve_linear

    g = tree_with_chords(30, 25, np.random.default_rng(5), noise_rng=np.random.default_rng(6))
    fixed = solve_linear(g, LinearConfig(scale_terms="none"))
    fitted = solve_linear(g, LinearConfig())
    assert fixed.diagnostics["rho"] == 1.0 and "fixed" in fixed.diagnostics["scale_message"]
    rho = fitted.diagnostics["rho"]
    assert rho != pytest.approx(1.0, abs=1e-6)
    assert np.allclose(fitted.diagnostics["virtual_x"], rho * fixed.diagnostics["virtual_x"])


@pytest.mark.parametrize("C", [-3.0, 2.0, 0.0])
def test_even_quartic_roots_in_closed_form_are_np_roots(C):
    coefficients = np.array([1.5, 0.0, C, 0.0, 7.0])
    choice = choose_scale(coefficients)
    ref = np.roots(np.polyder(coefficients))
    got = np.sort_complex(choice.roots)
    np.testing.assert_allclose(got, np.sort_complex(ref.astype(complex)), atol=1e-7)
    if C < 0:  # minima at +-sqrt(-C / 2A): the positive one is taken
        assert choice.rho == pytest.approx(np.sqrt(-C / 3.0), rel=1e-14)


def test_a_non_finite_polynomial_is_refused_by_name():
    from linslam.errors import SolverError

    with pytest.raises(SolverError, match="J\\(rho\\) is not finite"):
        choose_scale(np.array([1.0, 0.0, -np.inf, 0.0, np.inf]))


@pytest.mark.parametrize("scalar", [True, False])
def test_the_homogeneous_quartic_is_the_general_one_with_alpha_zero(scalar):
    """alpha None (a closed form for a common target) against alpha = 0 in the general sums,
    and both against sum_k (rho^2 |beta_k|^2 - t_k)^2 at a few rho."""
    rng = np.random.default_rng(8)
    beta = rng.normal(size=40) + 1j * rng.normal(size=40)
    target = 2.5 if scalar else rng.uniform(0.5, 3.0, size=40)
    even = quartic_of_distances(None, beta, target)
    general = quartic_of_distances(np.zeros(40, dtype=complex), beta, target)
    np.testing.assert_allclose(even, general, rtol=1e-13, atol=1e-12)
    for rho in (0.3, 1.0, 1.7):
        direct = np.sum((rho**2 * np.abs(beta) ** 2 - target) ** 2)
        assert np.polyval(even, rho) == pytest.approx(direct, rel=1e-12)
