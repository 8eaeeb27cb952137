"""Procedure 7: the map scale rho from the quartic J(rho) = J1 + J2.

After the anchored solve every virtual point is an affine function of rho, v(rho) = v0 + rho v1
(v0 = 0 when all equations are homogeneous), and so is every node position,
p(rho) = a + rho b with a = N v0, b = N v1. Then

    J1 = sum_i (|p_i - p_ix|^2 - L^2)^2 + (|p_i - p_iy|^2 - L^2)^2   (axes of length L)
    J2 = sum_ij (|p_i - p_j|^2 - |t_ij|^2)^2                        (edge lengths)

(the paper has L = 1). Each |d(rho)|^2 = |alpha + rho beta|^2 is a quadratic in rho, so J is a
quartic and dJ/drho = 0 a cubic. Its roots come from `np.roots` (in closed form when J is
even, as for homogeneous equations); complex roots are discarded,
and of the real ones the minimum of J with J'' > 0 and rho > 0 is chosen (rho < 0 turns the
anchor frame by pi; in the homogeneous case J is even and -rho is the same map). Because
p_i is defined by p_iy - p_i = i (p_ix - p_i), both J1 terms of a node are equal.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np

from linslam.errors import SolverError
from linslam.graph import PoseGraph
from linslam.linear.config import ScaleTerms
from linslam.linear.equations import node_positions
from linslam.types import BoolArray, ComplexArray, FloatArray

#: a root of dJ/drho counts as real when |Im| <= this times max(1, |root|)
REAL_ROOT_TOL = 1e-7


@dataclass(frozen=True)
class ScaleChoice:
    """The outcome of Procedure 7, with everything needed to check it."""

    rho: float
    """The chosen map scale."""
    coefficients: FloatArray
    """J(rho) = A rho^4 + B rho^3 + C rho^2 + D rho + E as [A, B, C, D, E]."""
    roots: ComplexArray
    """All roots of dJ/drho (up to three)."""
    is_real: BoolArray
    """Which roots count as real."""
    J_at_roots: FloatArray
    """J at the real part of each root (NaN for a discarded complex root)."""
    second_derivative: FloatArray
    """J'' at the real part of each root (NaN for a discarded complex root)."""
    message: str
    """How rho was chosen (and any fallback)."""


def quartic_of_distances(
    alpha: ComplexArray | None, beta: ComplexArray, target: FloatArray | float
) -> FloatArray:
    """Coefficients [A..E] of sum_k (|alpha_k + rho beta_k|^2 - target_k)^2; alpha None is
    zero (homogeneous equations), whose even quartic needs only A, C and E."""
    c2 = beta.real**2 + beta.imag**2
    if alpha is None:
        if np.ndim(target) == 0:
            common = float(target)  # one target (the axis length): its sums in closed form
            return np.array([np.dot(c2, c2), 0.0, -2.0 * common * np.sum(c2), 0.0,
                             common * common * len(c2)])
        each = np.asarray(target)
        return np.array([np.dot(c2, c2), 0.0, -2.0 * np.dot(c2, each), 0.0, np.dot(each, each)])
    t = np.broadcast_to(target, c2.shape)
    c1 = 2.0 * (np.conj(alpha) * beta).real
    c0 = alpha.real**2 + alpha.imag**2 - t
    return np.array(
        [
            np.sum(c2 * c2),
            np.sum(2.0 * c1 * c2),
            np.sum(c1 * c1 + 2.0 * c2 * c0),
            np.sum(2.0 * c1 * c0),
            np.sum(c0 * c0),
        ]
    )


def scale_polynomial(
    graph: PoseGraph,
    virtual0: ComplexArray,
    virtual1: ComplexArray,
    axis_length: float,
    terms: ScaleTerms = "J1+J2",
) -> FloatArray:
    """The quartic J(rho) for v(rho) = virtual0 + rho * virtual1, as [A, B, C, D, E]
    (all zero for terms "none", which `choose_scale` answers with rho = 1)."""
    if terms not in ("J1+J2", "J1", "J2", "none"):
        raise ValueError(f"scale_terms {terms!r}: expected J1+J2, J1, J2 or none")
    coeffs = np.zeros(5)
    b = node_positions(virtual1)
    homogeneous = not np.any(virtual0)  # then J is even in rho
    a = None if homogeneous else node_positions(virtual0)
    if terms in ("J1+J2", "J1"):
        for axis in (0, 1):  # p_i - p_ix, p_i - p_iy
            alpha = None if a is None else a - virtual0[axis::2]
            coeffs += quartic_of_distances(alpha, b - virtual1[axis::2], axis_length**2)
    if terms in ("J1+J2", "J2"):
        t2 = graph.measurement[:, 0] ** 2 + graph.measurement[:, 1] ** 2
        i, j = graph.i, graph.j
        coeffs += quartic_of_distances(None if a is None else a[i] - a[j], b[i] - b[j], t2)
    return coeffs


def choose_scale(coefficients: FloatArray) -> ScaleChoice:
    """Solve dJ/drho = 0 and pick the minimising real root (Procedure 7).

    At most three roots: they are evaluated one by one in Python floats (Horner), which for
    three values is several times faster than NumPy's calls on three-element arrays."""
    J = np.asarray(coefficients, dtype=np.float64)
    if not np.all(np.isfinite(J)):
        raise SolverError(
            f"linear failed: the scale polynomial J(rho) is not finite ({J.tolist()}): an "
            "overflow in the distances (coordinates near the largest double)"
        )
    A, B, C, D, E = J.tolist()
    roots: list[complex]
    if A != 0 and B == 0 and D == 0:
        # even quartic (homogeneous equations): dJ/drho = 2 rho (2 A rho^2 + C), roots 0 and
        # +-sqrt(-C / 2A) in closed form (what np.roots finds, without its eigenvalue solve)
        half = cmath.sqrt(-C / (2.0 * A))
        roots = [half, -half, 0j] if C != 0 else [0j, 0j, 0j]
    else:
        dJ = np.array([4.0 * A, 3.0 * B, 2.0 * C, D])
        nonzero = np.flatnonzero(dJ != 0)
        roots = [complex(r) for r in np.roots(dJ[nonzero[0]:])] if len(nonzero) else []
    is_real = [abs(r.imag) <= REAL_ROOT_TOL * max(1.0, abs(r)) for r in roots]
    J_at, d2_at = [], []
    for r, real in zip(roots, is_real, strict=True):
        x = r.real
        J_at.append((((A * x + B) * x + C) * x + D) * x + E if real else math.nan)
        d2_at.append((12.0 * A * x + 6.0 * B) * x + 2.0 * C if real else math.nan)
    minima = [k for k, real in enumerate(is_real) if real and d2_at[k] > 0]
    positive = [k for k in minima if roots[k].real > 0]
    if positive:
        rho, message = roots[min(positive, key=J_at.__getitem__)].real, "minimum of J with rho > 0"
    elif minima:
        rho = roots[min(minima, key=J_at.__getitem__)].real
        message = "no minimum of J at rho > 0; took the lowest minimum"
    elif not np.any(J):
        rho, message = 1.0, "rho fixed at 1 (no scale terms)"
    else:
        rho, message = 1.0, "J(rho) has no minimum (degenerate polynomial); kept rho = 1"
    return ScaleChoice(
        float(rho), J, np.array(roots, dtype=np.complex128), np.array(is_real, dtype=bool),
        np.array(J_at), np.array(d2_at), message,
    )
