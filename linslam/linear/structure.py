"""One fill-reducing ordering per graph structure, shared by every system of the graph.

Solver plumbing (beyond the paper). The linear back-end solves three sparse systems on the same
pose graph: the complex virtual-point system (2 unknowns per node), the position system
(2 real unknowns per node) and the Gauss-Newton system (3 per node), each with the anchor's
block removed. All three have the node graph's pattern expanded by a k x k block, so one
fill-reducing ordering of the n-node graph (`node_ordering`), expanded per block, serves them
all. `block_pattern` turns it into a `BlockPattern`: the CSC pattern of the reduced,
permuted normal matrix and the position of every entry of every edge's 2k x 2k block in it,
so a normal matrix is assembled by one `bincount` and never sliced (`H[keep][:, keep]`).
Both are cached by the edge list (a hash of (i, j, n)), so a sweep over values (seeds of the
noise, knobs, thresholds) on one graph structure computes them once; `sparse_solve.factorize`
caches the symbolic factorization by the pattern in the same way.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Hashable
from dataclasses import dataclass
from functools import cache, cached_property
from typing import Literal, TypeVar

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from linslam.types import IntArray

Ordering = Literal["auto", "amd", "metis", "nesdis", "colamd", "natural"]
"""Fill-reducing ordering of the node graph: CHOLMOD's AMD, METIS, nested dissection (NESDIS),
COLAMD, none ("natural", the node order of the file), or "auto": AMD up to `METIS_ABOVE`
nodes, METIS beyond (on a 100,000-pose Manhattan-like graph METIS's factor of the node graph
takes 2.3x fewer flops than AMD's; on city10000 and manhattan.g2o AMD is as good and its
analysis several times cheaper)."""

#: "auto" ordering: METIS for node graphs of more nodes than this
METIS_ABOVE = 50_000

#: how many entries each cache keeps: a linear-best solve uses two patterns (k = 2 and 3) and
#: three symbolic factors per graph, so 32 serves the five orderings of `experiments.bench
#: --orderings` interleaved on two graphs without evicting what the next round needs (8 did
#: not, and re-analysed in every round)
CACHE_SIZE = 32

_T = TypeVar("_T")


class LRU(OrderedDict[Hashable, _T]):
    """A small least-recently-used cache."""

    def __init__(self, size: int = CACHE_SIZE) -> None:
        super().__init__()
        self.size = size

    def fetch(self, key: Hashable) -> _T | None:
        if key in self:
            self.move_to_end(key)
            return self[key]
        return None

    def store(self, key: Hashable, value: _T) -> _T:
        self[key] = value
        while len(self) > self.size:
            self.popitem(last=False)
        return value


_ORDERINGS: LRU[IntArray] = LRU()
_PATTERNS: LRU[BlockPattern] = LRU()


def edges_key(i: IntArray, j: IntArray, n: int) -> bytes:
    """A digest of the graph structure (n and the edge list)."""
    h = hashlib.blake2b(digest_size=16)
    h.update(np.int64(n).tobytes())
    h.update(np.ascontiguousarray(i, dtype=np.int64).tobytes())
    h.update(np.ascontiguousarray(j, dtype=np.int64).tobytes())
    return h.digest()


def node_adjacency(i: IntArray, j: IntArray, n: int) -> sp.csc_matrix:
    """The n x n pattern of the node graph plus the diagonal (symmetric, values 1)."""
    diag = np.arange(n)
    rows = np.concatenate([i, j, diag])
    cols = np.concatenate([j, i, diag])
    M = sp.csc_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    M.data[:] = 1.0
    return M


def node_ordering(i: IntArray, j: IntArray, n: int, ordering: Ordering = "auto") -> IntArray:
    """A fill-reducing permutation of the n nodes: position q of the order holds node perm[q].

    Computed by CHOLMOD's analysis of the node graph's pattern; the identity for "natural" or
    without scikit-sparse. Cached by the graph structure.
    """
    from linslam.linear.sparse_solve import _cholmod

    if ordering == "natural" or _cholmod is None or n <= 1:
        return np.arange(n)
    if ordering == "auto":
        ordering = "metis" if n > METIS_ABOVE else "amd"
    key = (edges_key(i, j, n), ordering)
    hit = _ORDERINGS.fetch(key)
    if hit is not None:
        return hit
    factor = _cholmod.analyze(node_adjacency(i, j, n), mode="simplicial", ordering_method=ordering)
    return _ORDERINGS.store(key, np.asarray(factor.P(), dtype=np.int64))


@cache
def triangle(k: int) -> tuple[IntArray, IntArray, NDArray[np.bool_]]:
    """(rows, cols, off-diagonal) of `np.triu_indices(2k)`: the order of `BlockPattern`'s
    upper-triangle entries."""
    rows, cols = np.triu_indices(2 * k)
    return rows, cols, rows != cols


@dataclass(frozen=True, eq=False)
class BlockPattern:
    """The reduced normal matrix of a system with k unknowns per node, one node fixed, its
    unknowns in the expanded node ordering; built from per-edge blocks over (x_i, x_j)."""

    n: int
    """Number of nodes."""
    k: int
    """Unknowns per node."""
    fixed: int
    """The node whose unknowns are held (removed from the system); -1 for none."""
    index: IntArray
    """(n k,): position of each unknown (node-major, k per node) in the reduced system, -1 for
    the fixed node's."""
    indptr: IntArray
    """CSC column pointers of the full symmetric pattern (size + 1,)."""
    indices: IntArray
    """CSC row indices, sorted within each column."""
    scatter: IntArray
    """(m, k (2k + 1)): the data position of each upper-triangle entry of the edges' 2k x 2k
    blocks (`np.triu_indices(2k)` order), nnz for the entries on the fixed node (dropped)."""
    mirror: IntArray
    """(m, k (2k - 1)): the data position of the mirror image below the diagonal of each
    off-diagonal upper-triangle entry (the same order, diagonal entries skipped); nnz for
    dropped ones."""
    key: bytes
    """Digest of the pattern, for `sparse_solve.factorize`'s symbolic cache."""

    @property
    def size(self) -> int:
        return int(len(self.indptr) - 1)

    @property
    def nnz(self) -> int:
        return int(len(self.indices))

    def matrix(self, blocks: NDArray) -> sp.csc_matrix:
        """The normal matrix from per-edge blocks (m, 2k, 2k) over (x_i, x_j): real or complex.

        Only each block's upper triangle is read (`upper_matrix`): a matrix product leaves
        rounding-level asymmetry and imaginary diagonals, which CHOLMOD refuses as not positive
        definite, and one triangle mirrored is exactly Hermitian.
        """
        rows, cols, _ = triangle(self.k)
        return self.upper_matrix(np.asarray(blocks)[:, rows, cols])

    def upper_matrix(self, upper: NDArray) -> sp.csc_matrix:
        """The normal matrix from the upper triangles (m, k (2k + 1)) of the per-edge blocks, in
        `np.triu_indices(2k)` order, real or complex: each entry is scattered to its place and,
        conjugated, to its mirror, so the result is exactly Hermitian by construction (the
        diagonal's imaginary parts, rounding in a Hermitian product, are dropped)."""
        U = np.asarray(upper)
        length = self.nnz + 1
        off = triangle(self.k)[2]
        both = np.concatenate([U, U[:, off]], axis=1)  # (m, 4 k^2): entries, then mirrors
        data = np.bincount(self.targets, both.real.ravel(), length)
        if np.iscomplexobj(U):
            imag = both.imag
            imag[:, : U.shape[1]][:, ~off] = 0.0
            imag[:, U.shape[1]:] *= -1.0
            data = data + 1j * np.bincount(self.targets, imag.ravel(), length)
        return sp.csc_matrix((data[:-1], self.indices, self.indptr), shape=(self.size, self.size))

    @cached_property
    def targets(self) -> IntArray:
        """`scatter` and `mirror` side by side, raveled: the data position of every entry of
        `upper_matrix`'s (m, 4 k^2) layout."""
        return np.ascontiguousarray(np.concatenate([self.scatter, self.mirror], axis=1).ravel())

    def gather(self, full: NDArray) -> NDArray:
        """The reduced, permuted entries of a full node-major vector (n k,) or block (n k, r)."""
        out = np.empty((self.size, *np.shape(full)[1:]), dtype=np.asarray(full).dtype)
        keep = self.index >= 0
        out[self.index[keep]] = np.asarray(full)[keep]
        return out

    def expand(self, reduced: NDArray) -> NDArray:
        """The full node-major vector of a reduced one, zeros at the fixed node."""
        r = np.asarray(reduced)
        out = np.zeros((len(self.index), *r.shape[1:]), dtype=r.dtype)
        keep = self.index >= 0
        out[keep] = r[self.index[keep]]
        return out

    def reduce_matrix(self, H: sp.spmatrix) -> sp.csc_matrix:
        """A full node-major (n k, n k) matrix in the reduced order, the fixed node's rows and
        columns dropped."""
        C = sp.coo_matrix(H)
        r, c = self.index[C.row], self.index[C.col]
        keep = (r >= 0) & (c >= 0)
        return sp.csc_matrix((C.data[keep], (r[keep], c[keep])), shape=(self.size, self.size))

    def reduce_columns(self, A: sp.spmatrix) -> sp.csr_matrix:
        """A's columns (node-major unknowns) in the reduced order, the fixed node's dropped."""
        A = sp.csr_matrix(A)
        col = self.index[A.indices]
        keep = col >= 0
        rows = np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))[keep]
        counts = np.bincount(rows, minlength=A.shape[0])
        indptr = np.concatenate([[0], np.cumsum(counts)])
        return sp.csr_matrix((A.data[keep], col[keep], indptr), shape=(A.shape[0], self.size))


def block_index(perm: IntArray, k: int, fixed: int) -> IntArray:
    """Reduced position of every node-major unknown: nodes in `perm` order, k each, the fixed
    node's -1."""
    n = len(perm)
    order = perm[perm != fixed] if fixed >= 0 else perm
    rank = np.full(n, -1, dtype=np.int64)
    rank[order] = np.arange(len(order))
    index = (k * rank)[:, None] + np.arange(k)[None, :]
    index[rank < 0] = -1
    return index.reshape(-1)


def block_pattern(
    i: IntArray, j: IntArray, n: int, k: int, fixed: int, ordering: Ordering = "auto"
) -> BlockPattern:
    """The `BlockPattern` of edges (i, j) with k unknowns per node, cached by the structure.

    The pattern is the node graph's (reduced, permuted) pattern with every entry expanded to a
    dense k x k block, so it is computed from the node-level pattern arithmetically: one
    `np.unique` over the 4 m node pairs, not over the m (2k)^2 unknown pairs (on a
    100,000-pose graph 0.06 s for k = 3, against 1.4 s).
    """
    key = (edges_key(i, j, n), k, fixed, ordering)
    hit = _PATTERNS.fetch(key)
    if hit is not None:
        return hit
    perm = node_ordering(i, j, n, ordering)
    index = block_index(perm, k, fixed)
    i, j = np.asarray(i, dtype=np.int64), np.asarray(j, dtype=np.int64)
    rank = index[::k] // k  # reduced node rank, -1 for the fixed node
    size = int(np.count_nonzero(index >= 0))
    N = size // k
    # node level: the entries (r, c) of every edge's 2 x 2 node block, and every diagonal
    ends = np.stack([rank[i], rank[j]], axis=1)  # (m, 2)
    r_node = np.broadcast_to(ends[:, :, None], (len(i), 2, 2))
    c_node = np.broadcast_to(ends[:, None, :], (len(i), 2, 2))
    valid = (r_node >= 0) & (c_node >= 0)
    diag = np.arange(N)
    lin = np.concatenate([c_node[valid] * N + r_node[valid], diag * N + diag])
    uniq, inverse = np.unique(lin, return_inverse=True)
    q = np.full((len(i), 2, 2), -1, dtype=np.int64)
    q[valid] = inverse[: int(valid.sum())]
    node_rows = uniq % N
    counts = np.bincount(uniq // N, minlength=N)
    node_ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    # block level: column (c, b) holds, for each node row r of node column c in order, the
    # rows k r + a; entry (r, a; c, b) sits at k^2 ptr[c] + k t + b k count[c] + a, t the
    # position of r in column c
    col_counts = np.repeat(k * counts, k)
    indptr = np.concatenate([[0], np.cumsum(col_counts)]).astype(np.int64)
    nnz = int(indptr[-1])
    a = np.arange(k)
    expanded = (k * node_rows[:, None] + a).reshape(-1)  # node column c's rows, k each
    column = np.repeat(np.arange(size), col_counts)
    indices = expanded[np.arange(nnz) - indptr[column] + k * node_ptr[column // k]]
    # every edge's 2k x 2k block, (end, component) by (end, component), ends (i, j)
    col_node = np.maximum(ends, 0)[:, None, :]  # (m, 1, 2): the node column of each pair
    base = k * k * node_ptr[col_node] + k * (q - node_ptr[col_node])  # (m, 2, 2)
    stride = (k * counts[np.maximum(ends, 0)])[:, None, None, :, None]  # (m, 1, 1, 2, 1)
    pos = base[:, :, None, :, None] + a[:, None, None] + stride * a  # (m, 2, k, 2, k)
    full = np.where(q[:, :, None, :, None] >= 0, pos, nnz).reshape(len(i), 4 * k * k)
    up_r, up_c = np.triu_indices(2 * k)
    off = up_r != up_c
    scatter = np.take(full, up_r * 2 * k + up_c, axis=1)
    mirror = np.take(full, up_c[off] * 2 * k + up_r[off], axis=1)
    digest = hashlib.blake2b(key[0] + repr(key[1:]).encode(), digest_size=16).digest()
    pattern = BlockPattern(n, k, fixed, index, indptr, indices, scatter, mirror, digest)
    return _PATTERNS.store(key, pattern)


def clear_caches() -> None:
    """Forget every cached ordering and pattern (and `sparse_solve`'s symbolic factors)."""
    from linslam.linear.sparse_solve import clear_symbolic_cache

    _ORDERINGS.clear()
    _PATTERNS.clear()
    clear_symbolic_cache()
