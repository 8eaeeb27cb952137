"""Weighted sparse least squares through the normal equations: CHOLMOD, or SciPy's SuperLU.

`normal_matrix(A, w)` forms the Hermitian positive (semi)definite A^H W A; `factorize` factors
it with CHOLMOD (scikit-sparse; complex Hermitian matrices are factored directly) when it is
importable or asked for, else with SuperLU (`scipy.sparse.linalg.splu`, symmetric mode). The
matrix is first scaled to unit diagonal (Jacobi), so the factor's pivots lie in (0, 1] whatever
the equation weights; both back-ends refuse a singular or numerically rank-deficient matrix
with a `SolverError`: CHOLMOD by its not-positive-definite error, both by a pivot below
`PIVOT_MIN`.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from linslam.errors import InputError, SolverError
from linslam.types import FloatArray

Solver = Literal["auto", "cholmod", "scipy"]

#: a unit-diagonal matrix whose factor has a pivot below this is numerically rank-deficient
PIVOT_MIN = 1e-14

try:  # optional dependency
    from sksparse import cholmod as _cholmod
except ImportError:  # pragma: no cover - depends on the installation
    _cholmod = None


def cholmod_available() -> bool:
    """True when scikit-sparse's CHOLMOD can be imported."""
    return _cholmod is not None


def resolve_solver(solver: Solver) -> Literal["cholmod", "scipy"]:
    """The concrete solver for `solver` ("auto" picks CHOLMOD when available)."""
    if solver == "auto":
        return "cholmod" if cholmod_available() else "scipy"
    if solver == "cholmod" and not cholmod_available():
        raise InputError(
            "solver=cholmod: scikit-sparse is not installed (pip install 'linslam[cholmod]'); "
            "use solver=scipy or solver=auto"
        )
    if solver not in ("cholmod", "scipy"):
        raise InputError(f"solver={solver}: expected auto, cholmod or scipy")
    return solver


@dataclass(frozen=True)
class Factorization:
    """A factored Hermitian positive definite matrix."""

    backend: str
    """"cholmod" or "scipy"."""
    solve: Callable[[NDArray], NDArray]
    """x = M^-1 b for a vector or a (size, k) block of right-hand sides."""
    min_pivot: float
    """Smallest pivot of the unit-diagonal scaled matrix (1 / a lower bound of its condition
    number's growth; a cheap conditioning indicator)."""


def normal_matrix(A: sp.spmatrix, weight: FloatArray) -> sp.csc_matrix:
    """A^H diag(weight) A as a CSC matrix, exactly Hermitian.

    The product leaves rounding-level asymmetry, and imaginary parts on the diagonal that
    CHOLMOD reads as a matrix that is not positive definite; averaging with the conjugate
    transpose removes both.
    """
    A = sp.csr_matrix(A)
    M = A.conj().T @ (sp.diags(weight) @ A)
    return sp.csc_matrix((M + M.conj().T) * 0.5)


def factorize(M: sp.spmatrix, solver: Solver = "auto", what: str = "system") -> Factorization:
    """Factor the Hermitian positive definite `M`; `SolverError` when it is singular."""
    backend = resolve_solver(solver)
    M = sp.csc_matrix(M)
    if M.shape[0] == 0:
        return Factorization(backend, lambda b: np.zeros_like(b), 1.0)
    diag = M.diagonal().real
    if not np.all(np.isfinite(diag)):
        raise SolverError(f"{what} has {int(np.sum(~np.isfinite(diag)))} non-finite diagonal "
                          "entries (an overflow in the equations)")
    if not np.all(diag > 0):
        raise SolverError(f"{what} is rank-deficient: {int(np.sum(diag <= 0))} unknowns appear in "
                          "no equation with a positive weight")
    s = 1.0 / np.sqrt(diag)
    S = sp.diags(s)
    M_unit = sp.csc_matrix(S @ M @ S)
    if backend == "cholmod":
        assert _cholmod is not None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", _cholmod.CholmodWarning)
                factor = _cholmod.cholesky(M_unit)
        except (_cholmod.CholmodNotPositiveDefiniteError, _cholmod.CholmodWarning) as err:
            raise SolverError(f"{what} is rank-deficient (CHOLMOD: {err})") from None
        pivots = np.abs(factor.D())
        solve_unit = factor.solve_A
    else:
        try:
            lu = spla.splu(
                M_unit,
                permc_spec="MMD_AT_PLUS_A",
                diag_pivot_thresh=0.0,
                options={"SymmetricMode": True},
            )
        except RuntimeError as err:
            raise SolverError(f"{what} is rank-deficient (SuperLU: {err})") from None
        pivots = np.abs(lu.U.diagonal())
        solve_unit = lu.solve
    min_pivot = float(pivots.min())
    if not min_pivot > PIVOT_MIN:
        raise SolverError(
            f"{what} is numerically rank-deficient (smallest pivot {min_pivot:.2e} of the "
            f"unit-diagonal matrix <= {PIVOT_MIN:g})"
        )

    def solve(b: NDArray) -> NDArray:
        b = np.asarray(b, dtype=np.result_type(b, M_unit.dtype))
        scale = s if b.ndim == 1 else s[:, None]
        return scale * solve_unit(scale * b)

    return Factorization(backend, solve, min_pivot)
