"""Sigma_1: covariances, and the propagated variance against Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest

from linslam import se2
from linslam.linear.equations import local_virtual_points, triangle_coefficients
from linslam.linear.variance import covariances, equation_variances, point_variances


def random_information(rng: np.random.Generator, m: int) -> np.ndarray:
    X = rng.normal(size=(m, 3, 3))
    return X @ X.transpose(0, 2, 1) + 0.3 * np.eye(3)


def test_covariances_invert_the_information():
    info = random_information(np.random.default_rng(0), 200)
    assert np.allclose(covariances(info) @ info, np.eye(3), atol=1e-10)


@pytest.mark.parametrize("form", ["paper", "division_free"])
@pytest.mark.parametrize("L", [1.0, 4.0])
def test_propagated_variance_matches_monte_carlo(form, L):
    """E|r|^2 of each equation at the true points under z <- z Exp(delta), delta ~ N(0, C)."""
    rng = np.random.default_rng(1)
    z_true = np.array([[1.2, -0.4, 0.8], [0.3, 2.0, -2.5], [-1.0, 0.2, 3.0]])
    # correlated, and small against |z_ix - z_k| >= 0.6: first order is what is claimed (at
    # 5x this noise the paper form's Moebius map adds a visible second-order term)
    A = rng.normal(size=(3, 3)) * 0.01
    cov = A @ A.T + 4e-6 * np.eye(3)
    info = np.linalg.inv(cov)
    _, zx, zy = local_virtual_points(z_true, L)
    cx = triangle_coefficients(zx, L, form, 1e-9)
    cy = triangle_coefficients(zy, L, form, 1e-9)
    var_x, var_y = equation_variances("propagated", np.tile(info, (3, 1, 1)), L, cx[4], cy[4])
    # true virtual points in frame i: i_x = L, i_y = iL, k = z_k(true)
    samples = 40000
    delta = rng.multivariate_normal(np.zeros(3), cov, size=samples)
    for e in range(3):
        noisy = se2.compose(np.tile(z_true[e], (samples, 1)), se2.exp(delta))
        _, nzx, nzy = local_virtual_points(noisy, L)
        for z_k_noisy, z_k, var in ((nzx, zx[e], var_x[e]), (nzy, zy[e], var_y[e])):
            c_ix, c_iy, c_k, _, _ = triangle_coefficients(z_k_noisy, L, form, 1e-9)
            r = c_ix * L + c_iy * 1j * L + c_k * z_k
            empirical = np.mean(np.abs(r) ** 2)
            assert empirical == pytest.approx(var, rel=0.05)


def test_point_variances_closed_form():
    rng = np.random.default_rng(2)
    info = random_information(rng, 50)
    cov = covariances(info)
    L = 2.0
    vx, vy = point_variances(cov, L)
    Jx = np.array([[1, 0, 0], [0, 1, L]])  # dz_jx = R (dt + (0, L) dtheta)
    Jy = np.array([[1, 0, -L], [0, 1, 0]])  # dz_jy = R (dt + (-L, 0) dtheta)
    assert np.allclose(vx, np.trace(Jx @ cov @ Jx.T, axis1=1, axis2=2))
    assert np.allclose(vy, np.trace(Jy @ cov @ Jy.T, axis1=1, axis2=2))


def test_scalar_modes():
    rng = np.random.default_rng(3)
    info = random_information(rng, 20)
    cov = np.linalg.inv(info)
    g = np.ones(20)
    p = equation_variances("paper", info, 1.0, g, g)
    assert np.allclose(p[0], np.trace(cov, axis1=1, axis2=2) / 3) and np.allclose(p[0], p[1])
    t = equation_variances("translation", info, 1.0, g, g)
    assert np.allclose(t[0], (cov[:, 0, 0] + cov[:, 1, 1]) / 2)
    u = equation_variances("unit", info, 1.0, g, g)
    assert np.all(u[0] == 1) and np.all(u[1] == 1)
    with pytest.raises(ValueError):
        equation_variances("bogus", info, 1.0, g, g)  # type: ignore[arg-type]
