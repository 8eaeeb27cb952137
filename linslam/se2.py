"""Vectorised SE(2) geometry on arrays of poses.

A pose is `(x, y, theta)`; every function takes arrays of shape `(..., 3)` and broadcasts over
the leading axes. `between(T_w_i, T_w_j)` is the pose of j in the frame of i, the convention of
g2o's `EDGE_SE2` measurement. `log`/`exp` are the SE(2) exponential coordinates, the ones GTSAM
4.3's `Pose2.Logmap` uses (and so its `BetweenFactorPose2` error).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from linslam.types import ComplexArray, FloatArray, IntArray

TWO_PI = 2.0 * np.pi


def wrap_angle(theta: ArrayLike) -> FloatArray:
    """Angles wrapped to [-pi, pi)."""
    t = np.asarray(theta, dtype=np.float64)
    # t - 2 pi floor((t + pi) / 2 pi): a fifth of the time of the float remainder; rounding
    # can leave a value an ulp outside [-pi, pi), which the two clamps put back
    w = t - TWO_PI * np.floor((t + np.pi) * (1.0 / TWO_PI))
    w = np.where(w < -np.pi, w + TWO_PI, w)
    return np.where(w >= np.pi, w - TWO_PI, w)


def compose(T_a_b: ArrayLike, T_b_c: ArrayLike) -> FloatArray:
    """T_a_c = T_a_b * T_b_c."""
    a = np.asarray(T_a_b, dtype=np.float64)
    b = np.asarray(T_b_c, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return np.stack([x, y, wrap_angle(a[..., 2] + b[..., 2])], axis=-1)


def inverse(T_a_b: ArrayLike) -> FloatArray:
    """T_b_a = T_a_b^-1."""
    a = np.asarray(T_a_b, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -(c * a[..., 0] + s * a[..., 1])
    y = -(-s * a[..., 0] + c * a[..., 1])
    return np.stack([x, y, wrap_angle(-a[..., 2])], axis=-1)


def between(T_w_i: ArrayLike, T_w_j: ArrayLike) -> FloatArray:
    """T_i_j = T_w_i^-1 * T_w_j: the pose of j in the frame of i."""
    a = np.asarray(T_w_i, dtype=np.float64)
    b = np.asarray(T_w_j, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx = b[..., 0] - a[..., 0]
    dy = b[..., 1] - a[..., 1]
    return np.stack(
        [c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[..., 2] - a[..., 2])], axis=-1
    )


def sinc_terms(theta: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(sin(t)/t, (1 - cos(t))/t), with their series near t = 0."""
    theta = np.asarray(theta, dtype=np.float64)
    small = np.abs(theta) < 1e-5
    if not small.any():  # the common case: no series, no masked copies
        half = np.sin(theta / 2.0)
        # 2 sin^2(t/2) = 1 - cos(t) without the cancellation at small t
        return np.sin(theta) / theta, 2.0 * half * half / theta
    t = np.where(small, 1.0, theta)
    t2 = theta * theta
    a = np.where(small, 1.0 - t2 / 6.0, np.sin(t) / t)
    b = np.where(small, theta / 2.0 - theta * t2 / 24.0, 2.0 * np.sin(t / 2.0) ** 2 / t)
    return a, b


def log(T: ArrayLike) -> FloatArray:
    """SE(2) logarithm (v_x, v_y, omega), as `gtsam.Pose2.Logmap`."""
    p = np.asarray(T, dtype=np.float64)
    w = wrap_angle(p[..., 2])
    a, b = sinc_terms(w)
    det = a * a + b * b  # V = [[a, -b], [b, a]], V^-1 = [[a, b], [-b, a]] / det
    vx = (a * p[..., 0] + b * p[..., 1]) / det
    vy = (-b * p[..., 0] + a * p[..., 1]) / det
    return np.stack([vx, vy, w], axis=-1)


def log_translation_inverse(omega: FloatArray) -> FloatArray:
    """V(omega)^-1, shape (..., 2, 2): Log maps a pose (t, omega) to (V(omega)^-1 t, omega), so
    for a fixed angle the translation part of Log is linear in t. V^-1 = [[a, b], [-b, a]] / det
    with a = sin(w)/w, b = (1 - cos w)/w, det = a^2 + b^2: a scaled rotation."""
    w = wrap_angle(omega)
    a, b = sinc_terms(w)
    det = a * a + b * b
    return np.stack([np.stack([a, b], -1), np.stack([-b, a], -1)], -2) / det[..., None, None]


def exp(xi: ArrayLike) -> FloatArray:
    """SE(2) exponential of (v_x, v_y, omega), as `gtsam.Pose2.Expmap`."""
    v = np.asarray(xi, dtype=np.float64)
    a, b = sinc_terms(v[..., 2])
    x = a * v[..., 0] - b * v[..., 1]
    y = b * v[..., 0] + a * v[..., 1]
    return np.stack([x, y, wrap_angle(v[..., 2])], axis=-1)


def to_matrix(T: ArrayLike) -> FloatArray:
    """Homogeneous 3x3 matrices of shape (..., 3, 3)."""
    p = np.asarray(T, dtype=np.float64)
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    M = np.zeros(p.shape[:-1] + (3, 3))
    M[..., 0, 0], M[..., 0, 1], M[..., 0, 2] = c, -s, p[..., 0]
    M[..., 1, 0], M[..., 1, 1], M[..., 1, 2] = s, c, p[..., 1]
    M[..., 2, 2] = 1.0
    return M


def from_matrix(M: ArrayLike) -> FloatArray:
    """Poses from homogeneous 3x3 matrices (the rotation part is read by atan2)."""
    m = np.asarray(M, dtype=np.float64)
    return np.stack([m[..., 0, 2], m[..., 1, 2], np.arctan2(m[..., 1, 0], m[..., 0, 0])], axis=-1)


def position_complex(T: ArrayLike) -> ComplexArray:
    """Positions as complex numbers x + iy."""
    p = np.asarray(T, dtype=np.float64)
    return p[..., 0] + 1j * p[..., 1]


def unit_complex(theta: ArrayLike) -> ComplexArray:
    """e^{i theta}, its parts written by cos and sin (two thirds of the time of np.exp on an
    imaginary array)."""
    t = np.asarray(theta, dtype=np.float64)
    r = np.empty(t.shape, dtype=np.complex128)
    np.cos(t, out=r.real)
    np.sin(t, out=r.imag)
    return r


def rotation_complex(T: ArrayLike) -> ComplexArray:
    """Orientations as unit complex numbers e^{i theta}."""
    return unit_complex(np.asarray(T, dtype=np.float64)[..., 2])


def from_heading(position: ArrayLike, theta: ArrayLike) -> FloatArray:
    """Poses from complex positions and headings (wrapped to [-pi, pi))."""
    z = np.asarray(position, dtype=np.complex128)
    out = np.empty(z.shape + (3,), dtype=np.float64)
    out[..., 0], out[..., 1] = z.real, z.imag
    out[..., 2] = wrap_angle(theta)
    return out


def from_complex(position: ArrayLike, rotation: ArrayLike) -> FloatArray:
    """Poses from complex positions and complex headings (the heading's modulus is ignored)."""
    z = np.asarray(position, dtype=np.complex128)
    r = np.asarray(rotation, dtype=np.complex128)
    return np.stack([z.real, z.imag, np.angle(r)], axis=-1)


def adjoint(T: ArrayLike) -> FloatArray:
    """Adjoint matrices Ad(T), shape (..., 3, 3): Ad(T) xi = log(T exp(xi) T^-1) to first order."""
    p = np.asarray(T, dtype=np.float64)
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    A = np.zeros(p.shape[:-1] + (3, 3))
    A[..., 0, 0], A[..., 0, 1], A[..., 0, 2] = c, -s, p[..., 1]
    A[..., 1, 0], A[..., 1, 1], A[..., 1, 2] = s, c, -p[..., 0]
    A[..., 2, 2] = 1.0
    return A


# ----- Jacobians (tested against finite differences in tests/linslam/test_se2.py) ----------


def right_jacobian(xi: FloatArray) -> FloatArray:
    """Right Jacobian Jr of SE(2)'s Exp at xi = (vx, vy, omega): Exp(xi + d) ~ Exp(xi) Exp(Jr d)."""
    v1, v2, w = xi[:, 0], xi[:, 1], xi[:, 2]
    small = np.abs(w) < 1e-4
    ws = np.where(small, 1.0, w)
    w2 = w * w
    a = np.where(small, 1.0 - w2 / 6.0, np.sin(ws) / ws)  # sin w / w
    b = np.where(small, w / 2.0 - w * w2 / 24.0, (1.0 - np.cos(ws)) / ws)  # (1 - cos w)/w
    c = np.where(small, w / 6.0 - w * w2 / 120.0, (ws - np.sin(ws)) / ws**2)  # (w - sin w)/w^2
    d = np.where(small, 0.5 - w2 / 24.0, (1.0 - np.cos(ws)) / ws**2)  # (1 - cos w)/w^2
    J = np.zeros((len(xi), 3, 3))
    J[:, 0, 0], J[:, 0, 1], J[:, 0, 2] = a, b, v1 * c - v2 * d
    J[:, 1, 0], J[:, 1, 1], J[:, 1, 2] = -b, a, v1 * d + v2 * c
    J[:, 2, 2] = 1.0
    return J


def right_jacobian_inverse(xi: FloatArray) -> FloatArray:
    """Jr(xi)^-1 in closed form: Jr = [[B, c], [0, 1]] with B = [[a, b], [-b, a]], so
    Jr^-1 = [[B^-1, -B^-1 c], [0, 1]] and B^-1 = [[a, -b], [b, a]] / (a^2 + b^2)."""
    J = right_jacobian(xi)
    a, b = J[:, 0, 0], J[:, 0, 1]
    det = a * a + b * b
    out = np.zeros_like(J)
    out[:, 0, 0], out[:, 0, 1] = a / det, -b / det
    out[:, 1, 0], out[:, 1, 1] = b / det, a / det
    c = J[:, :2, 2]
    out[:, 0, 2] = -(out[:, 0, 0] * c[:, 0] + out[:, 0, 1] * c[:, 1])
    out[:, 1, 2] = -(out[:, 1, 0] * c[:, 0] + out[:, 1, 1] * c[:, 1])
    out[:, 2, 2] = 1.0
    return out


def tangent_frame(T: ArrayLike) -> FloatArray:
    """G(T) = diag(R(theta), 1), shape (..., 3, 3): T (+) Exp(d) = T + G(T) d to first order."""
    p = np.asarray(T, dtype=np.float64)
    c, s = np.cos(p[..., 2]), np.sin(p[..., 2])
    G = np.zeros(p.shape[:-1] + (3, 3))
    G[..., 0, 0], G[..., 0, 1] = c, -s
    G[..., 1, 0], G[..., 1, 1] = s, c
    G[..., 2, 2] = 1.0
    return G


def compose_jacobians(T_a: ArrayLike, T_b: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(d compose/d T_a, d compose/d T_b) of compose(T_a, T_b), each (..., 3, 3)."""
    a, b = np.broadcast_arrays(np.asarray(T_a, dtype=np.float64), np.asarray(T_b, np.float64))
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    J_a = np.zeros(b.shape[:-1] + (3, 3))
    J_a[..., 0, 0] = J_a[..., 1, 1] = J_a[..., 2, 2] = 1.0
    J_a[..., 0, 2] = -s * b[..., 0] - c * b[..., 1]
    J_a[..., 1, 2] = c * b[..., 0] - s * b[..., 1]
    J_b = tangent_frame(a)
    return J_a, J_b


def between_jacobians(T_w_i: ArrayLike, T_w_j: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(d between/d T_w_i, d between/d T_w_j) of between(T_w_i, T_w_j), each (..., 3, 3).

    With t = R_i^T (p_j - p_i) = (t_x, t_y): d t/d p_i = -R_i^T, d t/d theta_i = (t_y, -t_x),
    d t/d p_j = R_i^T, and the angle theta_j - theta_i has derivatives -1 and 1.
    """
    a = np.asarray(T_w_i, dtype=np.float64)
    b = np.asarray(T_w_j, dtype=np.float64)
    t = between(a, b)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    shape = t.shape[:-1] + (3, 3)
    H_j = np.zeros(shape)
    H_j[..., 0, 0], H_j[..., 0, 1] = c, s
    H_j[..., 1, 0], H_j[..., 1, 1] = -s, c
    H_j[..., 2, 2] = 1.0
    H_i = -H_j
    H_i[..., 0, 2] = t[..., 1]
    H_i[..., 1, 2] = -t[..., 0]
    return H_i, H_j


def _relative(T_w_i: FloatArray, T_w_j: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(tx, ty, theta_ij): T_ij = T_w_i^-1 T_w_j's translation and unwrapped angle, per edge."""
    ci, si = np.cos(T_w_i[:, 2]), np.sin(T_w_i[:, 2])
    dx, dy = T_w_j[:, 0] - T_w_i[:, 0], T_w_j[:, 1] - T_w_i[:, 1]
    return ci * dx + si * dy, -si * dx + ci * dy, T_w_j[:, 2] - T_w_i[:, 2]


def _relative_at(
    poses: FloatArray, i: IntArray, j: IntArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """`_relative(poses[i], poses[j])` from the node poses: the headings' cos and sin once per
    node and gathers of contiguous columns (half the time of gathering (m, 3) rows)."""
    x, y, theta = poses[:, 0], poses[:, 1], poses[:, 2]
    c, s = np.cos(theta), np.sin(theta)
    ci, si = c[i], s[i]
    dx, dy = x[j] - x[i], y[j] - y[i]
    return ci * dx + si * dy, -si * dx + ci * dy, theta[j] - theta[i]


def _residual_parts(
    tx: FloatArray, ty: FloatArray, theta_ij: FloatArray, z: FloatArray
) -> tuple[FloatArray, ...]:
    """The shared first half of `edge_residual` and `residual_jacobians` from T_ij's
    translation (tx, ty) and angle theta_ij: (w the wrapped residual angle, (a, b, det) of
    `sinc_terms(w)` and (vx, vy) Log's V(w)^-1 t)."""
    cz, sz = np.cos(z[:, 2]), np.sin(z[:, 2])
    ux, uy = tx - z[:, 0], ty - z[:, 1]
    ex, ey = cz * ux + sz * uy, -sz * ux + cz * uy  # translation of z^-1 T_ij
    w = wrap_angle(theta_ij - z[:, 2])
    a, b = sinc_terms(w)
    det = a * a + b * b
    vx, vy = (a * ex + b * ey) / det, (-b * ex + a * ey) / det  # Log's V^-1 t
    return w, a, b, det, vx, vy


def edge_residual(T_w_i: FloatArray, T_w_j: FloatArray, z: FloatArray) -> FloatArray:
    """e = Log(z^-1 T_i^-1 T_j), shape (m, 3): `log(between(z, between(T_i, T_j)))` written
    out per component (one pass, no intermediate poses; tests keep the composition as the
    reference)."""
    w, _a, _b, _det, vx, vy = _residual_parts(*_relative(T_w_i, T_w_j), z)
    return np.stack([vx, vy, w], axis=-1)


def edge_residual_at(poses: FloatArray, i: IntArray, j: IntArray, z: FloatArray) -> FloatArray:
    """`edge_residual(poses[i], poses[j], z)` from the node poses (n, 3) and the edges' ends."""
    w, _a, _b, _det, vx, vy = _residual_parts(*_relative_at(poses, i, j), z)
    return np.stack([vx, vy, w], axis=-1)


def residual_jacobians(
    T_w_i: FloatArray, T_w_j: FloatArray, z: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(e, J_i, J_j) of the edge residual e = Log(z^-1 T_i^-1 T_j), each Jacobian (m, 3, 3)
    with respect to right perturbations T <- T Exp(xi) (GTSAM's BetweenFactorPose2):
    de/dxi_j = Jr^-1(e), de/dxi_i = -Jr^-1(e) Ad(T_ij^-1).

    Written out per component (the composition `log(between(z, between(T_i, T_j)))`,
    `right_jacobian_inverse`, `adjoint(inverse(T_ij))` and a batched 3 x 3 product, which the
    tests keep as the reference, costs several times more): with Jr^-1(e) = [[B, u], [0, 1]]
    and Ad(T_ij^-1) = [[R_ij^T, w], [0, 1]], J_i = -[[B R_ij^T, B w + u], [0, 1]].
    """
    return _jacobians(*_relative(T_w_i, T_w_j), z)


def residual_jacobians_at(
    poses: FloatArray, i: IntArray, j: IntArray, z: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """`residual_jacobians(poses[i], poses[j], z)` from the node poses (n, 3) and the edges'
    ends."""
    return _jacobians(*_relative_at(poses, i, j), z)


def _jacobians(
    tx: FloatArray, ty: FloatArray, theta_ij: FloatArray, z: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """`residual_jacobians` from T_ij's translation and angle."""
    w, a, b, det, vx, vy = _residual_parts(tx, ty, theta_ij, z)
    e = np.stack([vx, vy, w], axis=-1)
    # Jr(e)'s last column (c, d as in right_jacobian), then Jr^-1 = [[B, -B col], [0, 1]]
    small = np.abs(w) < 1e-4
    ws = np.where(small, 1.0, w)
    w2 = w * w
    cc = np.where(small, w / 6.0 - w * w2 / 120.0, (ws - np.sin(ws)) / ws**2)
    dd = np.where(small, 0.5 - w2 / 24.0, (1.0 - np.cos(ws)) / ws**2)
    col_x, col_y = vx * cc - vy * dd, vx * dd + vy * cc
    b00, b01, b10, b11 = a / det, -b / det, b / det, a / det
    u0, u1 = -(b00 * col_x + b01 * col_y), -(b10 * col_x + b11 * col_y)
    J_j = np.zeros((len(w), 3, 3))
    J_j[:, 0, 0], J_j[:, 0, 1], J_j[:, 0, 2] = b00, b01, u0
    J_j[:, 1, 0], J_j[:, 1, 1], J_j[:, 1, 2] = b10, b11, u1
    J_j[:, 2, 2] = 1.0
    # T_ij^-1 = (x', y', -theta_ij) with (x', y') = -R_ij^T t; Ad's last column is (y', -x')
    cij, sij = np.cos(theta_ij), np.sin(theta_ij)
    xp, yp = -(cij * tx + sij * ty), -(-sij * tx + cij * ty)
    J_i = np.empty_like(J_j)
    J_i[:, 0, 0], J_i[:, 0, 1] = -(b00 * cij - b01 * sij), -(b00 * sij + b01 * cij)
    J_i[:, 1, 0], J_i[:, 1, 1] = -(b10 * cij - b11 * sij), -(b10 * sij + b11 * cij)
    J_i[:, 0, 2] = -(b00 * yp - b01 * xp + u0)
    J_i[:, 1, 2] = -(b10 * yp - b11 * xp + u1)
    J_i[:, 2, 0] = J_i[:, 2, 1] = 0.0
    J_i[:, 2, 2] = -1.0
    return e, J_i, J_j
