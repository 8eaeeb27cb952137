"""The growing-state EKF against the textbook dense formulas."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.kalman import ExtendedKalmanFilter


def _spd(rng: np.random.Generator, d: int, scale: float = 1.0) -> np.ndarray:
    A = rng.normal(size=(d, d))
    return scale * (A @ A.T + d * np.eye(d))


def test_views_and_capacity() -> None:
    f = ExtendedKalmanFilter(np.arange(3.0), np.eye(3), capacity=9)
    assert f.x.shape == (3,) and f.P.shape == (3, 3)
    f.predict(np.ones(3), np.eye(3), np.eye(3), np.arange(3))
    f.predict(np.ones(3), np.eye(3), np.eye(3), np.arange(3, 6))
    assert f.dim == 9 and f.P.shape == (9, 9)
    with pytest.raises(ValueError, match="capacity"):
        f.predict(np.ones(3), np.eye(3), np.eye(3), np.arange(3))


def test_predict_is_the_dense_augmentation() -> None:
    """x' = [x; f(x_src)], P' = A P A^T + diag(0, Q) with A = [I; F S_src]."""
    rng = np.random.default_rng(1)
    d = 6
    P = _spd(rng, d)
    x = rng.normal(size=d)
    F = rng.normal(size=(3, 3))
    Q = _spd(rng, 3, 0.1)
    src = np.array([3, 4, 5])
    f = ExtendedKalmanFilter(x, P, capacity=d + 3)
    x_new = rng.normal(size=3)
    f.predict(x_new, F, Q, src)
    A = np.zeros((d + 3, d))
    A[:d] = np.eye(d)
    A[d:, src] = F
    expected = A @ P @ A.T
    expected[d:, d:] += Q
    np.testing.assert_allclose(f.P, expected, rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(f.x, np.r_[x, x_new])
    assert np.abs(f.P - f.P.T).max() <= 1e-15 * np.abs(f.P).max()  # rows, columns: rounding


@pytest.mark.parametrize("joseph", [True, False])
@pytest.mark.parametrize("use_cols", [True, False])
def test_update_is_the_textbook_update(joseph: bool, use_cols: bool) -> None:
    rng = np.random.default_rng(2)
    d, r = 9, 3
    P = _spd(rng, d)
    x = rng.normal(size=d)
    cols = np.array([1, 2, 7, 8])
    Hc = rng.normal(size=(r, len(cols)))
    H = np.zeros((r, d))
    H[:, cols] = Hc
    R = _spd(rng, r, 0.5)
    z, hx = rng.normal(size=r), rng.normal(size=r)
    f = ExtendedKalmanFilter(x, P)
    if use_cols:
        f.update(z, Hc, R, hx, cols, joseph=joseph)
    else:
        f.update(z, H, R, hx, None, joseph=joseph)
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    A = np.eye(d) - K @ H
    np.testing.assert_allclose(f.x, x + K @ (z - hx), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(f.P, A @ P @ A.T + K @ R @ K.T, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(f.K, K, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(f.S, S, rtol=1e-12)


def test_residual_fn_is_used() -> None:
    f = ExtendedKalmanFilter(np.zeros(1), np.eye(1))
    f.update([3.0], [[1.0]], [[1.0]], [1.0], residual_fn=lambda z, hx: 0.5 * (z - hx))
    np.testing.assert_allclose(f.y, [1.0])
    np.testing.assert_allclose(f.x, [0.5])


def _random_run(f: ExtendedKalmanFilter, seed: int, steps: int, joseph: bool = True,
                check_every: int = 0) -> None:
    """Predictions every 5th step, otherwise precise updates of 6 random state entries."""
    rng = np.random.default_rng(seed)
    scale = 0.0  # largest covariance entry held so far: corrections round relative to it
    for step in range(steps):
        k = f.dim
        if step % 5 == 0 and k < f.capacity:
            f.predict(rng.normal(size=3), np.eye(3) + 0.1 * rng.normal(size=(3, 3)),
                      _spd(rng, 3, 0.01), np.arange(k - 3, k))
        else:
            cols = np.sort(rng.choice(k, size=min(6, k), replace=False))
            H = rng.normal(size=(3, len(cols)))
            f.update(rng.normal(size=3), H, 1e-4 * np.eye(3), np.zeros(3), cols, joseph=joseph)
        if check_every and step % check_every == 0:
            P = f.P
            scale = max(scale, np.abs(P).max())
            assert np.abs(P - P.T).max() <= 1e-13 * scale


def test_joseph_keeps_p_symmetric_positive_definite_over_many_updates() -> None:
    """200 precise updates of a growing state: P stays symmetric (to rounding: the Joseph
    correction K C^T + C K^T is symmetric but its product is rounded, relative to the
    covariance it corrects; measured ~1e-16 of the largest entry held, bound 1e-13) and
    positive definite. The exact posterior's smallest
    eigenvalue is bounded below by 1 / (largest eigenvalue of the information), ~1e-8 here;
    rounding is ~1e-16 of P's scale (~1), so a positive minimum is a real check."""
    f = ExtendedKalmanFilter(np.zeros(3), 1e-8 * np.eye(3), capacity=3 * 41, max_pending_rank=24)
    _random_run(f, 3, 200, check_every=7)
    eig = np.linalg.eigvalsh(0.5 * (f.P + f.P.T))
    assert eig[0] > 0.0


@pytest.mark.parametrize("joseph", [True, False])
def test_deferred_corrections_equal_immediate_ones(joseph: bool) -> None:
    """Keeping corrections as factors and applying them in batches is the same arithmetic."""
    runs = []
    for rank in (0, 6, 20, 192):
        f = ExtendedKalmanFilter(np.zeros(3), 1e-2 * np.eye(3), capacity=3 * 30,
                                 max_pending_rank=rank)
        _random_run(f, 4, 140, joseph=joseph)
        runs.append((f.x.copy(), f.P.copy()))
    x0, P0 = runs[0]
    for x, P in runs[1:]:
        np.testing.assert_allclose(x, x0, rtol=0, atol=1e-10 * np.abs(x0).max())
        np.testing.assert_allclose(P, P0, rtol=0, atol=1e-12 * np.abs(P0).max())
