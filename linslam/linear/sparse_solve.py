"""Weighted sparse least squares through the normal equations: CHOLMOD, or SciPy's SuperLU.

`normal_matrix(A, w)` forms the Hermitian positive (semi)definite A^H W A; `factorize` factors
it with CHOLMOD (scikit-sparse; complex Hermitian matrices are factored directly) when it is
importable or asked for, else with SuperLU (`scipy.sparse.linalg.splu`, symmetric mode). The
conditioning test reads the pivots of the matrix scaled to unit diagonal (Jacobi), which lie in
(0, 1] whatever the equation weights: SuperLU factors that scaled copy, CHOLMOD the matrix
itself, whose LDL^T pivots divided by the diagonal are the scaled matrix's; both back-ends
refuse a singular or numerically rank-deficient matrix with a `SolverError`: CHOLMOD by its
not-positive-definite error, both by a pivot below `PIVOT_MIN`.

CHOLMOD's symbolic analysis (the fill-reducing ordering and the elimination tree) depends only
on the pattern, so it is cached by a digest of the pattern (and the dtype and ordering): a
second matrix with the same pattern and new values is only refactored numerically
(`Factor.cholesky`, a copy of the cached symbolic factor). A matrix already in a fill-reducing
order (`preordered=True`, as `structure.BlockPattern` builds them) is analysed with the natural
ordering. The simplicial LDL^T factorization is used: on these graphs' normal matrices it is
faster than the supernodal one.
"""

from __future__ import annotations

import hashlib
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from linslam.errors import InputError, SolverError
from linslam.linear.factor_cache import _SYMBOLIC, _cholmod
from linslam.linear.structure import Ordering
from linslam.types import FloatArray

Solver = Literal["auto", "cholmod", "scipy"]

#: matrices of more unknowns than this are factored by CHOLMOD's "auto" mode, else simplicial
SUPERNODAL_ABOVE = 60_000

#: a unit-diagonal matrix whose factor has a pivot below this is numerically rank-deficient
PIVOT_MIN = 1e-14

def pattern_digest(M: sp.csc_matrix) -> bytes:
    """A digest of a CSC matrix's shape and pattern."""
    h = hashlib.blake2b(digest_size=16)
    h.update(np.asarray(M.shape, dtype=np.int64).tobytes())
    h.update(np.ascontiguousarray(M.indptr, dtype=np.int64).tobytes())
    h.update(np.ascontiguousarray(M.indices, dtype=np.int64).tobytes())
    return h.digest()


def cholmod_available() -> bool:
    """True when scikit-sparse's CHOLMOD can be imported (this module's handle, which tests
    may replace)."""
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


def unit_diagonal(
    M: sp.csc_matrix, diagonal: FloatArray | None = None
) -> tuple[sp.csc_matrix, FloatArray]:
    """(S M S, s) with S = diag(s), s = 1/sqrt(diag M): the Jacobi-scaled matrix, same pattern
    (`diagonal`: diag M when the caller has it)."""
    s = 1.0 / np.sqrt(M.diagonal().real if diagonal is None else diagonal)
    col = np.repeat(s, np.diff(M.indptr))
    data = M.data * (s[M.indices] * col)
    return sp.csc_matrix((data, M.indices, M.indptr), shape=M.shape), s


def factorize(
    M: sp.spmatrix,
    solver: Solver = "auto",
    what: str = "system",
    ordering: Ordering = "auto",
    preordered: bool = False,
    pattern_key: bytes | None = None,
    diagonal: FloatArray | None = None,
) -> Factorization:
    """Factor the Hermitian positive definite `M`; `SolverError` when it is singular.

    CHOLMOD orders the matrix by `ordering` (ignored when `preordered`: the natural order is
    kept) and reuses a cached symbolic analysis of the same pattern (`pattern_key` names the
    pattern when the caller knows it, else it is hashed; `diagonal` is M's real diagonal when
    the caller has it). SuperLU orders by its minimum degree on A^T + A whatever the
    arguments.
    """
    backend = resolve_solver(solver)
    if not isinstance(M, sp.csc_matrix):  # (a copy would forget that its indices are sorted)
        M = sp.csc_matrix(M)
    if M.shape[0] == 0:  # nothing to solve
        return Factorization(backend, lambda b: np.zeros_like(b), 1.0)
    diag = M.diagonal().real if diagonal is None else diagonal
    if not np.all(np.isfinite(diag)):
        raise SolverError(f"{what} has {int(np.sum(~np.isfinite(diag)))} non-finite diagonal "
                          "entries (an overflow in the equations)")
    if not np.all(diag > 0):
        raise SolverError(f"{what} is rank-deficient: {int(np.sum(diag <= 0))} unknowns appear in "
                          "no equation with a positive weight")
    M.sort_indices()
    if backend == "cholmod":
        assert _cholmod is not None
        unordered = "amd" if ordering in ("auto", "cheapest") else ordering
        method = "natural" if preordered else unordered
        mode = "auto" if M.shape[0] > SUPERNODAL_ABOVE else "simplicial"
        key = (pattern_key or pattern_digest(M), M.dtype.kind, method, mode)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", _cholmod.CholmodWarning)
                symbolic = _SYMBOLIC.fetch(key)
                if symbolic is None:
                    symbolic = _SYMBOLIC.store(
                        key, _cholmod.analyze(M, mode=mode, ordering_method=method)
                    )
                factor = symbolic.cholesky(M)  # type: ignore[attr-defined]
        except (_cholmod.CholmodNotPositiveDefiniteError, _cholmod.CholmodWarning) as err:
            raise SolverError(f"{what} is rank-deficient (CHOLMOD: {err})") from None
        # the unit-diagonal matrix S M S (S = diag(M)^-1/2) has the factor S L S^-1 and the
        # pivots D / diag(M) (in the factor's order): no scaled copy of M is needed
        order = np.arange(M.shape[0]) if method == "natural" else np.asarray(factor.P())
        min_pivot = float((np.abs(factor.D()) / diag[order]).min())
        solve_matrix = factor.solve_A
    else:
        M_unit, s = unit_diagonal(M, diag)
        try:
            lu = spla.splu(
                M_unit,
                permc_spec="MMD_AT_PLUS_A",
                diag_pivot_thresh=0.0,
                options={"SymmetricMode": True},
            )
        except RuntimeError as err:
            raise SolverError(f"{what} is rank-deficient (SuperLU: {err})") from None
        min_pivot = float(np.abs(lu.U.diagonal()).min())
        solve_unit = lu.solve

        def solve_matrix(b: NDArray) -> NDArray:
            scale = s if b.ndim == 1 else s[:, None]
            return np.asarray(scale * solve_unit(scale * b))

    if not min_pivot > PIVOT_MIN:
        raise SolverError(
            f"{what} is numerically rank-deficient (smallest pivot {min_pivot:.2e} of the "
            f"unit-diagonal matrix <= {PIVOT_MIN:g})"
        )
    dtype = M.dtype

    def solve(b: NDArray) -> NDArray:
        return np.asarray(solve_matrix(np.asarray(b, dtype=np.result_type(b, dtype))))

    return Factorization(backend, solve, min_pivot)
