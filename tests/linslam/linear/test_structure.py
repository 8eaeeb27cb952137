"""One ordering per graph: the reused-ordering systems agree with dense reference solves."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from linslam import se2
from linslam.cost import edge_residuals
from linslam.linear import structure
from linslam.linear.backend import solve_anchored
from linslam.linear.equations import build_edge_equations, substitute_nodes
from linslam.linear.equations import stack as stack_systems
from linslam.linear.gauss_newton import (
    assemble_normal,
    factor_edge_system,
    gauss_newton_delta,
    refine_positions_linear,
)
from linslam.linear.sparse_solve import _SYMBOLIC, cholmod_available, factorize
from tests.linslam.linear.builders import grid_with_loops, tree_with_chords

needs_cholmod = pytest.mark.skipif(not cholmod_available(), reason="scikit-sparse not installed")
ORDERINGS = ["auto", "amd", "metis", "nesdis", "colamd", "natural", "cheapest"]
CASES = [("scipy", "amd")] + [pytest.param("cholmod", o, marks=needs_cholmod) for o in ORDERINGS]


def noisy_graph(seed: int = 0, n: int = 30, chords: int = 25):
    rng = np.random.default_rng(seed)
    return tree_with_chords(n, chords, rng, noise_rng=rng)


def dense_step(Ai, Aj, W, r, i, j, n, fixed):
    """argmin_x sum ||Ai x_i + Aj x_j + r||^2_W with x_fixed = 0, by dense lstsq."""
    k = Ai.shape[2]
    m, d = r.shape
    rows = np.zeros((m * d, n * k))
    for e in range(m):
        Lw = np.linalg.cholesky(W[e]).T  # W = Lw^T Lw
        rows[e * d : e * d + d, k * i[e] : k * i[e] + k] += Lw @ Ai[e]
        rows[e * d : e * d + d, k * j[e] : k * j[e] + k] += Lw @ Aj[e]
    rhs = -np.concatenate([np.linalg.cholesky(W[e]).T @ r[e] for e in range(m)])
    free = np.ones(n * k, dtype=bool)
    free[k * fixed : k * fixed + k] = False
    x = np.zeros(n * k)
    x[free] = np.linalg.lstsq(rows[:, free], rhs, rcond=None)[0]
    return x


@pytest.mark.parametrize(("solver", "ordering"), CASES)
@pytest.mark.parametrize("k", [2, 3])
def test_edge_systems_match_dense_lstsq(solver, ordering, k):
    g = noisy_graph(1)
    rng = np.random.default_rng(5)
    m, n = g.n_edges, g.n_poses
    Ai, Aj = rng.normal(size=(m, k, k)), rng.normal(size=(m, k, k))
    r = rng.normal(size=(m, k))
    W = g.information[:, :k, :k]
    x = factor_edge_system(g.i, g.j, n, Ai, Aj, W, r, 7, solver, ordering).step()
    ref = dense_step(Ai, Aj, g.information[:, :k, :k], r, g.i, g.j, n, 7)
    assert np.allclose(x, ref, atol=1e-9 * np.abs(ref).max())
    assert np.all(x[k * 7 : k * 7 + k] == 0)


@pytest.mark.parametrize(("solver", "ordering"), CASES)
@pytest.mark.parametrize(("k", "fixed"), [(3, 4), (2, 0), (1, 9), (3, -1), (2, 29), (1, 29)])
def test_pattern_matrix_equals_the_sliced_normal_matrix(solver, ordering, k, fixed):
    g = noisy_graph(2)
    rng = np.random.default_rng(6)
    m, n = g.n_edges, g.n_poses
    Ai, Aj = rng.normal(size=(m, k, k)), rng.normal(size=(m, k, k))
    W = g.information[:, :k, :k]
    H_full, _ = assemble_normal(g.i, g.j, Ai, Aj, W, np.zeros((m, k)), n)
    order = ordering if solver == "cholmod" else "natural"
    pattern = structure.block_pattern(g.i, g.j, n, k, fixed, order)
    from linslam.linear.gauss_newton import edge_normal_blocks

    H = pattern.matrix(edge_normal_blocks(Ai, Aj, W)).toarray()
    keep = pattern.index >= 0
    ref = H_full.toarray()[np.ix_(keep, keep)]
    got = H[np.ix_(pattern.index[keep], pattern.index[keep])]
    assert np.allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    assert np.array_equal(H, H.T)  # exactly symmetric
    # the ordering is a permutation of the free unknowns, node blocks kept together
    assert sorted(pattern.index[keep]) == list(range(pattern.size))
    assert np.all(np.diff(pattern.index.reshape(n, k)[np.arange(n) != fixed], axis=1) == 1)
    assert np.array_equal(keep, np.repeat(np.arange(n) != fixed, k))


@pytest.mark.parametrize(("solver", "ordering"), CASES)
@pytest.mark.parametrize("with_gps", [False, True])
def test_virtual_system_matches_dense_lstsq(solver, ordering, with_gps):
    g = noisy_graph(3)
    L, anchor = 2.0, 5
    system = build_edge_equations(g, L, "division_free")
    if with_gps:  # rows on node positions: the generic (non-block) path
        rng = np.random.default_rng(7)
        E = sp.random(6, g.n_poses, density=0.3, random_state=rng) + 0j
        system = stack_systems(system, substitute_nodes(E, rng.normal(size=6) + 0j, np.ones(6)))
    sol = solve_anchored(system, anchor, L, solver, ordering, (g.i, g.j))
    A = system.matrix.toarray()
    sw = np.sqrt(system.weight)[:, None]
    free = np.ones(A.shape[1], dtype=bool)
    free[[2 * anchor, 2 * anchor + 1]] = False
    unit = np.array([L, 1j * L])
    b1 = -A[:, ~free] @ unit
    targets = np.stack([b1, system.rhs], axis=1)
    ref = np.linalg.lstsq(sw * A[:, free], sw * targets, rcond=None)[0]
    assert np.allclose(sol.virtual1[free], ref[:, 0], atol=1e-9 * np.abs(ref).max())
    assert np.allclose(sol.virtual1[~free], unit)
    if with_gps:
        assert np.allclose(sol.virtual0[free], ref[:, 1], atol=1e-9 * np.abs(ref).max())
    for rho in (0.5, 3.0):  # the residual the solve keeps is A v(rho) - rhs
        direct = A @ (sol.virtual0 + rho * sol.virtual1) - system.rhs
        np.testing.assert_allclose(sol.residual(system, rho), direct, rtol=0,
                                   atol=1e-12 * (1 + np.abs(direct).max()))


@needs_cholmod
@pytest.mark.parametrize("ordering", ORDERINGS)
def test_refine_and_gauss_newton_agree_across_orderings_and_with_scipy(ordering):
    g = noisy_graph(4)
    rng = np.random.default_rng(8)
    theta = g.truth[:, 2] + rng.normal(0, 0.02, g.n_poses)
    p_ref = refine_positions_linear(g, theta, 2, 0j, "scipy")
    p = refine_positions_linear(g, theta, 2, 0j, "cholmod", ordering=ordering)
    assert np.allclose(p, p_ref, atol=1e-10)
    poses = se2.from_complex(p, np.exp(1j * theta))
    d_ref = gauss_newton_delta(g, poses, 2, "scipy")
    d = gauss_newton_delta(g, poses, 2, "cholmod", ordering=ordering)
    assert np.allclose(d, d_ref, atol=1e-10)
    assert np.abs(edge_residuals(g, poses)).max() > 0  # a real step, not a zero one


@needs_cholmod
def test_refactorization_with_new_values_equals_a_fresh_factorization():
    g = noisy_graph(5)
    rng = np.random.default_rng(9)
    m, n, k = g.n_edges, g.n_poses, 3
    structure.clear_caches()
    Ai, Aj, r = rng.normal(size=(m, k, k)), rng.normal(size=(m, k, k)), rng.normal(size=(m, k))
    factor_edge_system(g.i, g.j, n, Ai, Aj, g.information, r, 0, "cholmod").step()
    cached = len(_SYMBOLIC)
    # same structure, new values: the cached symbolic analysis is reused (no new entry)
    Ai2, Aj2, r2 = rng.normal(size=(m, k, k)), rng.normal(size=(m, k, k)), rng.normal(size=(m, k))
    x_reused = factor_edge_system(g.i, g.j, n, Ai2, Aj2, g.information, r2, 0, "cholmod").step()
    assert len(_SYMBOLIC) == cached
    structure.clear_caches()
    x_fresh = factor_edge_system(g.i, g.j, n, Ai2, Aj2, g.information, r2, 0, "cholmod").step()
    assert np.array_equal(x_reused, x_fresh)
    # and an earlier factorization is not disturbed by a later one of the same pattern
    M1 = sp.csc_matrix(sp.diags(rng.uniform(1, 2, 20)) + sp.eye(20, k=1) * 0.1
                       + sp.eye(20, k=-1) * 0.1)
    M2 = sp.csc_matrix(M1 * 3.0)
    f1 = factorize(M1, "cholmod")
    f2 = factorize(M2, "cholmod")
    b = rng.normal(size=20)
    assert np.allclose(f1.solve(b), np.linalg.solve(M1.toarray(), b))
    assert np.allclose(f2.solve(b), np.linalg.solve(M2.toarray(), b))


def test_block_index_orders_nodes_and_drops_the_fixed_one():
    perm = np.array([3, 0, 2, 1])
    index = structure.expand_rank(structure.node_rank(perm, 2), 2)
    # order without node 2: 3, 0, 1 -> node 3 at 0-1, node 0 at 2-3, node 1 at 4-5
    assert index.tolist() == [2, 3, 4, 5, -1, -1, 0, 1]


@pytest.mark.parametrize("form", ["paper", "division_free"])
def test_virtual_blocks_give_the_sliced_complex_normal_matrix_exactly_hermitian(form):
    from linslam.linear.backend import virtual_normal_matrix
    from linslam.linear.sparse_solve import normal_matrix

    g = noisy_graph(7)
    system = build_edge_equations(g, 3.0, form, 1e-9, "propagated")
    fixed = 5
    pattern = structure.block_pattern(g.i, g.j, g.n_poses, 2, fixed, "amd")
    M, key = virtual_normal_matrix(system, pattern, (g.i, g.j))
    assert key == pattern.key  # assembled from the per-edge blocks
    keep = pattern.index >= 0
    A = sp.csr_matrix(system.matrix)[:, np.flatnonzero(keep)]
    ref = normal_matrix(A, system.weight).toarray()
    got = M.toarray()[np.ix_(pattern.index[keep], pattern.index[keep])]
    assert np.allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    dense = M.toarray()
    assert np.array_equal(dense, dense.conj().T)
    assert np.all(np.diag(dense).imag == 0)
    # without the build's kept coefficients the blocks are read from the matrix: the same
    from dataclasses import replace

    from linslam.linear.backend import edge_blocks

    bare = replace(system, edge_coefficients=None)
    np.testing.assert_array_equal(edge_blocks(bare, g.i, g.j), edge_blocks(system, g.i, g.j))
    shuffled = replace(bare, matrix=sp.csr_matrix(system.matrix[::-1]))
    assert edge_blocks(shuffled, g.i, g.j) is None  # rows not in the build's layout


def dense_factor_flops(i, j, n, perm):
    """Sum of squared column counts of the Cholesky factor of the node graph's Laplacian + 2 I
    in the order `perm`, from a dense factorization (structural nonzeros: |L| > 1e-12)."""
    M = np.eye(n) * 2.0
    for a, b in zip(i, j, strict=True):
        M[a, a] += 1
        M[b, b] += 1
        M[a, b] -= 1
        M[b, a] -= 1
    L = np.linalg.cholesky(M[np.ix_(perm, perm)])
    counts = (np.abs(L) > 1e-12).sum(axis=0)
    return float(np.sum(counts.astype(float) ** 2))


@pytest.mark.skipif(not cholmod_available(), reason="scikit-sparse not installed")
def test_cheapest_ordering_takes_the_cheapest_candidate_factor():
    g = grid_with_loops(12, 14)  # a lattice with revisits: nested dissection's home ground
    name, perm = structure.cheapest_ordering(g.i, g.j, g.n_poses)
    assert name in structure.AUTO_CANDIDATES
    flops = {o: dense_factor_flops(g.i, g.j, g.n_poses, structure.node_ordering(g.i, g.j,
                                                                                 g.n_poses, o))
             for o in structure.AUTO_CANDIDATES}
    assert dense_factor_flops(g.i, g.j, g.n_poses, perm) == min(flops.values())
    structure.clear_caches()
    assert np.array_equal(structure.node_ordering(g.i, g.j, g.n_poses, "cheapest"), perm)


@pytest.mark.skipif(not cholmod_available(), reason="scikit-sparse not installed")
def test_auto_ordering_is_amd_on_the_node_graph_below_metis_above(monkeypatch):
    g = grid_with_loops(12, 14)
    structure.clear_caches()
    auto = structure.node_ordering(g.i, g.j, g.n_poses, "auto")
    assert np.array_equal(auto, structure.node_ordering(g.i, g.j, g.n_poses, "amd"))
    # libamd's ordering or CHOLMOD's (postordered) AMD: the same fill
    amd = structure._cholmod.analyze(structure.node_adjacency(g.i, g.j, g.n_poses),
                                     mode="simplicial", ordering_method="amd").P()
    assert (dense_factor_flops(g.i, g.j, g.n_poses, auto)
            == dense_factor_flops(g.i, g.j, g.n_poses, amd))
    monkeypatch.setattr(structure, "METIS_ABOVE", g.n_poses - 1)
    structure.clear_caches()
    assert np.array_equal(structure.node_ordering(g.i, g.j, g.n_poses, "auto"),
                          structure.node_ordering(g.i, g.j, g.n_poses, "metis"))
    structure.clear_caches()


@pytest.mark.parametrize("k", [1, 2, 3])
@pytest.mark.parametrize("complex_blocks", [False, True])
def test_the_sparse_operator_assembles_what_the_node_level_sums_give(k, complex_blocks,
                                                                    monkeypatch):
    from linslam.linear.gauss_newton import edge_normal_blocks

    g = noisy_graph(3)
    rng = np.random.default_rng(11)
    m, n = g.n_edges, g.n_poses
    J = rng.normal(size=(m, 2 * k, 2 * k))
    if complex_blocks:
        J = J + 1j * rng.normal(size=J.shape)
    blocks = np.swapaxes(J.conj(), 1, 2) @ J  # Hermitian positive semidefinite
    rows, cols, _ = structure.triangle(k)
    upper = blocks[:, rows, cols]
    pattern = structure.block_pattern(g.i, g.j, n, k, 6, "amd")
    assert pattern.operator is not None
    assert pattern.complex_operator is not None  # built: the first matrix uses it too
    with_operator = pattern.upper_matrix(upper)
    monkeypatch.setattr(structure, "OPERATOR_MAX", 0)
    fresh = structure.BlockPattern(pattern.n, pattern.k, pattern.fixed, pattern.index,
                                   pattern.indptr, pattern.indices, pattern.position,
                                   pattern.nodes, pattern.key)
    assert fresh.operator is None
    with_node_sums = fresh.upper_matrix(upper)
    dense = with_operator.toarray()
    # the same entries summed in the same order (edge by edge): the same matrix, bit for bit
    np.testing.assert_array_equal(dense, with_node_sums.toarray())
    assert np.array_equal(dense, dense.conj().T)
    assert np.all(np.diag(dense).imag == 0)
    # full blocks read through their upper triangle give the same matrix
    np.testing.assert_array_equal(pattern.matrix(blocks).toarray(), dense)
    np.testing.assert_array_equal(pattern.diagonal(with_operator), np.diag(dense).real)
    if not complex_blocks:  # and the blocks of a real Jacobian, assembled the slow way
        Ai, Aj = J[:, :, :k], J[:, :, k:]
        np.testing.assert_allclose(pattern.matrix(edge_normal_blocks(Ai, Aj, np.tile(
            np.eye(2 * k), (m, 1, 1)))).toarray(), dense, rtol=1e-12, atol=1e-12 * np.abs(
            dense).max())


def test_edges_key_is_remembered_per_array_object_and_edges_are_read_only():
    g = noisy_graph(4)
    fresh = structure.edges_key(g.i.copy(), g.j.copy(), g.n_poses)
    assert structure.edges_key(g.i, g.j, g.n_poses) == fresh
    assert structure.edges_key(g.i, g.j, g.n_poses) == fresh  # the remembered digest
    other_j = g.j.copy()
    other_j[0] = (other_j[0] + 1) % g.n_poses
    assert structure.edges_key(g.i, other_j, g.n_poses) != fresh  # another object: re-hashed
    assert structure.edges_key(g.i, g.j, g.n_poses + 1) != fresh
    with pytest.raises(ValueError):
        g.i[0] = 1  # the memo's premise: a graph's edge list cannot change in place
    # writable arrays are not remembered: changed in place, they hash anew
    i, j = g.i.copy(), g.j.copy()
    before = structure.edges_key(i, j, g.n_poses)
    j[0] = (j[0] + 1) % g.n_poses
    assert structure.edges_key(i, j, g.n_poses) != before


@pytest.mark.parametrize("k", [1, 2, 3])
@pytest.mark.parametrize("fixed", [0, 6, 29, -1])
@pytest.mark.parametrize("complex_blocks", [False, True])
def test_first_matrix_of_each_kind_is_summed_at_nodes_and_equals_the_operators_bit_for_bit(
    k, fixed, complex_blocks
):
    g = noisy_graph(4)
    rng = np.random.default_rng(k)
    rows, cols, _ = structure.triangle(k)
    structure.clear_caches()
    pattern = structure.block_pattern(g.i, g.j, g.n_poses, k, fixed, "amd")
    scale = 10.0 ** rng.uniform(-3, 3, (g.n_edges, 1))
    upper = rng.normal(size=(g.n_edges, len(rows))) * scale
    if complex_blocks:  # a Hermitian block's upper triangle: its diagonal is real
        upper = upper + 1j * np.where(rows == cols, 0.0, rng.normal(size=upper.shape)) * scale
    name, other = ("complex_operator", "operator") if complex_blocks else ("operator",
                                                                           "complex_operator")
    early = [pattern.upper_matrix(upper) for _ in range(structure.OPERATOR_AFTER)]
    assert name not in pattern.__dict__  # a structure solved once never builds it
    later = pattern.upper_matrix(upper)
    assert name in pattern.__dict__ and other not in pattern.__dict__
    for first in early:
        assert np.array_equal(first.data, later.data)
        assert np.array_equal(first.indices, later.indices)
        assert np.array_equal(first.indptr, later.indptr)
    structure.clear_caches()


def test_caches_hit_on_the_same_edge_list_and_miss_on_another():
    from linslam.linear.backend import solve_linear
    from linslam.linear.config import best_preset

    structure.clear_caches()
    g, other = noisy_graph(5), noisy_graph(6, chords=20)
    first = solve_linear(g, best_preset())
    sizes = (len(structure._ORDERINGS), len(structure._PATTERNS), len(_SYMBOLIC))
    patterns = list(structure._PATTERNS.values())
    again = solve_linear(g, best_preset())
    assert (len(structure._ORDERINGS), len(structure._PATTERNS), len(_SYMBOLIC)) == sizes
    assert all(a is b for a, b in zip(patterns, structure._PATTERNS.values(), strict=True))
    assert np.array_equal(first.poses, again.poses)
    solve_linear(other, best_preset())
    assert len(structure._ORDERINGS) == 2 * sizes[0]
    assert len(structure._PATTERNS) == 2 * sizes[1]
    structure.clear_caches()


@pytest.mark.parametrize("k", [1, 2, 3])
@pytest.mark.parametrize("fixed", [0, 9, -1])
def test_the_block_pattern_is_the_node_pattern_expanded_by_k_by_k_blocks(k, fixed):
    g = noisy_graph(7)
    structure.clear_caches()
    pattern = structure.block_pattern(g.i, g.j, g.n_poses, k, fixed, "amd")
    nodes = pattern.nodes
    node_matrix = sp.csc_matrix((np.ones(len(nodes.rows)), nodes.rows, nodes.ptr),
                                shape=(nodes.size, nodes.size))
    expected = sp.csc_matrix(sp.kron(node_matrix, np.ones((k, k))))
    expected.sort_indices()
    assert np.array_equal(pattern.indptr, expected.indptr)
    assert np.array_equal(pattern.indices, expected.indices)
    # every node-level block entry lands exactly once
    assert np.array_equal(np.sort(pattern.position), np.arange(pattern.nnz))
    structure.clear_caches()
