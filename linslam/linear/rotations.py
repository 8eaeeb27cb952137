"""Procedure 9: the rotation of each local frame by point-set registration.

For node i, P_i holds global offsets from p_i and Q_i the same points in frame i: each
neighbour j (through every edge at i, either direction) with P = p_j - p_i and Q = the
measured position of j in frame i (t_ij, or -e^{-i theta} t_ji for an edge stored as j -> i),
and the two virtual points with P = p_ix - p_i, p_iy - p_i and Q = L, iL (the paper: unit
axes). The rotation R minimising sum ||R P_k - Q_k||^2 is Kabsch's: H = P Q^T = U S V^T,
R = V diag(1, det(V U^T)) U^T (the diag fixes a reflection that degenerate, e.g. collinear,
point sets give), and the frame's rotation in the global frame is R^-1 = R^T. In the plane
that optimum has a closed form, theta_i = arg sum_k P_k conj(Q_k) (`closed_form_angles`), which
`rotations_svd` computes for all nodes at once: one complex `bincount` instead of n batched
2x2 SVDs. The SVD form (`kabsch_rotations`) is kept as
the tests' reference for the paper's formulation.

"direct" reads the rotation off the virtual points instead: theta_i = arg(p_ix - p_i).
"""

from __future__ import annotations

import numpy as np

from linslam import se2
from linslam.graph import PoseGraph
from linslam.types import ComplexArray, FloatArray, IntArray


def correspondences(
    graph: PoseGraph,
    positions: ComplexArray,
    virtual_x: ComplexArray,
    virtual_y: ComplexArray,
    axis_length: float,
) -> tuple[IntArray, ComplexArray, ComplexArray]:
    """(node, P, Q) of every registration pair: global offset P and local offset Q."""
    n = graph.n_poses
    i, j = graph.i, graph.j
    t = graph.measurement[:, 0] + 1j * graph.measurement[:, 1]
    r = se2.unit_complex(graph.measurement[:, 2])
    nodes = np.arange(n)
    node = np.concatenate([i, j, nodes, nodes])
    P = np.concatenate(
        [
            positions[j] - positions[i],
            positions[i] - positions[j],
            virtual_x - positions,
            virtual_y - positions,
        ]
    )
    Q = np.concatenate(
        [t, -np.conj(r) * t, np.full(n, axis_length + 0j), np.full(n, 1j * axis_length)]
    )
    return node, P, Q


def registration_matrices(node: IntArray, P: ComplexArray, Q: ComplexArray, n: int) -> FloatArray:
    """H_i = sum over node i's pairs of P Q^T (as real 2-vectors), shape (n, 2, 2)."""
    H = np.empty((n, 2, 2))
    for a, pa in enumerate((P.real, P.imag)):
        for b, qb in enumerate((Q.real, Q.imag)):
            H[:, a, b] = np.bincount(node, weights=pa * qb, minlength=n)
    return H


def kabsch_rotations(H: FloatArray) -> FloatArray:
    """R = V diag(1, det(V U^T)) U^T for H = U S V^T, batched; always det(R) = +1."""
    U, _, Vt = np.linalg.svd(H)
    V = np.swapaxes(Vt, -1, -2)
    d = np.linalg.det(V) * np.linalg.det(U)  # det(V U^T), +-1
    D = np.zeros_like(H)
    D[:, 0, 0] = 1.0
    D[:, 1, 1] = np.sign(d)
    return V @ D @ np.swapaxes(U, -1, -2)


def rotations_svd(
    graph: PoseGraph,
    positions: ComplexArray,
    virtual_x: ComplexArray,
    virtual_y: ComplexArray,
    axis_length: float,
) -> FloatArray:
    """Procedure 9: the heading of every frame in the global frame, shape (n,).

    `closed_form_angles` over `correspondences`, summed by parts without concatenating them:
    the virtual points' pairs give L (p_ix - p_i) - i L (p_iy - p_i) at every node directly,
    the edges' one complex `bincount` at each end."""
    n = graph.n_poses
    i, j = graph.i, graph.j
    z = graph.measurement
    t = z[:, 0] + 1j * z[:, 1]
    d = positions[j] - positions[i]
    at_i = d * np.conj(t)  # P = p_j - p_i, Q = t
    at_j = at_i * se2.unit_complex(z[:, 2])  # P = p_i - p_j, Q = -conj(r) t
    s = axis_length * ((virtual_x - positions) - 1j * (virtual_y - positions))
    s = s + (np.bincount(i, at_i.real, n) + np.bincount(j, at_j.real, n)) + 1j * (
        np.bincount(i, at_i.imag, n) + np.bincount(j, at_j.imag, n))
    return np.angle(s)


def kabsch_angles(node: IntArray, P: ComplexArray, Q: ComplexArray, n: int) -> FloatArray:
    """Procedure 9 as the paper writes it, by batched SVDs (the tests' reference)."""
    R = kabsch_rotations(registration_matrices(node, P, Q, n))
    # R maps global offsets to local ones; the frame's rotation is R^T = [[c, -s], [s, c]]
    return np.arctan2(R[:, 0, 1], R[:, 0, 0])


def closed_form_angles(node: IntArray, P: ComplexArray, Q: ComplexArray, n: int) -> FloatArray:
    """Kabsch's optimum in complex form: theta_i = arg sum_k P_k conj(Q_k) (the proper rotation
    maximising sum_k Re(e^{-i theta} P_k conj(Q_k)); no reflection can arise)."""
    PQ = P * np.conj(Q)
    s = np.bincount(node, weights=PQ.real, minlength=n) + 1j * np.bincount(
        node, weights=PQ.imag, minlength=n
    )
    return np.angle(s)


def rotations_direct(positions: ComplexArray, virtual_x: ComplexArray) -> FloatArray:
    """theta_i = arg(p_ix - p_i), shape (n,)."""
    return np.angle(virtual_x - positions)
