"""Alternative transforms of each edge: parallel edges and 2- and 3-edge paths (paper section 6).

For edge e = (i, j) with measured T_ij, the paper's example composes nine transforms from node
i to node j: parallel edges between i and j, paths i-k-j (T_ik T_kj) and paths i-k-l-j
(T_ik T_kl T_lj). Every edge is used in both directions (T_ba = T_ab^-1), as two half-edges.

Everything is vectorised over edges with numpy gathers: the half-edges are sorted once into a
CSR adjacency (`Adjacency`), ragged rows are expanded with `np.repeat`, and paths are found by
joining keys (query edge, meeting node) with `np.searchsorted`:

- parallel: edges with the same unordered pair (i, j) as e, other than e;
- 2-paths: half-edges a out of i and c out of j meeting at k (i -a-> k <-c- j), k not i or j;
- 3-paths: a out of i, then b out of k = dst(a), meeting a half-edge c out of j at l = dst(b),
  with k, l not i or j (so the three edges are distinct and differ from e).

Bound: paths leave a node only along its `max_degree` = D half-edges of lowest prior outlier
probability (ties: odometry first, then edge order), so each edge builds at most D partial
2-paths and D^2 partial 3-paths from i and D half-edges from j before the joins; the joined
candidates are at most D (2-paths) and D^2 (3-paths) times the multiplicity of parallel edges.
A hub of degree 1000 costs no more than a node of degree D. Of each length at most `max_paths`
per edge are kept, those with the lowest summed prior probability (ties: fewer non-odometry
edges, then enumeration order); only those are composed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from linslam import se2
from linslam.graph import PoseGraph
from linslam.information import covariances
from linslam.types import BoolArray, FloatArray, IntArray

#: longest path `alternatives` composes (3 is the paper's; 4 and 5 are beyond the paper)
MAX_LENGTH = 5


@dataclass(frozen=True)
class Adjacency:
    """Half-edges of the supporting edges in CSR order, each row capped at `max_degree`."""

    indptr: IntArray
    """Row pointers (n + 1,): half-edges out of node u are indptr[u]:indptr[u + 1]."""
    dst: IntArray
    """Node each half-edge leads to."""
    edge: IntArray
    """Graph edge of each half-edge."""
    transform: FloatArray
    """(h, 3) pose of dst in the frame of the row's node (the measurement or its inverse)."""
    prior: FloatArray
    """Prior outlier probability of the half-edge's edge."""
    loop: IntArray
    """1 for a non-odometry edge, 0 for odometry (the tie-break of path selection)."""
    cov: FloatArray
    """(6, h) first-order covariance of `transform` in the row's frame (rows `XX`..`YT`)."""


def odometry_mask(graph: PoseGraph) -> BoolArray:
    """Edges between consecutive poses (|i - j| = 1): what the removal treats as odometry."""
    return np.abs(graph.j - graph.i) == 1


def build_adjacency(
    graph: PoseGraph, support: BoolArray, prior: FloatArray, max_degree: int
) -> Adjacency:
    """The capped CSR adjacency of the edges selected by `support`, built once per pass."""
    s = np.flatnonzero(support)
    src = np.concatenate([graph.i[s], graph.j[s]])
    dst = np.concatenate([graph.j[s], graph.i[s]])
    edge = np.concatenate([s, s])
    meas = graph.measurement[s]
    transform = np.concatenate([meas, se2.inverse(meas)])
    forward = measurement_covariance(meas, sym6(covariances(graph.information[s])))
    cov = np.concatenate([forward, inverse_covariance(meas, forward)], axis=1)
    loop = (~odometry_mask(graph)[edge]).astype(np.int64)
    p = prior[edge]
    order = np.lexsort((edge, loop, p, src))
    src, dst, edge, transform, loop, p, cov = (
        src[order], dst[order], edge[order], transform[order], loop[order], p[order],
        cov[:, order],
    )
    counts = np.bincount(src, minlength=graph.n_poses)
    starts = np.cumsum(counts) - counts
    keep = np.arange(len(src)) - starts[src] < max_degree
    capped = np.minimum(counts, max_degree)
    indptr = np.concatenate([[0], np.cumsum(capped)]).astype(np.int64)
    return Adjacency(
        indptr, dst[keep], edge[keep], transform[keep], p[keep], loop[keep], cov[:, keep]
    )


#: a covariance of (x, y, theta) is stored as six contiguous rows (6, K): the entries below
XX, YY, TT, XY, XT, YT = range(6)


def sym6(C: FloatArray) -> FloatArray:
    """(K, 3, 3) symmetric matrices as the (6, K) rows xx, yy, tt, xy, xt, yt."""
    return np.ascontiguousarray(
        np.stack([C[:, 0, 0], C[:, 1, 1], C[:, 2, 2], C[:, 0, 1], C[:, 0, 2], C[:, 1, 2]])
    )


def _rotate(c: FloatArray, s: FloatArray, C: FloatArray) -> FloatArray:
    """blockdiag(R, 1) C blockdiag(R, 1)^T for R the rotation (c, -s; s, c), on (6, K) rows."""
    xx, yy, tt, xy, xt, yt = C
    return np.stack([
        c * c * xx - 2 * c * s * xy + s * s * yy,
        s * s * xx + 2 * c * s * xy + c * c * yy,
        tt,
        c * s * (xx - yy) + (c * c - s * s) * xy,
        c * xt - s * yt,
        s * xt + c * yt,
    ])


def _shear(u: FloatArray, v: FloatArray, C: FloatArray) -> FloatArray:
    """J C J^T for J = (1, 0, u; 0, 1, v; 0, 0, 1) (a heading error moving the translation),
    on (6, K) rows."""
    xx, yy, tt, xy, xt, yt = C
    return np.stack([
        xx + 2 * u * xt + u * u * tt,
        yy + 2 * v * yt + v * v * tt,
        tt,
        xy + u * yt + v * xt + u * v * tt,
        xt + u * tt,
        yt + v * tt,
    ])


def measurement_covariance(meas: FloatArray, tangent_cov: FloatArray) -> FloatArray:
    """Covariance (6, K) of (x, y, theta) of measurements z Exp(delta), delta ~ N(0, C) with
    C given as (6, K) rows, to first order (delta's translation is rotated by z's rotation)."""
    return _rotate(np.cos(meas[..., 2]), np.sin(meas[..., 2]), tangent_cov)


def inverse_covariance(T: FloatArray, cov: FloatArray) -> FloatArray:
    """Covariance of the parameters of T^-1 = (-R^T t, -theta) given that of T's.

    The Jacobian is -blockdiag(R^T, 1) (1, 0, y; 0, 1, -x; 0, 0, 1); the overall sign cancels.
    """
    c, s = np.cos(T[..., 2]), np.sin(T[..., 2])
    return _rotate(c, -s, _shear(T[..., 1], -T[..., 0], cov))


def compose_covariance(
    T_a: FloatArray, cov_a: FloatArray, T_b: FloatArray, cov_b: FloatArray
) -> FloatArray:
    """Covariance of the parameters of T_a T_b (independent errors), to first order:
    t = t_a + R_a t_b, theta = theta_a + theta_b."""
    c, s = np.cos(T_a[..., 2]), np.sin(T_a[..., 2])
    bx, by = T_b[..., 0], T_b[..., 1]
    return _shear(-(s * bx + c * by), c * bx - s * by, cov_a) + _rotate(c, s, cov_b)


def expand_rows(indptr: IntArray, rows: IntArray) -> tuple[IntArray, IntArray]:
    """(q, h): for each query q, every CSR entry h of row rows[q] (ragged, vectorised)."""
    start = indptr[rows]
    count = indptr[rows + 1] - start
    q = np.repeat(np.arange(len(rows)), count)
    offset = np.arange(len(q)) - np.repeat(np.cumsum(count) - count, count)
    return q, start[q] + offset


def join(left: IntArray, right: IntArray) -> tuple[IntArray, IntArray]:
    """(li, ri): every pair of positions with left[li] == right[ri] (a vectorised equi-join)."""
    order = np.argsort(right, kind="stable")
    ordered = right[order]
    first = run_starts(ordered)  # what np.unique would find, without sorting again
    count = np.diff(np.r_[first, len(ordered)])
    keys = ordered[first]
    slot = np.minimum(np.searchsorted(keys, left), max(len(keys) - 1, 0))
    hit = keys[slot] == left if len(keys) else np.zeros(len(left), dtype=bool)
    li = np.flatnonzero(hit)
    lo, cnt = first[slot[li]], count[slot[li]]
    li = np.repeat(li, cnt)
    offset = np.arange(len(li)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    return li, order[np.repeat(lo, cnt) + offset]


def run_starts(sorted_keys: IntArray) -> IntArray:
    """Positions where each run of equal keys of a sorted array begins."""
    if len(sorted_keys) == 0:
        return np.zeros(0, dtype=np.int64)
    return np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])


def group_rank(sorted_keys: IntArray) -> IntArray:
    """Position of each entry within its run of equal keys (the keys sorted)."""
    n = len(sorted_keys)
    starts = run_starts(sorted_keys)
    sizes = np.diff(np.r_[starts, n])
    return np.arange(n) - np.repeat(starts, sizes)


def best_per_query(query: IntArray, cost: FloatArray, loops: IntArray, limit: int) -> IntArray:
    """Positions of the (at most) `limit` lowest-cost candidates of each query, by query.

    Costs are compared rounded to 1e-9 so that equal sums reached in different orders tie
    (0.1 + 0.2 + 0.3 != 0.2 + 0.2 + 0.2 in floating point) and the tie-break decides."""
    order = np.lexsort((loops, np.round(cost, 9), query))
    return order[group_rank(query[order]) < limit]


@dataclass(frozen=True)
class Alternatives:
    """The alternative transforms T_ij^k of the query edges, one row per alternative."""

    edge: IntArray
    """Query edge each alternative belongs to."""
    length: IntArray
    """Number of edges composed: 1 (a parallel edge), 2, 3, ... up to `max_length`."""
    transform: FloatArray
    """(K, 3) the composed pose of j in the frame of i."""
    prior_sum: FloatArray
    """Sum of the prior outlier probabilities of the composed edges."""
    cov: FloatArray
    """(6, K) first-order covariance of `transform` in frame i (rows `XX`..`YT`)."""
    path: IntArray
    """(K, MAX_LENGTH) graph edges composed, in order from i to j; -1 pads shorter paths."""


def _parallel(
    graph: PoseGraph, support: BoolArray, prior: FloatArray, max_paths: int, query: IntArray
) -> Alternatives:
    n = graph.n_poses
    lo_node, hi_node = np.minimum(graph.i, graph.j), np.maximum(graph.i, graph.j)
    key = lo_node * n + hi_node
    s = np.flatnonzero(support)
    q, r = join(key[query], key[s])
    q, other = query[q], s[r]
    q, other = q[other != q], other[other != q]
    loops = (~odometry_mask(graph)[other]).astype(np.int64)
    sel = best_per_query(q, prior[other], loops, max_paths)
    q, other = q[sel], other[sel]
    meas = graph.measurement[other]
    same = graph.i[other] == graph.i[q]
    transform = np.where(same[:, None], meas, se2.inverse(meas))
    forward = measurement_covariance(meas, sym6(covariances(graph.information[other])))
    cov = np.where(same, forward, inverse_covariance(meas, forward))
    path = np.full((len(q), MAX_LENGTH), -1, dtype=np.int64)
    path[:, 0] = other
    return Alternatives(q, np.ones(len(q), np.int64), transform, prior[other], cov, path)


@dataclass(frozen=True)
class Level:
    """Simple partial paths of one depth out of every node, grouped by their start node."""

    indptr: IntArray
    """(n + 1,): the paths out of node u are indptr[u]:indptr[u + 1]."""
    node: IntArray
    """Last node of each path."""
    hop: IntArray
    """Half-edge of the last hop."""
    parent: IntArray
    """Index of the path one hop shorter in the previous level (-1 at depth 1)."""
    cost: FloatArray
    """Summed prior outlier probability of the path's edges."""
    loops: IntArray
    """Number of non-odometry edges on the path."""


def node_frontier(adj: Adjacency, n: int, depth: int) -> list[Level]:
    """Levels 1..`depth` of simple partial paths out of every node (built once per node, not
    per edge; each path's nodes after the start are distinct and differ from the start)."""
    levels: list[Level] = []
    start, h = expand_rows(adj.indptr, np.arange(n))
    parent = np.full(len(h), -1, dtype=np.int64)
    cost, loops = adj.prior[h], adj.loop[h]
    for d in range(depth):
        if d > 0:
            prev = levels[-1]
            parent, h = expand_rows(adj.indptr, prev.node)
            start = start[parent]
            node = adj.dst[h]
            ok = node != start
            back = parent
            for older in reversed(levels[:-1]):  # the nodes before the previous one
                back = prev.parent[back]
                ok &= node != older.node[back]
                prev = older
            parent, h, start = parent[ok], h[ok], start[ok]
            cost = levels[-1].cost[parent] + adj.prior[h]
            loops = levels[-1].loops[parent] + adj.loop[h]
        node = adj.dst[h]
        indptr = np.concatenate([[0], np.cumsum(np.bincount(start, minlength=n))])
        levels.append(Level(indptr.astype(np.int64), node, h, parent, cost, loops))
    return levels


def _walk(levels: list[Level], depth: int, index: IntArray, field: str) -> list[IntArray]:
    """`field` ("hop" or "node") of each step of the depth-`depth` paths `index`, in order."""
    out = []
    for d in range(depth - 1, -1, -1):
        out.append(getattr(levels[d], field)[index])
        index = levels[d].parent[index]
    return out[::-1]


def path_hops(levels: list[Level], depth: int, index: IntArray) -> list[IntArray]:
    """The half-edges, from the start, of the depth-`depth` paths `index`."""
    return _walk(levels, depth, index, "hop")


def path_nodes(levels: list[Level], depth: int, index: IntArray) -> list[IntArray]:
    """The nodes after the start of the depth-`depth` paths `index`, in order."""
    return _walk(levels, depth, index, "node")


def _empty() -> Alternatives:
    z = np.zeros(0, dtype=np.int64)
    return Alternatives(
        z, z, np.zeros((0, 3)), np.zeros(0), np.zeros((6, 0)), np.zeros((0, MAX_LENGTH), z.dtype)
    )


def alternatives(
    graph: PoseGraph,
    support: BoolArray,
    prior: FloatArray,
    max_paths: int,
    max_degree: int,
    max_length: int = 3,
    query: IntArray | None = None,
) -> Alternatives:
    """Parallel edges and simple paths of 2..`max_length` edges between the endpoints of every
    edge of `graph` (or of the edges `query`), composed only from the edges in `support` (the
    tested edge never supports itself). A path of L edges is the join of a partial path of
    ceil(L/2) edges out of i with one of floor(L/2) edges out of j at their last node."""
    if graph.n_edges == 0:
        return _empty()
    if not 1 <= max_length <= MAX_LENGTH:
        raise ValueError(f"max_length must be in 1..{MAX_LENGTH}, got {max_length}")
    n = graph.n_poses
    adj = build_adjacency(graph, support, prior, max_degree)
    query = np.arange(graph.n_edges) if query is None else np.asarray(query, dtype=np.int64)
    qi, qj = graph.i[query], graph.j[query]
    parts = [_parallel(graph, support, prior, max_paths, query)]
    levels = node_frontier(adj, n, (max_length + 1) // 2)
    for length in range(2, max_length + 1):
        dl, dr = (length + 1) // 2, length // 2
        L, R = levels[dl - 1], levels[dr - 1]
        lq, lf = expand_rows(L.indptr, qi)  # partial paths out of i ...
        ok = L.node[lf] != qj[lq]  # ... not ending at j
        lq, lf = lq[ok], lf[ok]
        rq, rf = expand_rows(R.indptr, qj)
        ok = R.node[rf] != qi[rq]
        rq, rf = rq[ok], rf[ok]
        li, ri = join(lq * n + L.node[lf], rq * n + R.node[rf])
        q, lf, rf = lq[li], lf[li], rf[ri]
        # simple paths only: no intermediate node is i, j, or on both halves
        lnodes = path_nodes(levels, dl, lf)[:-1]
        rnodes = path_nodes(levels, dr, rf)[:-1]
        ok = np.ones(len(q), dtype=bool)
        for a in lnodes:
            ok &= a != qj[q]
            for b in rnodes:
                ok &= a != b
        for b in rnodes:
            ok &= b != qi[q]
        q, lf, rf = q[ok], lf[ok], rf[ok]
        sel = best_per_query(q, L.cost[lf] + R.cost[rf], L.loops[lf] + R.loops[rf], max_paths)
        q, lf, rf = q[sel], lf[sel], rf[sel]
        parts.append(
            _compose(adj, query[q], path_hops(levels, dl, lf), path_hops(levels, dr, rf))
        )
    return concatenate(parts)


def concatenate(parts: list[Alternatives]) -> Alternatives:
    """The rows of several `Alternatives` in one."""
    return Alternatives(
        np.concatenate([p.edge for p in parts]),
        np.concatenate([p.length for p in parts]),
        np.concatenate([p.transform for p in parts]),
        np.concatenate([p.prior_sum for p in parts]),
        np.concatenate([p.cov for p in parts], axis=1),
        np.concatenate([p.path for p in parts]),
    )


def subset(alt: Alternatives, rows: BoolArray) -> Alternatives:
    """The selected rows of `alt`."""
    return Alternatives(
        alt.edge[rows], alt.length[rows], alt.transform[rows], alt.prior_sum[rows],
        alt.cov[:, rows], alt.path[rows],
    )


def _compose(
    adj: Adjacency, q: IntArray, left: list[IntArray], right: list[IntArray]
) -> Alternatives:
    """Compose the selected paths: the hops out of i forward, then the hops out of j composed
    and inverted."""
    hops = left + right
    cost = sum((adj.prior[h] for h in hops), np.zeros(len(q)))
    T_i, C_i = _chain(adj, left)
    T_j, C_j = _chain(adj, right)
    T = se2.compose(T_i, se2.inverse(T_j))
    C = compose_covariance(T_i, C_i, se2.inverse(T_j), inverse_covariance(T_j, C_j))
    path = np.full((len(q), MAX_LENGTH), -1, dtype=np.int64)
    for k, h in enumerate(left + right[::-1]):
        path[:, k] = adj.edge[h]
    return Alternatives(q, np.full(len(q), len(hops), np.int64), T, cost, C, path)


def _chain(adj: Adjacency, hops: list[IntArray]) -> tuple[FloatArray, FloatArray]:
    """The composition of the hops' transforms and its covariance."""
    T, C = adj.transform[hops[0]], adj.cov[:, hops[0]]
    for h in hops[1:]:
        T, C = se2.compose(T, adj.transform[h]), compose_covariance(
            T, C, adj.transform[h], adj.cov[:, h]
        )
    return T, C
