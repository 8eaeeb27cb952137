"""Sigma_1: the variance of each complex equation, from the edge's 3x3 information matrix.

The paper (section 4.3) uses "a single variance sigma_ij^2 to represent the variance of the
entire pose transformation" for both equations of an edge and leaves open how it follows from
a 3x3 covariance. The options (`LinearConfig.edge_variance`):

- "paper": sigma^2 = mean of the diagonal of C = I^-1, (C_xx + C_yy + C_tt) / 3. (Any other
  fixed multiple of the trace gives the same anchored solution: only ratios of weights matter.)
- "unit": sigma^2 = 1 (ordinary least squares).
- "translation": sigma^2 = (C_xx + C_yy) / 2, the rotation variance ignored.
- "propagated" (beyond the paper): the first-order variance of the equation's complex residual
  r at the true points when the measurement is perturbed as g2o/GTSAM model it,
  z_ij <- z_ij Exp(delta), delta ~ N(0, C). The measurement enters an equation only through
  the local virtual point z_k (k = j_x or j_y), z_jx = t + L r, z_jy = t + i L r, whose
  perturbation is dz_jx = R dt + i L r dtheta, dz_jy = R dt - L r dtheta (R the measured
  rotation). With the 2x3 real Jacobians J_k of these points, E|dz_k|^2 = tr(J_k C J_k^T):

      E|dz_jx|^2 = C_xx + C_yy + 2 L C_yt + L^2 C_tt
      E|dz_jy|^2 = C_xx + C_yy - 2 L C_xt + L^2 C_tt

  and dr = g dz_k with the equation's gain g = dr/dz_k (`equations.triangle_coefficients`), so
  Var r = |g|^2 E|dz_k|^2. One real scalar per complex equation treats the residual's real and
  imaginary parts alike (a 2x2 weight would break the complex-linear structure), and the
  correlation between an edge's two equations is ignored, as in the paper's diagonal Sigma_1.
"""

from __future__ import annotations

from typing import get_args

import numpy as np

from linslam.information import covariances
from linslam.linear.config import EdgeVariance
from linslam.types import FloatArray


def point_variances(cov: FloatArray, axis_length: float) -> tuple[FloatArray, FloatArray]:
    """(E|dz_jx|^2, E|dz_jy|^2): the variance of the measured virtual points in frame i."""
    L = axis_length
    trans = cov[:, 0, 0] + cov[:, 1, 1]
    rot = L * L * cov[:, 2, 2]
    return trans + 2.0 * L * cov[:, 1, 2] + rot, trans - 2.0 * L * cov[:, 0, 2] + rot


def equation_variances(
    mode: EdgeVariance,
    information: FloatArray,
    axis_length: float,
    gain2_x: FloatArray,
    gain2_y: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Variances of the j_x and j_y equations of every edge, each of shape (m,).

    `gain2_x`, `gain2_y` are |dr/dz_k|^2 of the two equations (used by "propagated" only).
    """
    m = len(information)
    if mode == "unit":
        ones = np.ones(m)
        return ones, ones.copy()
    cov = covariances(information)
    if mode == "paper":
        s2 = (cov[:, 0, 0] + cov[:, 1, 1] + cov[:, 2, 2]) / 3.0
        return s2, s2.copy()
    if mode == "translation":
        s2 = 0.5 * (cov[:, 0, 0] + cov[:, 1, 1])
        return s2, s2.copy()
    if mode == "propagated":
        vx, vy = point_variances(cov, axis_length)
        return gain2_x * vx, gain2_y * vy
    raise ValueError(f"edge_variance {mode!r}: expected one of {get_args(EdgeVariance)}")
