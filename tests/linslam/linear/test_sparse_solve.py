"""The sparse solvers: CHOLMOD and SciPy agree, singular systems are refused."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from linslam.errors import InputError, SolverError
from linslam.linear import sparse_solve
from linslam.linear.sparse_solve import cholmod_available, factorize, normal_matrix

needs_cholmod = pytest.mark.skipif(not cholmod_available(), reason="scikit-sparse not installed")
SOLVERS = ["scipy", pytest.param("cholmod", marks=needs_cholmod)]


def random_system(rng: np.random.Generator, k: int, n: int, complex_: bool = True):
    A = sp.random(k, n, density=0.05, random_state=rng, format="csr")
    if complex_:
        A = A + 1j * sp.random(k, n, density=0.05, random_state=rng, format="csr")
    A = A + sp.eye(k, n)  # full column rank
    w = rng.uniform(0.1, 1e4, k)
    return sp.csr_matrix(A), w


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("complex_", [True, False])
def test_normal_equations_match_dense_least_squares(solver, complex_):
    rng = np.random.default_rng(0)
    A, w = random_system(rng, 300, 120, complex_)
    b = rng.normal(size=300) + (1j * rng.normal(size=300) if complex_ else 0)
    M = normal_matrix(A, w)
    assert abs(M - M.conj().T).max() == 0  # exactly Hermitian
    f = factorize(M, solver)
    x = f.solve(A.conj().T @ (w * b))
    sw = np.sqrt(w)
    ref, *_ = np.linalg.lstsq(sw[:, None] * A.toarray(), sw * b, rcond=None)
    assert np.allclose(x, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    assert f.backend == solver
    # a block of right-hand sides
    X = f.solve(np.stack([b[:120], 2 * b[:120]], axis=1))
    assert np.allclose(X[:, 1], 2 * X[:, 0])


@needs_cholmod
def test_cholmod_and_scipy_agree():
    rng = np.random.default_rng(1)
    A, w = random_system(rng, 2000, 800)
    M = normal_matrix(A, w)
    b = rng.normal(size=800) + 1j * rng.normal(size=800)
    x1 = factorize(M, "cholmod").solve(b)
    x2 = factorize(M, "scipy").solve(b)
    assert np.linalg.norm(x1 - x2) <= 1e-8 * np.linalg.norm(x1)


@pytest.mark.parametrize("solver", SOLVERS)
def test_rank_deficient_systems_are_refused(solver):
    rng = np.random.default_rng(2)
    A, w = random_system(rng, 100, 40)
    # an unknown that appears in no equation
    A0 = sp.hstack([A, sp.csr_matrix((100, 1))]).tocsr()
    with pytest.raises(SolverError, match="rank-deficient"):
        factorize(normal_matrix(A0, w), solver)
    # two identical columns: singular, though every unknown appears
    dense = A.toarray()
    dense[:, 5] = dense[:, 7]
    with pytest.raises(SolverError, match="rank-deficient"):
        factorize(normal_matrix(sp.csr_matrix(dense), w), solver)


def test_auto_resolves_and_cholmod_request_without_it(monkeypatch):
    expected = "cholmod" if cholmod_available() else "scipy"
    assert sparse_solve.resolve_solver("auto") == expected
    monkeypatch.setattr(sparse_solve, "_cholmod", None)
    assert sparse_solve.resolve_solver("auto") == "scipy"
    with pytest.raises(InputError, match="scikit-sparse"):
        sparse_solve.resolve_solver("cholmod")


@pytest.mark.parametrize("ordering", ["amd", "natural"])
@pytest.mark.parametrize("complex_", [False, True])
def test_the_min_pivot_is_the_unit_diagonal_matrixs(ordering, complex_):
    """CHOLMOD factors M itself; its pivots over diag(M), in the factor's order, are those of
    S M S (S = diag(M)^-1/2) in the same order, factored here explicitly."""
    cholmod = pytest.importorskip("sksparse.cholmod")
    rng = np.random.default_rng(11)
    n = 40
    X = sp.random(n, n, density=0.15, random_state=rng) + sp.eye(n)
    if complex_:
        X = X + 1j * sp.random(n, n, density=0.15, random_state=rng)
    scale = sp.diags(10.0 ** rng.uniform(-4, 4, n))  # weights spanning eight decades
    M = sp.csc_matrix(scale @ (X.conj().T @ X + 0.1 * sp.eye(n)) @ scale)
    M = sp.csc_matrix((M + M.conj().T) * 0.5)
    ours = factorize(M, "cholmod", ordering=ordering).min_pivot
    d = 1.0 / np.sqrt(M.diagonal().real)
    unit = sp.csc_matrix(sp.diags(d) @ M @ sp.diags(d))
    factor = cholmod.cholesky(unit, mode="simplicial", ordering_method=ordering)
    reference = float(np.abs(factor.D()).min())
    assert ours == pytest.approx(reference, rel=1e-9)
    assert 0 < ours <= 1
