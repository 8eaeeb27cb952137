"""Noise models: the information written matches the noise drawn, and the residual convention."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from datasets.noise import (
    NoiseModel,
    draw_with_scale,
    information_for,
    perturb,
    variance_factor,
    whitened,
)
from linslam import se2
from linslam.errors import InputError

COV = np.array([[4e-4, 1e-4, 2e-5], [1e-4, 9e-4, -3e-5], [2e-5, -3e-5, 1e-4]])


def _within_sampling_error(sample_cov: np.ndarray, cov: np.ndarray, m: int, k: float = 5.0):
    """Each entry of a Gaussian sample covariance has variance (S_ii S_jj + S_ij^2) / m."""
    d = np.diag(cov)
    se = np.sqrt((np.outer(d, d) + cov**2) / m)
    assert np.all(np.abs(sample_cov - cov) < k * se), (sample_cov - cov) / se


def test_from_sigmas_is_diagonal_and_information_inverts_it():
    model = NoiseModel.from_sigmas(0.1, 0.2, 0.05)
    np.testing.assert_allclose(model.covariance_matrix(), np.diag([0.01, 0.04, 0.0025]))
    np.testing.assert_allclose(model.information() @ model.covariance_matrix(), np.eye(3),
                               atol=1e-12)


@pytest.mark.parametrize(
    "cov",
    [
        np.diag([1.0, 1.0, -1.0]),
        np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
        np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
    ],
)
def test_rejects_covariance_that_is_not_spd(cov):
    with pytest.raises(InputError):
        NoiseModel(tuple(map(tuple, cov)))


def test_rejects_bad_sigmas_and_dof():
    with pytest.raises(InputError):
        NoiseModel.from_sigmas(0.1, 0.0, 0.1)
    with pytest.raises(InputError):
        NoiseModel.from_sigmas(0.1, 0.1, 0.1, dof=0.0)


def test_gaussian_sample_covariance_matches_covariance():
    model = NoiseModel(tuple(map(tuple, COV)))
    m = 200_000
    e = model.draw(np.random.default_rng(1), m)
    _within_sampling_error(np.cov(e.T), COV, m)
    np.testing.assert_allclose(model.information(), np.linalg.inv(COV), rtol=1e-12)


def test_chi_square_of_gaussian_errors_under_written_information():
    model = NoiseModel(tuple(map(tuple, COV)))
    m = 5000
    e = model.draw(np.random.default_rng(2), m)
    chi2 = float(np.einsum("mi,ij,mj->", e, model.information(), e))
    p = stats.chi2.sf(chi2, 3 * m)
    assert 1e-3 < p < 1 - 1e-3, (chi2, 3 * m)


def test_student_t_information_matches_its_covariance():
    dof = 8.0
    model = NoiseModel(tuple(map(tuple, COV)), dof=dof)
    np.testing.assert_allclose(model.covariance_matrix(), COV * dof / (dof - 2))
    np.testing.assert_allclose(model.information(), np.linalg.inv(COV) * (dof - 2) / dof)
    m = 400_000
    e = model.draw(np.random.default_rng(3), m)
    # E[e^T I e] = trace(I Cov) = 3 exactly when the information matches the drawn noise
    q = np.einsum("mi,ij,mj->m", e, model.information(), e)
    assert abs(q.mean() - 3.0) < 5 * q.std() / np.sqrt(m)


def test_student_t_is_heavier_tailed_than_gaussian():
    m = 200_000
    rng = np.random.default_rng(4)
    gauss = NoiseModel(tuple(map(tuple, COV))).draw(rng, m)
    heavy = NoiseModel(tuple(map(tuple, COV)), dof=6.0).draw(rng, m)
    k_gauss = stats.kurtosis(gauss, axis=0)  # excess kurtosis: 0 for a Gaussian
    k_heavy = stats.kurtosis(heavy, axis=0)  # 6 / (dof - 4) = 3 for t with 6 dof
    assert np.all(np.abs(k_gauss) < 0.1)
    assert np.all(k_heavy > 1.5)


def test_dof_at_most_two_uses_the_information_of_the_scale():
    assert variance_factor(2.0) == 1.0
    assert variance_factor(None) == 1.0
    model = NoiseModel(tuple(map(tuple, COV)), dof=1.5)
    np.testing.assert_allclose(model.information(), np.linalg.inv(COV), rtol=1e-12)


def test_residual_at_truth_is_exactly_the_error():
    rng = np.random.default_rng(5)
    T = np.column_stack([rng.normal(0, 5, (100, 2)), rng.uniform(-np.pi, np.pi, 100)])
    e = NoiseModel.from_sigmas(0.1, 0.1, 0.3).draw(rng, 100)
    z = perturb(T, e)
    np.testing.assert_allclose(se2.log(se2.between(z, T)), e, atol=1e-12)


def test_per_edge_scales_whiten_to_identity():
    rng = np.random.default_rng(6)
    m = 100_000
    A = rng.normal(size=(m, 3, 3))
    S = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(3)
    e = draw_with_scale(rng, S)
    L = np.linalg.cholesky(information_for(S))  # I = L L^T, so L^T e ~ N(0, I3)
    w = np.einsum("mji,mj->mi", L, e)
    _within_sampling_error(np.cov(w.T), np.eye(3), m)


def test_whitened_is_deterministic_per_seed():
    a = whitened(np.random.default_rng(7), 10, 5.0)
    b = whitened(np.random.default_rng(7), 10, 5.0)
    np.testing.assert_array_equal(a, b)


def test_spread_one_draws_exactly_the_shared_matrix_model():
    T = np.random.default_rng(9).normal(size=(400, 3))
    plain = NoiseModel(tuple(map(tuple, COV))).apply(np.random.default_rng(3), T)
    one = NoiseModel(tuple(map(tuple, COV)), spread=1.0).apply(np.random.default_rng(3), T)
    e = NoiseModel(tuple(map(tuple, COV))).draw(np.random.default_rng(3), 400)
    for a, b in zip(plain, one, strict=True):
        assert np.array_equal(a, b)
    assert np.array_equal(plain[2], e)
    info = NoiseModel(tuple(map(tuple, COV))).information()
    assert np.array_equal(plain[1], np.broadcast_to(info, (400, 3, 3)))


@pytest.mark.parametrize("dof", [None, 6.0])
def test_spread_gives_each_edge_its_own_bounded_covariance(dof):
    s = 4.0
    model = NoiseModel.from_sigmas(0.1, 0.05, 0.01, dof=dof, spread=s)
    m = 3000
    _, info, _ = model.apply(np.random.default_rng(4), np.zeros((m, 3)))
    assert np.array_equal(info, np.swapaxes(info, -1, -2))
    cov = np.linalg.inv(info) / variance_factor(dof)
    sigma = np.sqrt(np.diagonal(cov, axis1=1, axis2=2))
    ratio = sigma / np.array([0.1, 0.05, 0.01])
    assert ratio.min() >= 1 / s * (1 - 1e-9) and ratio.max() <= s * (1 + 1e-9)
    assert ratio.min() < 1 / s * 1.05 and ratio.max() > s / 1.05  # the whole range is used
    corr = cov[:, 0, 1] / (sigma[:, 0] * sigma[:, 1])
    bound = 0.5 * (s - 1) / s
    assert np.abs(corr).max() <= bound + 1e-9 and np.abs(corr).max() > 0.95 * bound
    np.testing.assert_allclose(cov[:, 0, 2], 0.0, atol=1e-18)
    assert np.unique(info[:, 0, 0]).size == m


def test_spread_errors_whiten_to_identity_under_each_edges_information():
    model = NoiseModel(tuple(map(tuple, COV)), spread=3.0)
    m = 100_000
    _, info, e = model.apply(np.random.default_rng(5), np.zeros((m, 3)))
    # whiten with each edge's own information: I_e = U_e^T U_e, w = U_e e ~ N(0, I3)
    U = np.swapaxes(np.linalg.cholesky(info), -1, -2)
    w = np.einsum("mij,mj->mi", U, e)
    _within_sampling_error(np.cov(w.T), np.eye(3), m)


def test_chi_square_with_per_edge_information():
    model = NoiseModel.from_sigmas(0.15, 0.05, 0.01, spread=4.0)
    m = 5000
    _, info, e = model.apply(np.random.default_rng(6), np.zeros((m, 3)))
    chi2 = float(np.einsum("mi,mij,mj->", e, info, e))
    p = stats.chi2.sf(chi2, 3 * m)
    assert 1e-3 < p < 1 - 1e-3, (chi2, 3 * m)


@pytest.mark.parametrize("spread", [0.5, 0.0, float("nan"), float("inf")])
def test_rejects_bad_spread(spread):
    with pytest.raises(InputError):
        NoiseModel.from_sigmas(0.1, 0.1, 0.1, spread=spread)


def test_rejects_spread_when_the_configured_correlation_leaves_no_room():
    cov = ((1.0, 0.9, 0.0), (0.9, 1.0, 0.0), (0.0, 0.0, 1.0))
    NoiseModel(cov)  # fine without spread
    with pytest.raises(InputError):
        NoiseModel(cov, spread=4.0)
