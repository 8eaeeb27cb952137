"""Path enumeration (`linslam.outliers.paths`) against a brute-force reference."""

from __future__ import annotations

import numpy as np
import pytest

from linslam import se2
from linslam.outliers.paths import (
    alternatives,
    build_adjacency,
    compose_covariance,
    inverse_covariance,
    measurement_covariance,
    odometry_mask,
    sym6,
)
from tests.linslam.linear.builders import graph_from_truth, random_walk


def small_graph(seed: int = 0, n: int = 12, extra: int = 22):
    """A chain plus random extra edges, some of them parallel or reversed duplicates."""
    rng = np.random.default_rng(seed)
    truth = random_walk(n, rng)
    i = list(range(n - 1))
    j = list(range(1, n))
    for _ in range(extra):
        a, b = rng.choice(n, 2, replace=False)
        i.append(int(a))
        j.append(int(b))
    i.append(4)  # a parallel of odometry edge 3 -> 4, reversed
    j.append(3)
    info = np.stack([np.diag(rng.uniform(50, 500, 3)) for _ in i])
    graph = graph_from_truth(truth, np.array(i), np.array(j), info, noise_rng=rng)
    prior = rng.choice([0.1, 0.2, 0.3], size=graph.n_edges)
    return graph, prior


def brute_force_paths(graph, e: int, max_length: int) -> list[tuple[tuple[int, ...], np.ndarray]]:
    """Every simple path from i to j of 1..max_length edges avoiding edge e (DFS)."""
    i, j = int(graph.i[e]), int(graph.j[e])
    out_of: dict[int, list[tuple[int, int, np.ndarray]]] = {}
    for f in range(graph.n_edges):
        if f == e:
            continue
        a, b, z = int(graph.i[f]), int(graph.j[f]), graph.measurement[f]
        out_of.setdefault(a, []).append((f, b, z))
        out_of.setdefault(b, []).append((f, a, se2.inverse(z)))
    out = []

    def dfs(node: int, visited: list[int], edges: list[int], T: np.ndarray) -> None:
        if len(edges) == max_length:
            return
        for f, b, z in out_of.get(node, []):
            if f in edges or b in visited:
                continue
            T_next = se2.compose(T, z)
            if b == j:
                out.append((tuple(edges + [f]), T_next))
            elif b != i:
                dfs(b, visited + [b], edges + [f], T_next)

    dfs(i, [i], [], np.zeros(3))
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("max_length", [3, 5])
def test_vectorised_paths_equal_the_brute_force_set(seed, max_length):
    graph, prior = small_graph(seed)
    support = np.ones(graph.n_edges, dtype=bool)
    alt = alternatives(graph, support, prior, 10_000, 10_000, max_length)
    for e in range(graph.n_edges):
        ref = brute_force_paths(graph, e, max_length)
        mine = alt.path[alt.edge == e]
        got = sorted(tuple(int(x) for x in row if x >= 0) for row in mine)
        assert got == sorted(p for p, _ in ref), f"edge {e}"
        by_path = {p: T for p, T in ref}
        for row, T in zip(mine, alt.transform[alt.edge == e], strict=True):
            expect = by_path[tuple(int(x) for x in row if x >= 0)]
            np.testing.assert_allclose(T[:2], expect[:2], atol=1e-9)
            assert abs(se2.wrap_angle(T[2] - expect[2])) < 1e-9
        lengths = alt.length[alt.edge == e]
        assert np.all(lengths == (mine >= 0).sum(axis=1))
        sums = alt.prior_sum[alt.edge == e]
        np.testing.assert_allclose(sums, [prior[r[r >= 0]].sum() for r in mine])


def test_selection_keeps_the_lowest_summed_prior_of_each_length():
    graph, prior = small_graph(3, n=14, extra=30)
    support = np.ones(graph.n_edges, dtype=bool)
    k = 2
    alt = alternatives(graph, support, prior, k, 10_000, 3)
    odo = odometry_mask(graph)
    for e in range(graph.n_edges):
        ref = brute_force_paths(graph, e, 3)
        for L in (1, 2, 3):
            keys = sorted(
                (round(prior[list(p)].sum(), 9), int((~odo[list(p)]).sum()))
                for p, _ in ref
                if len(p) == L
            )
            sel = (alt.edge == e) & (alt.length == L)
            got = sorted(
                (round(prior[r[r >= 0]].sum(), 9), int((~odo[r[r >= 0]]).sum()))
                for r in alt.path[sel]
            )
            assert got == keys[:k], f"edge {e} length {L}"


def test_support_mask_excludes_edges_from_every_path():
    graph, prior = small_graph(4)
    support = np.ones(graph.n_edges, dtype=bool)
    support[[2, 5, 13]] = False
    alt = alternatives(graph, support, prior, 10_000, 10_000, 3)
    used = alt.path[alt.path >= 0]
    assert not np.isin(used, [2, 5, 13]).any()
    assert set(np.unique(alt.edge)) >= {2, 5}  # removed edges are still tested


def test_hub_rows_are_capped_at_max_degree():
    # a star: every spoke pair is joined through the hub; a cap of D bounds what leaves it
    n = 60
    rng = np.random.default_rng(5)
    truth = np.c_[rng.uniform(-5, 5, (n, 2)), rng.uniform(-3, 3, n)]
    i = np.zeros(n - 1, dtype=np.int64)
    j = np.arange(1, n)
    graph = graph_from_truth(truth, np.r_[i, j[:-1]], np.r_[j, j[1:]])
    prior = np.full(graph.n_edges, 0.2)
    D = 5
    adj = build_adjacency(graph, np.ones(graph.n_edges, dtype=bool), prior, D)
    assert np.diff(adj.indptr).max() == D
    alt = alternatives(graph, np.ones(graph.n_edges, dtype=bool), prior, 100, D, 3)
    # a 3-path that reaches the hub after its first edge leaves it along a kept half-edge
    hub_edges = adj.edge[adj.indptr[0] : adj.indptr[1]]
    three = alt.path[alt.length == 3]
    start = graph.i[alt.edge[alt.length == 3]]
    first = three[:, 0]
    second_node = np.where(graph.i[first] == start, graph.j[first], graph.i[first])
    via_hub = second_node == 0
    assert via_hub.any()
    assert np.isin(three[via_hub, 1], hub_edges).all()
    # and no edge has more than D (from i) x D (from j) candidates of each length
    counts = np.bincount(alt.edge, minlength=graph.n_edges)
    assert counts.max() <= 1 + 2 * 100


def numeric_jacobian(f, x, eps=1e-6):
    J = np.zeros((3, 3))
    for k in range(3):
        d = np.zeros(3)
        d[k] = eps
        J[:, k] = (f(x + d) - f(x - d)) / (2 * eps)
    return J


def as6(C):
    return sym6(C[None])[:, 0]


@pytest.mark.parametrize("seed", range(5))
def test_covariance_propagation_matches_numeric_jacobians(seed):
    rng = np.random.default_rng(seed)
    A, B = rng.normal(size=3) * [3, 3, 2], rng.normal(size=3) * [3, 3, 2]
    M = rng.normal(size=(2, 3, 3))
    Ca, Cb = M[0] @ M[0].T, M[1] @ M[1].T
    Ja = numeric_jacobian(lambda a: se2.compose(a, B), A)
    Jb = numeric_jacobian(lambda b: se2.compose(A, b), B)
    got = compose_covariance(A, as6(Ca), B, as6(Cb))
    np.testing.assert_allclose(got, as6(Ja @ Ca @ Ja.T + Jb @ Cb @ Jb.T), atol=1e-7)
    Ji = numeric_jacobian(se2.inverse, A)
    np.testing.assert_allclose(inverse_covariance(A, as6(Ca)), as6(Ji @ Ca @ Ji.T), atol=1e-7)
    Jm = numeric_jacobian(lambda d: se2.compose(A, se2.exp(d)), np.zeros(3))
    np.testing.assert_allclose(
        measurement_covariance(A, as6(Ca)), as6(Jm @ Ca @ Jm.T), atol=1e-7
    )
