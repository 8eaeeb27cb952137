"""Procedures 1-4: the pose graph as a sparse complex linear system on virtual points.

Complex coordinates: a point (x, y) is x + iy. Node i carries two virtual points at distance L
along its local axes; in its own frame p_i = 0, p_ix = L, p_iy = iL. The unknowns are the 2n
virtual points, column 2i holding p_ix and column 2i+1 holding p_iy.

An edge (i, j) measures the pose of j in frame i as (t, theta); with r = e^{i theta} the virtual
points of j sit in frame i at z_jx = t + L r and z_jy = t + i L r (z_ix = L, z_iy = iL). Each
triangle (i_x, i_y, k), k = j_x or j_y, gives one complex equation that holds for every
orientation-preserving similarity of the plane:

- paper form (Procedures 2, 3): p_iy - p_k = w (p_ix - p_k), w = (z_iy - z_k)/(z_ix - z_k).
  The paper computes w as rho e^{i theta} with theta = arccos(<a, b>/|a||b|), which loses the
  sign of the angle (arccos is in [0, pi]); we compute the complex ratio itself, whose argument
  is the signed angle. Degenerate cases as the paper intends: p_ix = p_k when
  |z_ix - z_k| < eps_thres, else p_iy = p_k when |z_iy - z_k| < eps_thres. (The printed
  pseudo-code garbles these indices, e.g. "p_ix = p_ix" and "p_ix = p_iy"; the text of
  section 3.2 states the intent, and the second case is what w = 0 gives anyway.)
- division-free form: (z_iy - z_k) p_ix + (z_k - z_ix) p_iy + (z_ix - z_iy) p_k = 0, the paper
  equation times (z_ix - z_k); it reduces to p_ix = p_k (or p_iy = p_k) by itself.

Procedure 4's triangle (i_x, i_y, i) gives p_iy - p_i = i (p_ix - p_i) exactly (Sigma_2 = 0),
so the node positions are the linear functions p_i = (p_iy - i p_ix)/(1 - i) of the virtual
points (`node_positions`, `node_matrix`). They are substituted, never solved for: the edge
equations involve virtual points only, and equations on node positions (GPS triangles E p = 0)
enter the same system through `substitute_nodes`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import get_args

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from linslam import se2
from linslam.errors import SolverInputError
from linslam.graph import PoseGraph
from linslam.linear.config import EdgeVariance, EquationForm
from linslam.linear.variance import equation_variances
from linslam.types import BoolArray, ComplexArray, FloatArray, IntArray

#: the node-from-virtual relation p_i = NODE_Y * p_iy + NODE_X * p_ix
NODE_Y = 1.0 / (1.0 - 1j)
NODE_X = -1j / (1.0 - 1j)

#: codes of `EquationSystem.degenerate`
REGULAR, COINCIDES_X, COINCIDES_Y = 0, 1, 2


@dataclass(frozen=True, eq=False)
class EquationSystem:
    """Weighted complex linear equations `matrix @ v = rhs` on the 2n virtual points v."""

    matrix: sp.csr_matrix
    """Coefficients, complex, shape (k, 2n); column 2i is p_ix, 2i+1 is p_iy."""
    rhs: ComplexArray
    """Right-hand sides, shape (k,) (all zero for the edge equations)."""
    weight: FloatArray
    """1 / variance of each equation's residual, shape (k,)."""
    edge: IntArray
    """The edge each equation comes from, shape (k,); -1 for other sources (GPS)."""
    degenerate: NDArray[np.int8]
    """REGULAR, COINCIDES_X (p_ix = p_k) or COINCIDES_Y (p_iy = p_k) per equation (paper form)."""
    edge_coefficients: tuple[ComplexArray, ...] | None = None
    """(a0, a1, a2, b0, b1, b2), each (m,), when the first 2m rows are `build_edge_equations`'
    edge equations of the graph's m edges: row 2e is a0 p_ix + a1 p_iy + a2 p_jx, row 2e + 1
    is b0 p_ix + b1 p_iy + b2 p_jy (the values of `matrix`, kept apart from it: SciPy sorts a
    CSR matrix's rows in place on operations as plain as `abs`, which would reorder views of
    its data); None otherwise."""

    @property
    def n_equations(self) -> int:
        return int(self.matrix.shape[0])

    @property
    def n_virtual(self) -> int:
        return int(self.matrix.shape[1])


def local_virtual_points(
    measurement: FloatArray, axis_length: float
) -> tuple[ComplexArray, ComplexArray, ComplexArray]:
    """(z_j, z_jx, z_jy): node j and its virtual points in frame i, each of shape (m,)."""
    t = measurement[:, 0] + 1j * measurement[:, 1]
    r = se2.unit_complex(measurement[:, 2])
    return t, t + axis_length * r, t + 1j * axis_length * r


def triangle_coefficients(
    z_k: ComplexArray, axis_length: float, form: EquationForm, eps_thres: float
) -> tuple[ComplexArray, ComplexArray, ComplexArray, NDArray[np.int8], FloatArray]:
    """Coefficients (c_ix, c_iy, c_k) of the triangle (i_x, i_y, k) for local points z_k.

    Also returns the degenerate code of each equation and |g|^2, g = dr/dz_k the sensitivity of
    the residual r = c_ix p_ix + c_iy p_iy + c_k p_k at the true points to the measured z_k
    (for `variance.equation_variances`).
    """
    L = axis_length
    z_ix, z_iy = complex(L), 1j * L
    m = len(z_k)
    code = np.full(m, REGULAR, dtype=np.int8)
    if form == "division_free":
        c_ix = z_iy - z_k
        c_iy = z_k - z_ix
        c_k = np.full(m, z_ix - z_iy)
        gain2 = np.full(m, np.float64(abs(z_iy - z_ix)) ** 2)
        return c_ix, c_iy, c_k, code, gain2
    if form != "paper":
        raise ValueError(f"equation_form {form!r}: expected one of {get_args(EquationForm)}")
    d_x = z_ix - z_k
    d_y = z_iy - z_k
    dist2_x = d_x.real**2 + d_x.imag**2
    eps2 = eps_thres * eps_thres
    near_x = dist2_x < eps2
    near_y = ~near_x & (d_y.real**2 + d_y.imag**2 < eps2)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = d_y / d_x
        # dr/dz_k = -(dw/dz_k)(p_ix - p_k) = -(z_iy - z_ix)/(z_ix - z_k) at the true points
        gain2 = np.float64(abs(z_iy - z_ix)) ** 2 / dist2_x
    # p_iy - p_k - w (p_ix - p_k) = 0
    c_ix = -w
    c_iy = np.ones(m, dtype=np.complex128)
    c_k = w - 1.0
    if near_x.any():  # p_ix - p_k = 0
        code[near_x] = COINCIDES_X
        c_ix[near_x], c_iy[near_x], c_k[near_x] = 1.0, 0.0, -1.0
    if near_y.any():  # p_iy - p_k = 0, which is w = 0
        code[near_y] = COINCIDES_Y
        c_ix[near_y], c_k[near_y] = 0.0, -1.0
    # a degenerate equation's residual at the truth is the displacement of z_k itself
    gain2[near_x | near_y] = 1.0
    return c_ix, c_iy, c_k, code, gain2


def build_edge_equations(
    graph: PoseGraph,
    axis_length: float = 1.0,
    form: EquationForm = "paper",
    eps_thres: float = 1e-9,
    edge_variance: EdgeVariance = "paper",
) -> EquationSystem:
    """Procedure 1: two equations per edge, row 2e for j_x and row 2e+1 for j_y of edge e."""
    n, m = graph.n_poses, graph.n_edges
    # overflow or 0/0 (a huge L, an exact coincidence with eps_thres = 0) is refused below
    with np.errstate(all="ignore"):
        _, z_jx, z_jy = local_virtual_points(graph.measurement, axis_length)
        cx = triangle_coefficients(z_jx, axis_length, form, eps_thres)
        cy = triangle_coefficients(z_jy, axis_length, form, eps_thres)
        var_x, var_y = equation_variances(
            edge_variance, graph.information, axis_length, cx[4], cy[4]
        )
        weight_x, weight_y = 1.0 / var_x, 1.0 / var_y
        # the coefficients and the normal equations' weight * |c|^2 must be finite (checked
        # array by array: an (m, 12) stack of them would be the build's largest allocation)
        finite = np.ones(m, dtype=np.bool_)
        for w, cs in ((weight_x, cx), (weight_y, cy)):
            for coef in cs[:3]:
                finite &= np.isfinite(coef)
                finite &= np.isfinite(w * (coef.real**2 + coef.imag**2))
    if not finite.all():
        raise non_finite_error(graph, int(np.flatnonzero(~finite)[0]), axis_length, form,
                               eps_thres)

    cols = np.empty((m, 2, 3), dtype=np.int32)
    cols[:, :, 0] = (2 * graph.i)[:, None]
    cols[:, :, 1] = cols[:, :, 0] + 1
    cols[:, 0, 2] = 2 * graph.j
    cols[:, 1, 2] = cols[:, 0, 2] + 1
    data = np.empty((m, 2, 3), dtype=np.complex128)
    for row, c in enumerate((cx, cy)):
        data[:, row, 0], data[:, row, 1], data[:, row, 2] = c[0], c[1], c[2]
    indptr = np.arange(0, 6 * m + 1, 3, dtype=np.int32)
    A = sp.csr_matrix((data.reshape(-1), cols.reshape(-1), indptr), shape=(2 * m, 2 * n))
    weight = np.empty(2 * m)
    weight[0::2], weight[1::2] = weight_x, weight_y
    degenerate = np.empty(2 * m, dtype=np.int8)
    degenerate[0::2], degenerate[1::2] = cx[3], cy[3]
    return EquationSystem(
        matrix=A,
        rhs=np.zeros(2 * m, dtype=np.complex128),
        weight=weight,
        edge=np.repeat(np.arange(m, dtype=np.int64), 2),
        degenerate=degenerate,
        edge_coefficients=(*cx[:3], *cy[:3]),
    )


def non_finite_error(
    graph: PoseGraph, e: int, axis_length: float, form: EquationForm, eps_thres: float
) -> SolverInputError:
    """The error for edge `e`, whose equations came out non-finite, named by its file ids."""
    ids = graph.ids
    lines = graph.edge_lines()
    where = f" (line {lines[e]})" if lines is not None else ""
    return SolverInputError(
        f"linear: edge {ids[graph.i[e]]}-{ids[graph.j[e]]}{where} gives non-finite equation "
        f"coefficients (or weighted squares) with axis_length={axis_length!r}, "
        f"equation_form={form}, eps_thres={eps_thres!r} (a virtual point exactly on i_x or "
        "i_y needs eps_thres > 0 or equation_form=division_free; a measurement or axis_length "
        "near the largest double overflows)"
    )


def node_positions(virtual: ComplexArray) -> ComplexArray:
    """p_i = (p_iy - i p_ix)/(1 - i) from the interleaved virtual vector, shape (n,)."""
    v = np.asarray(virtual)
    return NODE_Y * v[1::2] + NODE_X * v[0::2]


def node_matrix(n: int) -> sp.csr_matrix:
    """The (n, 2n) matrix N with node positions p = N v."""
    rows = np.repeat(np.arange(n), 2)
    cols = np.arange(2 * n)
    data = np.tile(np.array([NODE_X, NODE_Y]), n)
    return sp.csr_matrix((data, (rows, cols)), shape=(n, 2 * n))


def substitute_nodes(
    coefficients: sp.spmatrix, rhs: ComplexArray, weight: FloatArray
) -> EquationSystem:
    """Equations `coefficients @ p = rhs` on node positions (k, n) as equations on virtual
    points, through p = N v (Sigma_2 = 0: the substitution is exact)."""
    E = sp.csr_matrix(coefficients, dtype=np.complex128)
    k, n = E.shape
    return EquationSystem(
        matrix=sp.csr_matrix(E @ node_matrix(n)),
        rhs=np.asarray(rhs, dtype=np.complex128),
        weight=np.asarray(weight, dtype=np.float64),
        edge=np.full(k, -1, dtype=np.int64),
        degenerate=np.zeros(k, dtype=np.int8),
    )


def stack(*systems: EquationSystem) -> EquationSystem:
    """One system holding the equations of all `systems` (same unknowns)."""
    return EquationSystem(
        matrix=sp.csr_matrix(sp.vstack([s.matrix for s in systems], format="csr")),
        rhs=np.concatenate([s.rhs for s in systems]),
        weight=np.concatenate([s.weight for s in systems]),
        edge=np.concatenate([s.edge for s in systems]),
        degenerate=np.concatenate([s.degenerate for s in systems]),
        edge_coefficients=systems[0].edge_coefficients if systems else None,
    )


def coincident_edges(
    graph: PoseGraph, axis_length: float = 1.0, eps: float = 1e-9
) -> BoolArray:
    """Edges with j_x or j_y within `eps` of i_x or i_y in frame i, shape (m,)."""
    _, z_jx, z_jy = local_virtual_points(graph.measurement, axis_length)
    anchors = np.array([axis_length, 1j * axis_length])
    z = np.stack([z_jx, z_jy], axis=1)[:, :, None]
    return np.any(np.abs(z - anchors[None, None, :]) < eps, axis=(1, 2))


def count_coincident(graph: PoseGraph, axis_length: float = 1.0, eps: float = 1e-9) -> int:
    """Number of edges whose virtual points coincide (j_x or j_y on i_x or i_y), for
    `linslam info`: the paper form's degenerate cases at this axis length."""
    return int(coincident_edges(graph, axis_length, eps).sum())
