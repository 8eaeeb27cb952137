"""Procedures 1-4: the equations hold at the truth, in both forms, degenerate cases included."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from linslam import se2
from linslam.errors import SolverInputError
from linslam.linear.equations import (
    COINCIDES_X,
    COINCIDES_Y,
    REGULAR,
    build_edge_equations,
    coincident_edges,
    count_coincident,
    local_virtual_points,
    node_matrix,
    node_positions,
    substitute_nodes,
    triangle_coefficients,
)
from tests.linslam.linear.builders import coincident_graph, graph_from_truth, tree_with_chords


def true_virtual(poses: np.ndarray, L: float) -> np.ndarray:
    """Interleaved true virtual points [p_0x, p_0y, p_1x, ...] of poses."""
    p = se2.position_complex(poses)
    r = np.exp(1j * poses[:, 2])
    v = np.empty(2 * len(poses), dtype=np.complex128)
    v[0::2], v[1::2] = p + L * r, p + 1j * L * r
    return v


def similarity(v: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A random orientation-preserving similarity applied to points."""
    s = rng.uniform(0.2, 5.0) * np.exp(1j * rng.uniform(-np.pi, np.pi))
    return s * v + complex(rng.normal(0, 10), rng.normal(0, 10))


@pytest.mark.parametrize("form", ["paper", "division_free"])
@pytest.mark.parametrize("L", [0.5, 1.0, 7.0])
def test_true_virtual_points_satisfy_every_equation_under_any_similarity(form, L):
    rng = np.random.default_rng(1)
    g = tree_with_chords(40, 30, rng)
    system = build_edge_equations(g, L, form)
    v = true_virtual(g.truth, L)
    scale = np.abs(system.matrix) @ np.abs(v)
    for vv in (v, similarity(v, rng)):
        r = system.matrix @ vv
        assert np.all(np.abs(r) <= 1e-12 * np.maximum(scale, 1) * np.abs(vv).max())


@pytest.mark.parametrize("L", [1.0, 2.5])
def test_degenerate_cases_are_detected_and_still_exact(L):
    rng = np.random.default_rng(2)
    g = coincident_graph(L, rng)
    system = build_edge_equations(g, L, "paper")
    n_x = np.count_nonzero(system.degenerate == COINCIDES_X)
    n_y = np.count_nonzero(system.degenerate == COINCIDES_Y)
    # special steps at this L: j_x on i_x, j_x on i_y, j_y on i_x, j_y on i_y (twice each)
    # and the identity (j_x on i_x and j_y on i_y), each used as odometry and as a loop edge
    assert n_x >= 2 * (2 + 2 + 1) and n_y >= 2 * (2 + 2 + 1)
    # a degenerate row is exactly p_a - p_k = 0
    rows = system.matrix[np.flatnonzero(system.degenerate != REGULAR)].toarray()
    assert np.all(np.sort(rows.real, axis=1)[:, [0, -1]] == [-1.0, 1.0])
    assert np.all(np.count_nonzero(rows, axis=1) == 2)
    v = true_virtual(g.truth, L)
    assert np.abs(system.matrix @ v).max() < 1e-9
    # the division-free form needs no special case and is exact too
    df = build_edge_equations(g, L, "division_free")
    assert not df.degenerate.any()
    assert np.abs(df.matrix @ v).max() < 1e-9
    assert count_coincident(g, L) == np.count_nonzero(coincident_edges(g, L))
    assert count_coincident(g, L) > 0


def test_paper_rows_times_denominator_are_the_division_free_rows():
    rng = np.random.default_rng(3)
    z = rng.normal(0, 3, 500) + 1j * rng.normal(0, 3, 500)
    L = 1.7
    paper = np.stack(triangle_coefficients(z, L, "paper", 1e-9)[:3], axis=1)
    free = np.stack(triangle_coefficients(z, L, "division_free", 1e-9)[:3], axis=1)
    d = (L - z)[:, None]
    assert np.allclose(paper * d, -free, rtol=1e-12, atol=1e-12)
    # each row sums to zero: equations are invariant to translations
    assert np.allclose(paper.sum(axis=1), 0, atol=1e-12)
    assert np.allclose(free.sum(axis=1), 0, atol=1e-12)


def test_complex_ratio_keeps_the_sign_that_the_papers_arccos_loses():
    L = 1.0
    z_ix, z_iy = L, 1j * L
    # j_x below the x axis and above it: the angle at j_x between (i_x - j_x) and (i_y - j_x)
    # has opposite signs, arccos gives the same angle for both
    for z_k in (0.3 - 0.8j, 0.3 + 2.0j, -1.5 - 0.2j):
        a, b = z_ix - z_k, z_iy - z_k
        w = b / a
        cos = (a.real * b.real + a.imag * b.imag) / (abs(a) * abs(b))
        w_arccos = abs(b) / abs(a) * np.exp(1j * np.arccos(cos))
        # the true geometry satisfies the equation with the complex ratio ...
        assert abs((z_iy - z_k) - w * (z_ix - z_k)) < 1e-14
        c_ix, c_iy, c_k, _, _ = triangle_coefficients(np.array([z_k]), L, "paper", 1e-9)
        assert np.isclose(c_ix[0], -w) and np.isclose(c_k[0], w - 1)
        # ... and the arccos reading is its conjugate when the angle is negative
        if np.angle(w) < 0:
            assert np.isclose(w_arccos, np.conj(w))
            assert abs((z_iy - z_k) - w_arccos * (z_ix - z_k)) > 0.1


def test_node_positions_are_the_exact_substitution():
    rng = np.random.default_rng(4)
    poses = rng.normal(0, 5, (30, 3))
    v = true_virtual(poses, 2.0)
    p = se2.position_complex(poses)
    assert np.allclose(node_positions(v), p, atol=1e-12)
    assert np.allclose(node_matrix(30) @ v, p, atol=1e-12)
    # p_iy - p_i = i (p_ix - p_i) for any virtual points, not only true ones
    w = rng.normal(size=60) + 1j * rng.normal(size=60)
    q = node_positions(w)
    assert np.allclose(w[1::2] - q, 1j * (w[0::2] - q), atol=1e-12)


def test_equations_on_nodes_become_equations_on_virtual_points():
    rng = np.random.default_rng(5)
    poses = rng.normal(0, 5, (6, 3))
    p = se2.position_complex(poses)
    # a similar-triangle equation p_2 - p_0 = w (p_1 - p_0) on node positions
    w = (p[2] - p[0]) / (p[1] - p[0])
    E = sp.csr_matrix(([-1 + w, -w, 1.0], ([0, 0, 0], [0, 1, 2])), shape=(1, 6))
    extra = substitute_nodes(E, np.zeros(1), np.ones(1))
    assert extra.matrix.shape == (1, 12)
    assert abs((extra.matrix @ true_virtual(poses, 1.3))[0]) < 1e-12
    assert extra.edge[0] == -1


def test_row_layout_and_weights():
    rng = np.random.default_rng(6)
    g = tree_with_chords(10, 5, rng)
    s = build_edge_equations(g, 1.0, "division_free", edge_variance="unit")
    assert s.matrix.shape == (2 * g.n_edges, 2 * g.n_poses)
    assert np.all(s.edge == np.repeat(np.arange(g.n_edges), 2))
    assert np.all(s.weight == 1.0)
    e = 3
    row_x, row_y = s.matrix[2 * e].toarray()[0], s.matrix[2 * e + 1].toarray()[0]
    i, j = g.i[e], g.j[e]
    assert set(np.flatnonzero(row_x)) == {2 * i, 2 * i + 1, 2 * j}
    assert set(np.flatnonzero(row_y)) == {2 * i, 2 * i + 1, 2 * j + 1}
    _, z_jx, z_jy = local_virtual_points(g.measurement[e : e + 1], 1.0)
    assert np.isclose(row_x[2 * i], 1j - z_jx[0]) and np.isclose(row_y[2 * i + 1], z_jy[0] - 1)


def test_count_coincident_sees_each_kind():
    L = 1.0
    base = np.zeros((1, 3))
    r = np.exp(1j * 0.9)
    for t, expected in ((L - L * r, 1), (1j * L - 1j * L * r, 1), (3.0 + 1j, 0)):
        truth = np.vstack([base, [[t.real, t.imag, 0.9]]])
        g = graph_from_truth(truth, [0], [1])
        assert count_coincident(g, L) == expected
        assert count_coincident(g, 2 * L) == 0


# ----- an independent scalar transcription of Procedures 2-3 --------------------------------


def paper_triangle(t_ij, theta_ij, which, L, eps):
    """Procedure 2 (which = "x") / 3 ("y") for one edge, from the paper's formulas in real
    2-vectors, one edge at a time: the coefficients (of p_ix, p_iy, p_k) of
    p_iy - p_k = omega (p_ix - p_k), k = j_x or j_y, or of a degenerate equation.

    The paper's theta = arccos(<a, b>/|a||b|) is unsigned; its evident intent (the equation
    must hold for the true points) needs the signed angle from a = p_k->ix to b = p_k->iy, so
    the transcription takes atan2(a x b, a . b), whose cosine is the paper's.
    """
    import math

    c, s = math.cos(theta_ij), math.sin(theta_ij)
    axis = (c, s) if which == "x" else (-s, c)  # R_ij [1, 0]^T or R_ij [0, 1]^T
    p_k = (t_ij[0] + L * axis[0], t_ij[1] + L * axis[1])
    p_ix, p_iy = (L, 0.0), (0.0, L)
    a = (p_ix[0] - p_k[0], p_ix[1] - p_k[1])  # p^i_{k,ix}
    b = (p_iy[0] - p_k[0], p_iy[1] - p_k[1])  # p^i_{k,iy}
    rho_x, rho_y = math.hypot(*a), math.hypot(*b)
    if rho_x < eps:  # p_ix = p_k
        return (1.0, 0.0, -1.0), 1
    if rho_y < eps:  # p_iy = p_k
        return (0.0, 1.0, -1.0), 2
    rho = rho_y / rho_x
    cos_theta = (a[0] * b[0] + a[1] * b[1]) / (rho_x * rho_y)
    theta = math.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])
    assert abs(math.cos(theta) - cos_theta) < 1e-12  # the paper's arccos, with a sign
    omega = complex(rho * math.cos(theta), rho * math.sin(theta))
    return (-omega, 1.0 + 0j, omega - 1.0), 0


@pytest.mark.parametrize("L", [1.0, 2.5])
def test_edge_equations_match_a_scalar_transcription_of_procedures_2_and_3(L):
    rng = np.random.default_rng(11)
    n = 8
    truth = np.column_stack([rng.normal(0, 3, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    pairs = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 6), (6, 7), (0, 5), (2, 7)]
    g = graph_from_truth(truth, *np.array(pairs).T, noise_rng=rng)
    paper = build_edge_equations(g, L, "paper")
    free = build_edge_equations(g, L, "division_free")
    A, B = paper.matrix.toarray(), free.matrix.toarray()
    for e, (i, j) in enumerate(zip(g.i, g.j, strict=True)):
        t, th = g.measurement[e, :2], g.measurement[e, 2]
        for row, (which, col_k) in enumerate((("x", 2 * j), ("y", 2 * j + 1))):
            (c_ix, c_iy, c_k), code = paper_triangle(t, th, which, L, 1e-9)
            r = 2 * e + row
            expected = np.zeros(2 * n, dtype=complex)
            expected[2 * i], expected[2 * i + 1], expected[col_k] = c_ix, c_iy, c_k
            assert np.allclose(A[r], expected, atol=1e-12)
            assert paper.degenerate[r] == code
            # the division-free row is the paper row times -(z_ix - z_k)
            z_k = complex(*t) + L * np.exp(1j * th) * (1 if which == "x" else 1j)
            assert np.allclose(B[r], -(L - z_k) * expected, atol=1e-12)
        # both equations weigh 1 / the mean of the covariance diagonal (the paper's reading)
        var = np.trace(np.linalg.inv(g.information[e])) / 3
        assert paper.weight[2 * e] == pytest.approx(1 / var)
        assert paper.weight[2 * e + 1] == pytest.approx(1 / var)


def test_scalar_transcription_degenerate_cases():
    L = 1.0
    # j_x on i_x: t + L r = (L, 0) with r = i (theta = pi/2): t = (L, -L)
    (coef, code) = paper_triangle((L, -L), np.pi / 2, "x", L, 1e-9)
    assert code == 1 and coef == (1.0, 0.0, -1.0)
    # j_x on i_y: t + L r = (0, L) with r = 1: t = (-L, L)
    (coef, code) = paper_triangle((-L, L), 0.0, "x", L, 1e-9)
    assert code == 2 and coef == (0.0, 1.0, -1.0)
    g = graph_from_truth(np.array([[0.0, 0.0, 0.0], [-L, L, 0.0], [L, -L, np.pi / 2]]),
                         np.array([0, 0]), np.array([1, 2]))
    sys_ = build_edge_equations(g, L, "paper")
    assert sys_.degenerate.tolist()[0] == 2 and sys_.degenerate.tolist()[2] == 1


@pytest.mark.parametrize("L", [1.0, 3.0])
def test_exact_coincidence_with_zero_threshold_is_refused_naming_the_edge(L):
    """eps_thres = 0 leaves an exact coincidence to the ratio 0/0: refused, not solved."""
    rng = np.random.default_rng(2)
    g = coincident_graph(L, rng)
    ids = np.arange(100, 100 + g.n_poses)
    g = g.replace(vertex_ids=ids)
    with np.errstate(all="raise"):  # no floating-point warning escapes the check
        with pytest.raises(SolverInputError) as info:
            build_edge_equations(g, L, "paper", eps_thres=0.0)
    text = str(info.value)
    e = int(np.flatnonzero(coincident_edges(g, L, eps=1e-12))[0])
    assert f"edge {ids[g.i[e]]}-{ids[g.j[e]]} gives non-finite" in text and "\n" not in text
    # the same graph with the default threshold, or the division-free form, is exact
    v = true_virtual(g.truth, L)
    assert np.abs(build_edge_equations(g, L, "paper") .matrix @ v).max() < 1e-9
    assert np.abs(build_edge_equations(g, L, "division_free", 0.0).matrix @ v).max() < 1e-9


def test_overflowing_weighted_squares_are_refused():
    g = graph_from_truth(np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]), np.array([0, 1, 0]),
                         np.array([1, 2, 2]))
    meas = g.measurement.copy()
    meas[1, 0] = 1e200  # finite, but |c|^2 overflows in the normal equations
    with pytest.raises(SolverInputError, match="edge 1-2 gives non-finite"):
        build_edge_equations(g.replace(measurement=meas), 1.0, "division_free")
