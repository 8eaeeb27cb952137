"""Measurement noise for generated graphs: Gaussian or heavy-tailed (Student-t) on SE(2).

Convention (one for the whole package): an error `e = (e_x, e_y, e_theta)` is a tangent-space
perturbation on the right, and the noisy measurement of the true relative pose `T_i_j` is

    z = T_i_j * Exp(-e)            (`perturb`)

so that the cost's residual at the truth, `Logmap(z^-1 * T_i_j)` (`linslam.cost.edge_residuals`),
is exactly `e` (as long as |e_theta| < pi). The information written on the edge is the inverse
of the covariance of `e`, so at the truth `sum e^T I e` over m edges follows chi2(3m) for
Gaussian noise.

Student-t noise is the multivariate t: `e = L g / sqrt(w / dof)` with `g ~ N(0, I3)`,
`w ~ chi2(dof)` drawn once per edge (one bad scan match spoils all three components of an edge)
and `L L^T = S` the configured scale matrix. Its covariance is `S dof / (dof - 2)` for dof > 2,
and `information()` returns the inverse of that, so the written information matches the noise
actually drawn. For dof <= 2 the covariance is infinite; `information()` then returns `S^-1`,
the information of the scale (the best a front-end could claim).

Per-edge spread (`NoiseModel.spread` = s > 1): real front-ends write a different, anisotropic
information matrix on every edge. Each edge then gets its own scale matrix: the configured
sigmas of x, y and theta each multiplied by an independent log-uniform factor in [1/s, s], and
an x-y correlation uniform in [-0.5, 0.5] * (s - 1)/s added to the configured one. The error of
each edge is drawn from its own matrix and the information written is its inverse (symmetrised),
so the chi2(3m) statement above still holds. s = 1 is exactly the shared-matrix model, and draws
nothing extra from the random stream.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from linslam import se2
from linslam.errors import InputError
from linslam.types import FloatArray

MAX_SPREAD = 100.0
"""Largest per-edge spread s: the sigmas of one edge then differ by up to s^2 = 1e4 and its
information's condition number by up to s^4 = 1e8 (with equal configured sigmas), below the
graph's limit of 1e12; far larger spreads overflow the drawn covariances."""


def _check_spd(S: FloatArray, what: str) -> None:
    if S.shape[-2:] != (3, 3) or not np.all(np.isfinite(S)):
        raise InputError(f"{what} must be finite 3x3 matrices")
    if np.abs(S - np.swapaxes(S, -1, -2)).max() > 1e-12 * max(np.abs(S).max(), 1e-300):
        raise InputError(f"{what} must be symmetric")
    if np.linalg.eigvalsh(S)[..., 0].min() <= 0:
        raise InputError(f"{what} must be positive definite")


def variance_factor(dof: float | None) -> float:
    """Covariance / scale^2 of the noise: 1 for Gaussian, dof/(dof-2) for Student-t, dof > 2."""
    if dof is None:
        return 1.0
    if dof <= 2:
        return 1.0  # infinite covariance: the information of the scale is used (module doc)
    return dof / (dof - 2.0)


def whitened(rng: np.random.Generator, m: int, dof: float | None = None) -> FloatArray:
    """(m, 3) standard draws: N(0, I3), or the multivariate t with identity scale."""
    g = rng.standard_normal((m, 3))
    if dof is None:
        return g
    w = rng.chisquare(dof, size=m)
    return g / np.sqrt(w / dof)[:, None]


def draw_with_scale(
    rng: np.random.Generator, scale: ArrayLike, dof: float | None = None
) -> FloatArray:
    """(m, 3) errors with per-edge scale matrices `scale` (m, 3, 3) (the covariance if Gaussian)."""
    S = np.asarray(scale, dtype=np.float64)
    L = np.linalg.cholesky(S)
    w = whitened(rng, S.shape[0], dof)
    return np.einsum("mij,mj->mi", L, w)


def information_for(scale: ArrayLike, dof: float | None = None) -> FloatArray:
    """Information matching `draw_with_scale(rng, scale, dof)`: inverse covariance, (m, 3, 3)."""
    S = np.asarray(scale, dtype=np.float64)
    info = np.asarray(np.linalg.inv(S), dtype=np.float64) / variance_factor(dof)
    return np.asarray(0.5 * (info + np.swapaxes(info, -1, -2)), dtype=np.float64)


def perturb(T_i_j: ArrayLike, e: ArrayLike) -> FloatArray:
    """Noisy measurements z = T_i_j * Exp(-e): the cost residual at the truth is exactly e."""
    return se2.compose(T_i_j, se2.exp(-np.asarray(e, dtype=np.float64)))


@dataclass(frozen=True)
class NoiseModel:
    """Noise on every edge of a generated graph (order x, y, theta; metres and radians)."""

    covariance: tuple[tuple[float, float, float], ...] = (
        (0.02**2, 0.0, 0.0),
        (0.0, 0.02**2, 0.0),
        (0.0, 0.0, 0.02**2),
    )
    """The 3x3 covariance of a Gaussian error; for Student-t, its scale matrix S."""
    dof: float | None = None
    """Degrees of freedom of a heavy-tailed Student-t error; None means Gaussian."""
    spread: float = 1.0
    """Per-edge spread s >= 1 of the noise (module doc): each edge's sigmas are scaled by
    log-uniform factors in [1/s, s] and get a random x-y correlation of at most
    0.5 (s - 1)/s. 1: every edge has the configured matrix."""

    def __post_init__(self) -> None:
        S = np.asarray(self.covariance, dtype=np.float64)
        if S.shape != (3, 3):
            raise InputError(f"noise covariance must be 3x3, got shape {S.shape}")
        _check_spd(S, "noise covariance")
        if self.dof is not None and not (np.isfinite(self.dof) and self.dof > 0):
            raise InputError(f"Student-t dof must be > 0, got {self.dof!r}")
        if not (np.isfinite(self.spread) and 1 <= self.spread <= MAX_SPREAD):
            raise InputError(f"noise spread must be in [1, {MAX_SPREAD:g}], got {self.spread!r}")
        R = S / np.sqrt(np.outer(np.diag(S), np.diag(S)))
        if self.spread > 1 and abs(R[0, 1]) + 0.5 * (self.spread - 1) / self.spread >= 1:
            raise InputError("noise spread: the configured x-y correlation leaves no room")
        object.__setattr__(self, "covariance", tuple(tuple(float(v) for v in r) for r in S))

    @classmethod
    def from_sigmas(
        cls,
        sigma_x: float,
        sigma_y: float,
        sigma_theta: float,
        dof: float | None = None,
        spread: float = 1.0,
    ) -> NoiseModel:
        """Independent errors with standard deviations (for Student-t: scales) per component."""
        d = []
        for name, s in (("sigma_x", sigma_x), ("sigma_y", sigma_y), ("sigma_theta", sigma_theta)):
            if not (np.isfinite(s) and s > 0):
                raise InputError(f"noise {name} must be > 0, got {s!r}")
            with np.errstate(over="ignore", under="ignore"):
                variance = float(np.square(np.float64(s)))
            if not (np.isfinite(variance) and variance > 0):
                raise InputError(f"noise {name} {s!r}: its variance {variance!r} is not a "
                                 "finite number > 0")
            d.append(variance)
        cov = ((d[0], 0.0, 0.0), (0.0, d[1], 0.0), (0.0, 0.0, d[2]))
        return cls(cov, dof, spread)

    @property
    def scale(self) -> FloatArray:
        """The configured 3x3 matrix S (covariance if Gaussian, scale if Student-t)."""
        return np.array(self.covariance, dtype=np.float64)

    def covariance_matrix(self) -> FloatArray:
        """Covariance of the errors actually drawn (S dof/(dof-2) for Student-t, dof > 2)."""
        return self.scale * variance_factor(self.dof)

    def information(self) -> FloatArray:
        """3x3 information written on the edges: the inverse of `covariance_matrix()`."""
        return information_for(self.scale[None], self.dof)[0]

    def edge_scales(self, rng: np.random.Generator, m: int) -> FloatArray:
        """(m, 3, 3) per-edge scale matrices for spread > 1 (module doc); draws 4 m numbers."""
        s = self.spread
        S = self.scale
        factor = np.exp(rng.uniform(-np.log(s), np.log(s), size=(m, 3)))
        rho = rng.uniform(-0.5, 0.5, size=m) * ((s - 1.0) / s)
        sigma = np.sqrt(np.diag(S))
        R = np.broadcast_to(S / np.outer(sigma, sigma), (m, 3, 3)).copy()
        R[:, 0, 1] += rho
        R[:, 1, 0] += rho
        sig = sigma * factor
        scales = R * sig[:, :, None] * sig[:, None, :]
        return np.asarray(0.5 * (scales + np.swapaxes(scales, -1, -2)), dtype=np.float64)

    def draw(self, rng: np.random.Generator, m: int) -> FloatArray:
        """(m, 3) errors."""
        L = np.linalg.cholesky(self.scale)
        return whitened(rng, m, self.dof) @ L.T

    def apply(
        self, rng: np.random.Generator, T_i_j: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(measurements, information (m,3,3), errors) for true relative poses T_i_j (m, 3)."""
        T = np.asarray(T_i_j, dtype=np.float64)
        if self.spread > 1:
            scales = self.edge_scales(rng, T.shape[0])
            e = draw_with_scale(rng, scales, self.dof)
            return perturb(T, e), information_for(scales, self.dof), e
        e = self.draw(rng, T.shape[0])
        info = np.broadcast_to(self.information(), (T.shape[0], 3, 3)).copy()
        return perturb(T, e), info, e
