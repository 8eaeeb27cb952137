"""SE(2) group laws on batches (hypothesis), and agreement with GTSAM's Pose2."""

from __future__ import annotations

import gtsam
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from linslam import se2

coord = st.floats(-100, 100, allow_nan=False)
angle = st.floats(-np.pi, np.pi, allow_nan=False, exclude_max=True)


@st.composite
def pose_batches(draw, size: int | None = None):
    n = size if size is not None else draw(st.integers(1, 20))
    xy = draw(arrays(np.float64, (n, 2), elements=coord))
    th = draw(arrays(np.float64, (n,), elements=angle))
    return np.column_stack([xy, th])


def close(a, b, tol=1e-9):
    d = np.asarray(a) - np.asarray(b)
    d[..., 2] = se2.wrap_angle(d[..., 2])
    return np.abs(d).max() <= tol * (1 + np.abs(a).max())


@given(pose_batches(5))
def test_identity(T):
    e = np.zeros_like(T)
    assert close(se2.compose(T, e), T)
    assert close(se2.compose(e, T), T)


@given(pose_batches(5))
def test_inverse(T):
    e = np.zeros_like(T)
    assert close(se2.compose(T, se2.inverse(T)), e)
    assert close(se2.compose(se2.inverse(T), T), e)


@given(pose_batches(4), pose_batches(4), pose_batches(4))
def test_associativity(a, b, c):
    assert close(se2.compose(se2.compose(a, b), c), se2.compose(a, se2.compose(b, c)))


@given(pose_batches(6), pose_batches(6))
def test_between_is_inverse_compose(a, b):
    assert close(se2.between(a, b), se2.compose(se2.inverse(a), b))
    assert close(se2.compose(a, se2.between(a, b)), b)


@given(pose_batches(6))
def test_matrix_round_trip(T):
    M = se2.to_matrix(T)
    assert close(se2.from_matrix(M), T)
    assert np.allclose(np.linalg.det(M[:, :2, :2]), 1.0)


@given(pose_batches(3), pose_batches(3))
def test_compose_matches_matrices(a, b):
    M = se2.to_matrix(a) @ se2.to_matrix(b)
    assert close(se2.from_matrix(M), se2.compose(a, b))


@given(pose_batches(8))
def test_exp_log_inverse(T):
    assert close(se2.exp(se2.log(T)), T, 1e-8)


def test_wrap_angle_range():
    t = np.linspace(-20, 20, 1001)
    w = se2.wrap_angle(t)
    assert np.all(w >= -np.pi) and np.all(w < np.pi)
    assert np.allclose(np.exp(1j * w), np.exp(1j * t))


@settings(max_examples=30)
@given(pose_batches(1), pose_batches(1))
def test_against_gtsam(a, b):
    ga, gb = gtsam.Pose2(*a[0]), gtsam.Pose2(*b[0])
    c = ga.compose(gb)
    assert close(se2.compose(a, b)[0], np.array([c.x(), c.y(), c.theta()]))
    r = ga.between(gb)
    assert close(se2.between(a, b)[0], np.array([r.x(), r.y(), r.theta()]))
    # GTSAM evaluates sin(w)/w and (1 - cos w)/w in closed form, which loses ~eps/|w| relative
    # accuracy at small angles (our se2 uses series there, checked by the round-trip and
    # near-zero tests); compare the exponential coordinates where GTSAM is accurate to 1e-12,
    # and away from w = +-pi, where both signs of the angle give a logarithm.
    w = a[0, 2]
    if 1e-4 < abs(w) < np.pi - 1e-6:
        assert np.allclose(se2.log(a)[0], gtsam.Pose2.Logmap(ga), atol=1e-8)
        e = gtsam.Pose2.Expmap(a[0])
        assert close(se2.exp(a)[0], np.array([e.x(), e.y(), e.theta()]))
    assert np.allclose(se2.adjoint(a)[0], ga.AdjointMap(), atol=1e-12)


def test_log_near_zero_is_smooth():
    T = np.array([[1.0, 2.0, 1e-7], [1.0, 2.0, -1e-7], [1.0, 2.0, 0.0]])
    L = se2.log(T)
    assert np.allclose(L[:, :2], [[1.0, 2.0]] * 3, atol=1e-6)


def test_complex_round_trip():
    T = np.array([[1.0, -2.0, 0.5], [0.0, 3.0, -3.0]])
    back = se2.from_complex(se2.position_complex(T), se2.rotation_complex(T))
    assert close(back, T)


@settings(max_examples=50, deadline=None)
@given(arrays(np.float64, (12,), elements=st.floats(-50, 50, allow_nan=False)))
def test_unit_complex_is_the_exponential_and_from_heading_wraps(theta):
    r = se2.unit_complex(theta)
    np.testing.assert_allclose(r, np.exp(1j * theta), rtol=0, atol=1e-15)
    position = np.linspace(-3, 3, 12) + 1j * np.linspace(2, -1, 12)
    T = se2.from_heading(position, theta)
    assert np.array_equal(T[:, 0], position.real) and np.array_equal(T[:, 1], position.imag)
    assert np.all((-np.pi <= T[:, 2]) & (T[:, 2] < np.pi))
    assert close(T, se2.from_complex(position, np.exp(1j * theta)))


def test_log_exp_match_gtsam_on_a_grid():
    rng = np.random.default_rng(7)
    w = np.linspace(-3.1, 3.1, 63)
    T = np.column_stack([rng.normal(scale=5, size=(63, 2)), w])
    for k in range(len(T)):
        assert np.allclose(se2.log(T[k]), gtsam.Pose2.Logmap(gtsam.Pose2(*T[k])), atol=1e-9)
        e = gtsam.Pose2.Expmap(T[k])
        assert close(se2.exp(T[k]), np.array([e.x(), e.y(), e.theta()]))


def test_small_angle_series_against_extended_precision():
    for w in (0.3, 1e-3, 2e-5, 1e-5 / 3, 1e-7, 1e-9, 1e-12):
        x, y = np.longdouble(16.25), np.longdouble(-3.5)
        wl = np.longdouble(w)
        a, b = np.sin(wl) / wl, 2 * np.sin(wl / 2) ** 2 / wl  # no cancellation in b
        det = a * a + b * b
        ref = np.array([(a * x + b * y) / det, (-b * x + a * y) / det], dtype=np.float64)
        assert np.allclose(se2.log(np.array([16.25, -3.5, w]))[:2], ref, rtol=1e-12, atol=0)


# ----- Jacobians against central finite differences --------------------------------------

twist = st.floats(-3, 3, allow_nan=False)


def numeric_jacobian(f, x, h=1e-6):
    """d f / d x by central differences, f: (3,) -> (3,) with angles wrapped."""
    cols = []
    for a in range(3):
        d = np.zeros(3)
        d[a] = h
        diff = f(x + d) - f(x - d)
        diff[2] = se2.wrap_angle(diff[2])
        cols.append(diff / (2 * h))
    return np.stack(cols, axis=-1)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, (3,), elements=twist))
def test_right_jacobian_matches_finite_differences(xi):
    # Exp(xi + d) = Exp(xi) Exp(Jr d): Jr = d/dd Log(Exp(xi)^-1 Exp(xi + d)) at d = 0
    J = se2.right_jacobian(xi[None])[0]
    num = numeric_jacobian(lambda x: se2.log(se2.between(se2.exp(xi), se2.exp(x))), xi)
    assert np.allclose(J, num, atol=1e-6)


def test_right_jacobian_small_angle_branch_is_continuous():
    # the series branch (|w| < 1e-4) and the closed form meet at the switch
    xi = np.array([[0.3, -0.7, 1e-4 * (1 - 1e-9)], [0.3, -0.7, 1e-4]])
    J = se2.right_jacobian(xi)
    assert np.allclose(J[0], J[1], atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(pose_batches(1), pose_batches(1))
def test_compose_and_between_jacobians_match_finite_differences(A, B):
    a, b = A[0], B[0]
    J_a, J_b = se2.compose_jacobians(a, b)
    assert np.allclose(J_a, numeric_jacobian(lambda x: se2.compose(x, b), a), atol=1e-5)
    assert np.allclose(J_b, numeric_jacobian(lambda x: se2.compose(a, x), b), atol=1e-5)
    H_i, H_j = se2.between_jacobians(a, b)
    assert np.allclose(H_i, numeric_jacobian(lambda x: se2.between(x, b), a), atol=1e-5)
    assert np.allclose(H_j, numeric_jacobian(lambda x: se2.between(a, x), b), atol=1e-5)


@settings(max_examples=40, deadline=None)
@given(pose_batches(1), arrays(np.float64, (3,), elements=st.floats(-1, 1)))
def test_tangent_frame_is_the_first_order_retraction(A, d):
    T = A[0]
    h = 1e-6
    step = (se2.compose(T, se2.exp(h * d)) - T) / h
    step[2] = se2.wrap_angle(step[2] * h) / h
    assert np.allclose(step, se2.tangent_frame(T) @ d, atol=1e-4)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, (4, 3), elements=twist))
def test_right_jacobian_inverse_is_the_inverse(xi):
    assert np.allclose(se2.right_jacobian_inverse(xi), np.linalg.inv(se2.right_jacobian(xi)),
                       atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(pose_batches(1), pose_batches(1), arrays(np.float64, (3,), elements=st.floats(-1, 1)))
def test_residual_jacobians_match_finite_differences_of_right_perturbations(A, B, small):
    # z near the true relative pose keeps the residual away from Log's cut at |theta| = pi
    a, b = A[0], B[0]
    z = se2.compose(se2.between(a, b), se2.exp(0.3 * small))

    def residual(Ti, Tj):
        return se2.log(se2.between(z, se2.between(Ti, Tj)))

    e, J_i, J_j = se2.residual_jacobians(a[None], b[None], z[None])
    assert np.allclose(e[0], residual(a, b))
    num_i = numeric_jacobian(lambda d: residual(se2.compose(a, se2.exp(d)), b), np.zeros(3))
    num_j = numeric_jacobian(lambda d: residual(a, se2.compose(b, se2.exp(d))), np.zeros(3))
    assert np.allclose(J_i[0], num_i, atol=1e-5 * (1 + np.abs(num_i).max()))
    assert np.allclose(J_j[0], num_j, atol=1e-5)


def test_residual_jacobians_equal_their_composition_from_the_primitives():
    rng = np.random.default_rng(7)
    m = 500
    Ti = np.column_stack([rng.normal(0, 20, (m, 2)), rng.uniform(-np.pi, np.pi, m)])
    Tj = np.column_stack([rng.normal(0, 20, (m, 2)), rng.uniform(-np.pi, np.pi, m)])
    noise = rng.normal(0, 0.3, (m, 3))
    noise[:20] *= 1e-7  # the series branch near e_theta = 0
    z = se2.compose(se2.between(Ti, Tj), se2.exp(noise))
    T_ij = se2.between(Ti, Tj)
    e_ref = se2.log(se2.between(z, T_ij))
    J_j_ref = se2.right_jacobian_inverse(e_ref)
    J_i_ref = -J_j_ref @ se2.adjoint(se2.inverse(T_ij))
    e, J_i, J_j = se2.residual_jacobians(Ti, Tj, z)
    np.testing.assert_allclose(e, e_ref, atol=1e-12)
    np.testing.assert_allclose(J_j, J_j_ref, atol=1e-12)
    np.testing.assert_allclose(J_i, J_i_ref, atol=1e-10 * np.abs(J_i_ref).max())


def test_log_translation_inverse_is_logs_translation_part():
    rng = np.random.default_rng(8)
    T = np.column_stack([rng.normal(0, 5, (200, 2)), rng.uniform(-np.pi, np.pi, 200)])
    T[:10, 2] *= 1e-7  # the series branch
    V_inv = se2.log_translation_inverse(T[:, 2])
    np.testing.assert_allclose(np.einsum("mab,mb->ma", V_inv, T[:, :2]), se2.log(T)[:, :2],
                               atol=1e-12)


@given(pose_batches(12), pose_batches(12), pose_batches(12))
def test_edge_residual_is_log_of_the_measured_between(A, B, Z):
    Z[:4] = se2.compose(se2.between(A[:4], B[:4]), Z[:4] * 1e-7)  # residual angles near 0
    Z[4:6, 2] = se2.wrap_angle(B[4:6, 2] - A[4:6, 2] - np.pi + 1e-12)  # and near +-pi
    ref = se2.log(se2.between(Z, se2.between(A, B)))
    got = se2.edge_residual(A, B, Z)
    assert close(got, ref)
    assert np.all(got[:, 2] >= -np.pi) and np.all(got[:, 2] < np.pi)


@settings(deadline=None)
@given(pose_batches(9), pose_batches(15), st.integers(0, 2**32 - 1))
def test_the_node_level_residual_and_jacobians_are_the_row_level_ones(poses, Z, seed):
    """`edge_residual_at` / `residual_jacobians_at` (trig once per node, column gathers) give
    what the row-level functions give on the gathered poses, repeated ends included."""
    rng = np.random.default_rng(seed)
    i, j = rng.integers(0, 9, 15), rng.integers(0, 9, 15)
    np.testing.assert_allclose(se2.edge_residual_at(poses, i, j, Z),
                               se2.edge_residual(poses[i], poses[j], Z), rtol=1e-12, atol=1e-12)
    for got, ref in zip(se2.residual_jacobians_at(poses, i, j, Z),
                        se2.residual_jacobians(poses[i], poses[j], Z), strict=True):
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)
