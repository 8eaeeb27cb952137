"""One fill-reducing ordering per graph structure, shared by every system of the graph.

Solver plumbing (beyond the paper). The linear back-end solves three sparse systems on the same
pose graph: the complex virtual-point system (2 unknowns per node), the position system
(2 real unknowns per node) and the Gauss-Newton system (3 per node), each with the anchor's
block removed. All three have the node graph's pattern expanded by a k x k block, so one
fill-reducing ordering of the n-node graph (`node_ordering`), expanded per block, serves them
all. `block_pattern` turns it into a `BlockPattern`: the CSC pattern of the reduced,
permuted normal matrix (SciPy's conversion of the node pattern as a block-sparse matrix) and
the node-level block entry behind each of its entries, so a normal matrix is never sliced
(`H[keep][:, keep]`): its first assembly of each kind (real, complex), and every one of very
large graphs, sums the edges' blocks per node pair and block component (`np.bincount` over the
4 m node pairs, k^2 of them) and later ones are one sparse product (`BlockPattern.operator`,
built after `OPERATOR_AFTER` of a kind and cached with the pattern), which sums the same
entries in the same order. A structure solved once so never forms an index of the m 4 k^2
block entries.
Both are cached by the edge list (a hash of (i, j, n)), so a sweep over values (seeds of the
noise, knobs, thresholds) on one graph structure computes them once; `sparse_solve.factorize`
caches the symbolic factorization by the pattern in the same way.
"""

from __future__ import annotations

import hashlib
import weakref
from dataclasses import dataclass, field
from functools import cache, cached_property
from typing import Any, Literal

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from linslam.linear.amd import amd_order
from linslam.linear.factor_cache import LRU, _cholmod, clear_symbolic_cache
from linslam.types import FloatArray, IntArray, SparseIndexArray

Ordering = Literal["auto", "amd", "metis", "nesdis", "colamd", "natural", "cheapest"]
"""Fill-reducing ordering of the node graph: CHOLMOD's AMD, METIS, nested dissection (NESDIS),
COLAMD, none ("natural", the node order of the file), "cheapest": whichever of
`AUTO_CANDIDATES` gives the node graph's Cholesky factor fewer flops (sum of the squared column
counts; every block system's factor has k^3 times as many, so the choice carries over), or
"auto": AMD up to `METIS_ABOVE` nodes, METIS beyond. "auto" is what a graph solved once needs:
AMD on the node graph costs a small part of one numeric factorization, while NESDIS (and so
"cheapest", which runs both) costs more than it saves in a single solve; "cheapest" pays off
in sweeps that reuse one structure (the ordering is cached by it)."""

#: "auto" ordering: AMD up to this many nodes, METIS beyond (on large graphs METIS's factor
#: takes far fewer flops than AMD's)
METIS_ABOVE = 50_000

#: patterns whose edges' blocks hold more entries (m 4 k^2) than this are assembled by
#: `np.bincount` instead of a cached sparse operator (`BlockPattern.operator`, and
#: `complex_operator` with 7 entries for every 4 of it): 12 bytes an entry, at most 48 (84)
#: MB, built in O(entries) once per structure
OPERATOR_MAX = 4_000_000

#: matrices of a kind (real, complex) a pattern sums at the node level before it builds the
#: sparse operator for the next: one linear-best solve assembles two real matrices in its
#: 2n position pattern (the position solves before and after the Gauss-Newton step), and a
#: structure solved once should not pay for an operator it never reuses
OPERATOR_AFTER = 2

#: "cheapest" ordering: the candidates compared by factor flops
AUTO_CANDIDATES: tuple[Ordering, ...] = ("amd", "nesdis")

_ORDERINGS: LRU[IntArray] = LRU()
_PATTERNS: LRU[BlockPattern] = LRU()


#: `edges_key`'s memo: (id(i), id(j), n) -> (weak references to i and j, digest)
_EDGE_KEYS: LRU[tuple[weakref.ref, weakref.ref, bytes]] = LRU()


def edges_key(i: IntArray, j: IntArray, n: int) -> bytes:
    """A digest of the graph structure (n and the edge list).

    Remembered for the same two read-only array objects (a `PoseGraph`'s `i` and `j`), so the
    several systems of one solve hash the edge list once; writable arrays, which could change
    in place, are hashed every time."""
    frozen = isinstance(i, np.ndarray) and isinstance(j, np.ndarray) and not (
        i.flags.writeable or j.flags.writeable)
    memo_key = (id(i), id(j), n)
    hit = _EDGE_KEYS.fetch(memo_key) if frozen else None
    if hit is not None and hit[0]() is i and hit[1]() is j:
        return hit[2]
    h = hashlib.blake2b(digest_size=16)
    h.update(np.int64(n).tobytes())
    h.update(np.ascontiguousarray(i, dtype=np.int64).tobytes())
    h.update(np.ascontiguousarray(j, dtype=np.int64).tobytes())
    digest = h.digest()
    if frozen:
        _EDGE_KEYS.store(memo_key, (weakref.ref(i), weakref.ref(j), digest))
    return digest


#: `node_adjacency`'s cache, by the graph structure
_ADJACENCIES: LRU[sp.csc_matrix] = LRU()


def node_adjacency(i: IntArray, j: IntArray, n: int) -> sp.csc_matrix:
    """The n x n pattern of the node graph plus the diagonal (symmetric, values 1), cached by
    the structure: the ordering and the local anchors' partition (`partition.hop_cells`)
    both read it (read-only)."""
    key = edges_key(i, j, n)
    hit = _ADJACENCIES.fetch(key)
    if hit is not None:
        return hit
    diag = np.arange(n)
    rows = np.concatenate([i, j, diag])
    cols = np.concatenate([j, i, diag])
    M = sp.csc_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    M.data[:] = 1.0
    return _ADJACENCIES.store(key, M)


def node_ordering(i: IntArray, j: IntArray, n: int, ordering: Ordering = "auto") -> IntArray:
    """A fill-reducing permutation of the n nodes: position q of the order holds node perm[q].

    Computed by CHOLMOD's analysis of the node graph's pattern (AMD by libamd directly when it
    loads: `linslam.linear.amd`); the identity for "natural" or without scikit-sparse. Cached by
    the graph structure.
    """
    if ordering == "natural" or _cholmod is None or n <= 1:
        return np.arange(n)
    if ordering == "auto":
        ordering = "metis" if n > METIS_ABOVE else "amd"
    key = (edges_key(i, j, n), ordering)
    hit = _ORDERINGS.fetch(key)
    if hit is not None:
        return hit
    if ordering == "cheapest":
        return _ORDERINGS.store(key, cheapest_ordering(i, j, n)[1])
    if ordering == "amd":  # AMD alone, without CHOLMOD's analysis around it (`linslam.linear.amd`)
        perm = amd_order(node_adjacency(i, j, n))
        if perm is not None:
            return _ORDERINGS.store(key, perm)
    factor = _cholmod.analyze(node_adjacency(i, j, n), mode="simplicial", ordering_method=ordering)
    return _ORDERINGS.store(key, np.asarray(factor.P(), dtype=np.int64))


def cheapest_ordering(i: IntArray, j: IntArray, n: int) -> tuple[Ordering, IntArray]:
    """The `AUTO_CANDIDATES` ordering whose Cholesky factor of the node graph takes the fewest
    flops, and its permutation. The factor is of a positive definite matrix with the node
    graph's pattern (its Laplacian plus twice the identity), numeric, so that the column counts
    are the factor's own."""
    assert _cholmod is not None
    A = node_adjacency(i, j, n)
    degree = np.diff(A.indptr).astype(np.float64)
    M = sp.csc_matrix(sp.diags(degree + 2.0) - A)  # degree counts the diagonal: dominant
    best: tuple[float, Ordering, IntArray] | None = None
    for name in AUTO_CANDIDATES:
        factor = _cholmod.cholesky(M, mode="simplicial", ordering_method=name)
        counts = np.diff(factor.L().indptr).astype(np.float64)
        flops = float(np.sum(counts**2))
        if best is None or flops < best[0]:
            best = (flops, name, np.asarray(factor.P(), dtype=np.int64))
    assert best is not None
    return best[1], best[2]


@cache
def triangle(k: int) -> tuple[IntArray, IntArray, NDArray[np.bool_]]:
    """(rows, cols, off-diagonal) of `np.triu_indices(2k)`: the order of `BlockPattern`'s
    upper-triangle entries."""
    rows, cols = np.triu_indices(2 * k)
    return rows, cols, rows != cols


@cache
def upper_flat(k: int) -> IntArray:
    """Flat positions in a 2k x 2k block of its `np.triu_indices(2k)` entries."""
    rows, cols, _ = triangle(k)
    return np.asarray(rows * 2 * k + cols, dtype=np.int64)


@cache
def _operator_layout(
    k: int, complex_parts: bool
) -> tuple[IntArray, IntArray, IntArray, FloatArray]:
    """`BlockPattern`'s operators' layout per edge, one column per upper-triangle entry (two,
    its real and imaginary parts, with `complex_parts`): (entries per column; the `targets`
    column of each entry, the place then the mirror; the offset of its row, the part; its
    value)."""
    _, _, off = triangle(k)
    n_up = len(off)
    mirror = n_up + np.cumsum(off) - 1  # targets' column of each off-diagonal entry's mirror
    counts: list[int] = []
    layout: list[int] = []
    rows: list[int] = []
    values: list[float] = []
    for u in range(n_up):
        places = [u, int(mirror[u])] if off[u] else [u]
        counts.append(len(places))  # the real part (or the real entry): place and mirror
        layout += places
        rows += [0] * len(places)
        values += [1.0] * len(places)
        if complex_parts:  # the imaginary part: place, mirror negated; none on the diagonal
            imag = places if off[u] else []
            counts.append(len(imag))
            layout += imag
            rows += [1] * len(imag)
            values += [1.0, -1.0][: len(imag)]
    return (np.array(counts, dtype=np.int64), np.array(layout, dtype=np.int64),
            np.array(rows, dtype=np.int64), np.array(values))


@cache
def _node_layout(k: int) -> tuple[IntArray, FloatArray]:
    """Where `BlockPattern`'s node-level assembly reads each block entry: for each component
    c = a k + b of a node-level k x k block (a the column's component, b the row's) and each
    (row end, column end) pair of an edge, (0, 0), (0, 1), (1, 0), (1, 1): (the column of the
    upper-triangle layout (m, k (2k + 1)) holding entry (k row_end + b, k column_end + a) of
    the 2k x 2k block, or its mirror's below the diagonal, (k^2, 4); the sign of its imaginary
    part, -1 for a mirror (conjugated), 0 on the block's diagonal (rounding, dropped), else 1,
    (k^2, 4))."""
    rows, cols, _ = triangle(k)
    column_of = {(int(r), int(c)): u for u, (r, c) in enumerate(zip(rows, cols, strict=True))}
    source = np.empty((k * k, 4), dtype=np.int64)
    sign = np.empty((k * k, 4))
    for a in range(k):
        for b in range(k):
            for p, (end_r, end_c) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
                row, col = k * end_r + b, k * end_c + a
                source[a * k + b, p] = column_of[(min(row, col), max(row, col))]
                sign[a * k + b, p] = 1.0 if row < col else (0.0 if row == col else -1.0)
    return source, sign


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
    indptr: SparseIndexArray
    """CSC column pointers of the full symmetric pattern (size + 1,)."""
    indices: SparseIndexArray
    """CSC row indices, sorted within each column."""
    position: SparseIndexArray
    """(nnz,) the node-level block entry each data entry holds: e k^2 + a k + b for entry
    (k r + b, k c + a), e the node-level data position of node pair (r, c) (`nodes`)."""
    nodes: NodePattern
    """The node-level pattern it expands."""
    key: bytes
    """Digest of the pattern, for `sparse_solve.factorize`'s symbolic cache."""
    assemblies: list[int] = field(default_factory=lambda: [0, 0], repr=False)
    """How many real and complex matrices were assembled in this pattern (mutable counts): the
    first `OPERATOR_AFTER` of each kind are summed at the node level (`np.bincount` per block
    component), later ones by `operator` or `complex_operator` (`upper_matrix`)."""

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
        B = np.asarray(blocks)
        return self.upper_matrix(np.take(B.reshape(len(B), -1), upper_flat(self.k), axis=1))

    def upper_matrix(self, upper: NDArray) -> sp.csc_matrix:
        """The normal matrix from the upper triangles (m, k (2k + 1)) of the per-edge blocks, in
        `np.triu_indices(2k)` order, real or complex: each entry is summed at its place and,
        conjugated, at its mirror, so the result is exactly Hermitian by construction (the
        diagonal's imaginary parts, rounding in a Hermitian product, are dropped)."""
        U = np.asarray(upper)
        is_complex = np.iscomplexobj(U)
        early = self.assemblies[is_complex] < OPERATOR_AFTER
        self.assemblies[is_complex] += 1
        # building an operator costs more than summing at the node level: a structure solved
        # once never needs it, and both sum every entry in the same order (the same matrix,
        # bit for bit)
        built = ("complex_operator" if is_complex else "operator") in self.__dict__
        if not self.assembled_by_operator or (early and not built):
            data = self._node_sums(U)
        elif is_complex:
            # one real product on the interleaved (real, imaginary) parts, none copied
            parts = np.ascontiguousarray(U, dtype=np.complex128).view(np.float64).ravel()
            data = (self.complex_operator @ parts).view(np.complex128)[:-1]
        else:
            assert self.operator is not None
            data = (self.operator @ np.asarray(U, dtype=np.float64).ravel())[:-1]
        M = sp.csc_matrix((data, self.indices, self.indptr), shape=(self.size, self.size))
        M.has_sorted_indices = True  # the pattern's rows are sorted: spares SciPy's check
        return M

    def _node_sums(self, upper: NDArray) -> NDArray:
        """The matrix's data from the upper triangles: per component of the node-level k x k
        blocks, one `np.bincount` over the edges' four node pairs (`NodePattern.slots`), in
        edge order as the operators sum, written straight to the component's data positions
        (`node_at`). No per-entry index array of the edges' blocks, and no node-level copy of
        the sums, is formed."""
        k = self.k
        source, sign = _node_layout(k)
        slots = self.nodes.slots
        length = len(self.nodes.rows) + 1
        is_complex = np.iscomplexobj(upper)
        data = np.empty(self.nnz, dtype=np.complex128 if is_complex else np.float64)
        at = self.node_at
        for c in range(k * k):
            w = np.take(upper, source[c], axis=1)  # (m, 4), edge-major like `slots`
            # each part written in place (`.real` of a real array is the array itself)
            data.real[at[c]] = np.bincount(slots, w.real.ravel(), length)[:-1]
            if is_complex:
                data.imag[at[c]] = np.bincount(slots, (w.imag * sign[c]).ravel(), length)[:-1]
        return data

    @cached_property
    def node_at(self) -> NDArray[np.signedinteger[Any]]:
        """(k^2, node-level entries): the data position of component a k + b of each
        node-level block entry (`position` inverted; one contiguous row per component, which
        the node-level sums scatter to)."""
        at = np.empty(self.nnz, dtype=self.position.dtype)
        at[np.asarray(self.position)] = np.arange(self.nnz, dtype=self.position.dtype)
        return np.ascontiguousarray(at.reshape(-1, self.k * self.k).T)

    @property
    def assembled_by_operator(self) -> bool:
        """True when matrices after the first `OPERATOR_AFTER` of a kind are assembled by the
        cached sparse operators (at most `OPERATOR_MAX` block entries, m 4 k^2), else every
        one is summed at the node level."""
        return len(self.nodes.q) * 4 * self.k * self.k <= OPERATOR_MAX

    @cached_property
    def targets(self) -> IntArray:
        """(m 4 k^2,) raveled from (m, 4 k^2): the data position of each upper-triangle entry of
        the edges' 2k x 2k blocks (`np.triu_indices(2k)` order), then of the mirror image below
        the diagonal of each off-diagonal one (same order, diagonal skipped); nnz for entries
        on the fixed node (dropped). The operators' layout, built with them."""
        k = self.k
        nnz = self.nnz
        at = np.empty(nnz + k * k, dtype=np.int64)  # node-level block entry -> data position
        at[:nnz] = self.node_at.T.reshape(-1)
        at[nnz:] = nnz  # the held pairs' slot (`NodePattern.slots`) and its components
        up_r, up_c, off = triangle(k)
        rows = np.concatenate([up_r, up_c[off]])
        cols = np.concatenate([up_c, up_r[off]])
        pair = 2 * (rows // k) + cols // k  # (end_r, end_c) as a flat index into (2, 2)
        slots = self.nodes.slots.reshape(-1, 4)
        entry = np.take(slots * (k * k), pair, axis=1)
        entry += (cols % k) * k + rows % k
        return np.take(at, entry.reshape(-1))

    @cached_property
    def operator(self) -> sp.csr_matrix | None:
        """S, sparse (nnz + 1, m k (2k + 1)): the map from the raveled upper triangles of the
        edges' real blocks to the matrix's data, which adds each entry at its place and each
        off-diagonal one again at its mirror; row nnz collects the entries on the held node,
        dropped. A sparse product sums in C what the node-level sums do in several passes.
        Built from `targets` in O(entries), no sort. None above `OPERATOR_MAX` entries, where
        its memory (12 bytes an entry) is not worth it and every matrix is summed at the node
        level instead."""
        return self._operator(complex_parts=False)

    @cached_property
    def complex_operator(self) -> sp.csr_matrix:
        """`operator` for complex blocks on their interleaved (real, imaginary) parts (the
        float64 view of the complex upper triangles), giving the interleaved parts of the
        data: a real part goes to an entry's place and its mirror, an imaginary part to the
        place and, negated, to the mirror (conjugation); a diagonal entry's imaginary part,
        rounding in a Hermitian product, is dropped. Built when a pattern assembles a complex
        matrix after `OPERATOR_AFTER` of them."""
        S = self._operator(complex_parts=True)
        assert S is not None, "no operator above OPERATOR_MAX entries"
        return S

    def _operator(self, complex_parts: bool) -> sp.csr_matrix | None:
        k = self.k
        if not self.assembled_by_operator:
            return None
        both = self.targets.reshape(-1, 4 * k * k)
        m = len(both)
        counts, layout, rows, values = _operator_layout(k, complex_parts)
        indptr = np.zeros(m * len(counts) + 1, dtype=np.int64)
        np.cumsum(np.tile(counts, m), out=indptr[1:])
        parts = 2 if complex_parts else 1
        index_type = np.int32 if parts * (self.nnz + 1) < np.iinfo(np.int32).max else np.int64
        indices = (parts * np.take(both, layout, axis=1) + rows).astype(index_type).ravel()
        shape = (parts * (self.nnz + 1), m * len(counts))
        # written column by column (no sort), kept row by row: the product then gathers
        # instead of scattering (cheaper on large Gauss-Newton systems)
        S = sp.csc_matrix((np.tile(values, m), indices, indptr.astype(index_type)), shape)
        return sp.csr_matrix(S)

    @cached_property
    def diagonal_at(self) -> IntArray:
        """(size,) the data position of each diagonal entry (every one is in the pattern)."""
        columns = np.repeat(np.arange(self.size), np.diff(self.indptr))
        at = np.flatnonzero(self.indices == columns)
        assert len(at) == self.size
        return at

    def diagonal(self, M: sp.csc_matrix) -> FloatArray:
        """The real diagonal of a matrix assembled in this pattern (`upper_matrix`)."""
        return np.asarray(M.data[self.diagonal_at].real, dtype=np.float64)

    def gather(self, full: NDArray) -> NDArray:
        """The reduced, permuted entries of a full node-major vector (n k,) or block (n k, r)."""
        full_at, reduced_at = self.kept
        f = np.asarray(full)
        out = np.empty((self.size, *f.shape[1:]), dtype=f.dtype)
        out[reduced_at] = f[full_at]
        return out

    @cached_property
    def kept(self) -> tuple[IntArray, IntArray]:
        """(the node-major positions of the unknowns not held, their reduced positions)."""
        full_at = np.flatnonzero(self.index >= 0)  # int64: NumPy converts other index types
        return full_at, self.index[full_at]  # on every use

    def expand(self, reduced: NDArray) -> NDArray:
        """The full node-major vector of a reduced one, zeros at the fixed node."""
        r = np.asarray(reduced)
        full_at, reduced_at = self.kept
        out = np.zeros((len(self.index), *r.shape[1:]), dtype=r.dtype)
        out[full_at] = r[reduced_at]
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


def node_rank(perm: IntArray, fixed: int) -> IntArray:
    """(n,) each node's position in the `perm` order with node `fixed` removed, -1 for it."""
    order = perm[perm != fixed] if fixed >= 0 else perm
    rank = np.full(len(perm), -1, dtype=np.int64)
    rank[order] = np.arange(len(order))
    return rank


def expand_rank(rank: IntArray, k: int) -> IntArray:
    """(n k,) the reduced position of every node-major unknown, k per node, -1 for a node of
    rank -1."""
    index = (k * rank)[:, None] + np.arange(k)[None, :]
    index[rank < 0] = -1
    return np.asarray(index.reshape(-1), dtype=np.int64)


@dataclass(frozen=True, eq=False)
class NodePattern:
    """The reduced, permuted node-level pattern of a graph with one node held, which every
    `BlockPattern` of the graph (k = 1, 2, 3) expands."""

    rank: IntArray
    """(n,) each node's position in the reduced order, -1 for the held node."""
    q: IntArray
    """(m, 2, 2) the node-level data position of each edge's (end, end) pair, -1 when either
    end is held."""
    rows: NDArray[np.signedinteger[Any]]
    """Node-level CSC row indices (sorted within each column; int32 while N^2 fits)."""
    ptr: IntArray
    """(N + 1,) node-level CSC column pointers."""

    @property
    def size(self) -> int:
        return int(len(self.ptr) - 1)

    @cached_property
    def slots(self) -> IntArray:
        """(4 m,) raveled from (m, 4): `q` with the held pairs sent to one slot past the last
        (len(rows)), which the node-level sums drop."""
        q4 = self.q.reshape(-1)
        return np.where(q4 < 0, len(self.rows), q4)


_NODE_PATTERNS: LRU[NodePattern] = LRU()


def node_pattern(i: IntArray, j: IntArray, n: int, fixed: int, ordering: Ordering) -> NodePattern:
    """The node-level pattern of edges (i, j) in `node_ordering`, node `fixed` removed (-1:
    none): one `np.unique` over the 4 m node pairs, cached by the structure."""
    key = (edges_key(i, j, n), fixed, ordering)
    hit = _NODE_PATTERNS.fetch(key)
    if hit is not None:
        return hit
    rank = node_rank(node_ordering(i, j, n, ordering), fixed)
    N = int(np.count_nonzero(rank >= 0))
    m = len(i)
    # the keys in 32 bits while N^2 fits: half the memory and a faster sort
    key_type: type[np.signedinteger[Any]] = (
        np.int32 if N * (N + 1) < np.iinfo(np.int32).max else np.int64)
    ri: NDArray[np.signedinteger[Any]] = rank[np.asarray(i)].astype(key_type, copy=False)
    rj: NDArray[np.signedinteger[Any]] = rank[np.asarray(j)].astype(key_type, copy=False)
    # the column-major keys c N + r of each edge's (end, end) pairs, (0, 0), (0, 1), (1, 0),
    # (1, 1) as (row end, column end), then the diagonal; a pair on the held node gets the
    # key N^2, which sorts after every real one (written on whole columns: no masks, no
    # broadcast views, whose short inner loops cost more than the arithmetic)
    lin = np.empty(4 * m + N, dtype=key_type)
    pairs = lin[: 4 * m].reshape(4, m)
    np.multiply(ri, N, out=pairs[0])
    pairs[1] = rj * N
    pairs[2], pairs[3] = pairs[0] + rj, pairs[1] + rj
    pairs[0] += ri
    pairs[1] += ri
    held = np.flatnonzero((ri < 0) | (rj < 0))
    if len(held):
        i_held, j_held = ri[held] < 0, rj[held] < 0
        on_held = np.stack([i_held, i_held | j_held, i_held | j_held, j_held])
        block = pairs[:, held]
        block[on_held] = N * N
        pairs[:, held] = block
    lin[4 * m:] = np.arange(N, dtype=key_type) * (N + 1)
    uniq, inverse = np.unique(lin, return_inverse=True)
    if len(held):
        uniq = uniq[:-1]  # the held pairs' key
    q4 = inverse[: 4 * m].reshape(4, m)
    if len(held):
        q4[:, held] = np.where(pairs[:, held] == N * N, -1, q4[:, held])
    q = np.ascontiguousarray(q4.T).reshape(m, 2, 2)
    counts = np.bincount(uniq // N, minlength=N)
    ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    return _NODE_PATTERNS.store(key, NodePattern(rank, q, uniq % N, ptr))


def block_pattern(
    i: IntArray, j: IntArray, n: int, k: int, fixed: int, ordering: Ordering = "auto"
) -> BlockPattern:
    """The `BlockPattern` of edges (i, j) with k unknowns per node, cached by the structure.

    The pattern is the node graph's (reduced, permuted) pattern with every entry expanded to a
    dense k x k block, so it is computed from the node-level pattern (`node_pattern`, shared by
    every k), never from the m (2k)^2 unknown pairs: as a block-sparse (BSR) matrix of the
    node pattern whose k x k blocks hold their own entries' positions, converted to CSR by
    SciPy (in C). The pattern is symmetric, so the CSR rows are the CSC columns, and the data
    says which node-level block entry lands where (`BlockPattern.position`).
    """
    key = (edges_key(i, j, n), k, fixed, ordering)
    hit = _PATTERNS.fetch(key)
    if hit is not None:
        return hit
    nodes = node_pattern(i, j, n, fixed, ordering)
    size = k * nodes.size
    entries = len(nodes.rows) * k * k
    position_type = np.int32 if entries < np.iinfo(np.int32).max else np.int64
    # block row c of the BSR matrix is node column c: its block (a, b) is the CSC entry of
    # column k c + a and row k r + b
    blocks = np.arange(entries, dtype=position_type).reshape(-1, k, k)
    csr = sp.bsr_matrix((blocks, nodes.rows, nodes.ptr), shape=(size, size)).tocsr()
    # SciPy keeps int32 indices while they fit and would convert int64 ones on every matrix
    digest = hashlib.blake2b(key[0] + repr(key[1:]).encode(), digest_size=16).digest()
    pattern = BlockPattern(
        n, k, fixed, expand_rank(nodes.rank, k), csr.indptr, csr.indices, csr.data, nodes,
        digest,
    )
    return _PATTERNS.store(key, pattern)


def clear_caches() -> None:
    """Forget every cached ordering and pattern (and `sparse_solve`'s symbolic factors)."""
    _ORDERINGS.clear()
    _ADJACENCIES.clear()
    _EDGE_KEYS.clear()
    _NODE_PATTERNS.clear()
    _PATTERNS.clear()
    clear_symbolic_cache()
