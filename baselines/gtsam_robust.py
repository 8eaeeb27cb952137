"""LM with a robust kernel on every edge: Huber, Cauchy, Dynamic Covariance Scaling (DCS).

Each wraps every edge's Gaussian model in `noiseModel.Robust.Create(mEstimator.X(k), model)`;
GTSAM then minimises sum rho(d_e) with d_e the whitened residual norm sqrt(e^T I e). The final
weight of each edge, w(d) as GTSAM's `mEstimator.weight`, is computed in numpy at the result
and reported in `diagnostics["weights"]`; the edges with w < `rejected_weight` are
`rejected_edges` (with `precision` and `recall` against the labels), so every robust method's
detection is scored the same way. The default threshold 0.1 means an edge keeps less than a
tenth of its least-squares weight: Huber (k = 1.345) at d > 13.45, Cauchy (k = 2.3849) at
d > 7.15, DCS (phi = 10) at d^2 > 53.2 (DCS scales the information by s^2,
s = min(1, 2 phi / (phi + d^2)), Agarwal et al. 2013).
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from baselines.gtsam_optim import LMConfig, RobustKernel, solve_nonlinear
from linslam.errors import InputError
from linslam.estimate import Estimate
from linslam.graph import PoseGraph
from linslam.types import FloatArray


@dataclass(frozen=True)
class RobustLMConfig(LMConfig):
    """LM with a robust kernel; what counts as a rejected edge."""

    rejected_weight: float = 0.1
    """Edges whose final kernel weight w(d) is below this are listed in `rejected_edges`."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 0 < self.rejected_weight <= 1:
            raise InputError(f"rejected_weight must be in (0, 1], got {self.rejected_weight!r}")


@dataclass(frozen=True)
class HuberLMConfig(RobustLMConfig):
    """LM with a Huber kernel on each edge's whitened residual norm."""

    kernel_k: float = 1.345
    """Huber threshold on the whitened residual norm (1.345: 95% efficiency on Gaussian data)."""


@dataclass(frozen=True)
class CauchyLMConfig(RobustLMConfig):
    """LM with a Cauchy kernel on each edge's whitened residual norm."""

    kernel_k: float = 2.3849
    """Cauchy scale on the whitened residual norm (2.3849: 95% efficiency on Gaussian data)."""


@dataclass(frozen=True)
class DcsLMConfig(RobustLMConfig):
    """LM with Dynamic Covariance Scaling (`mEstimator.DCS`, Agarwal et al. 2013)."""

    kernel_k: float = 10.0
    """phi of DCS: an edge with squared whitened residual d^2 > phi has its information scaled
    by (2 phi / (phi + d^2))^2. 10, not Agarwal et al.'s 1: from the spanning-tree guess
    phi = 1 flattens nearly every residual and LM stops after one step (cost 3935 on a
    32-edge test graph whose optimum is 5.2; ATE 11-13 m on the 3500-pose acceptance graphs,
    against 0.68 m with phi = 10 or 100)."""


def huber_weight(d: FloatArray, k: float) -> FloatArray:
    """Huber weight min(1, k / d)."""
    return np.minimum(1.0, k / np.maximum(d, 1e-300))


def cauchy_weight(d: FloatArray, k: float) -> FloatArray:
    """Cauchy weight 1 / (1 + (d / k)^2)."""
    return 1.0 / (1.0 + (d / k) ** 2)


def dcs_weight(d: FloatArray, phi: float) -> FloatArray:
    """DCS weight (2 phi / (phi + d^2))^2 where d^2 > phi, else 1."""
    d2 = d * d
    return np.where(d2 > phi, (2.0 * phi / (phi + d2)) ** 2, 1.0)


def solve_lm_huber(
    graph: PoseGraph,
    config: HuberLMConfig | None = None,
    initial: FloatArray | Estimate | None = None,
    *,
    method: str = "gtsam-lm-huber",
) -> Estimate:
    """LM with `Robust.Create(mEstimator.Huber(k), Gaussian.Information(I))` on every edge."""
    config = config or HuberLMConfig()
    k = float(config.kernel_k)
    kernel = RobustKernel(
        gtsam.noiseModel.mEstimator.Huber.Create(k),
        lambda d: huber_weight(d, k),
        config.rejected_weight,
    )
    return solve_nonlinear(graph, config, initial, method=method, robust=kernel)


def solve_lm_cauchy(
    graph: PoseGraph,
    config: CauchyLMConfig | None = None,
    initial: FloatArray | Estimate | None = None,
    *,
    method: str = "gtsam-lm-cauchy",
) -> Estimate:
    """LM with `Robust.Create(mEstimator.Cauchy(k), Gaussian.Information(I))` on every edge."""
    config = config or CauchyLMConfig()
    k = float(config.kernel_k)
    kernel = RobustKernel(
        gtsam.noiseModel.mEstimator.Cauchy.Create(k),
        lambda d: cauchy_weight(d, k),
        config.rejected_weight,
    )
    return solve_nonlinear(graph, config, initial, method=method, robust=kernel)


def solve_lm_dcs(
    graph: PoseGraph,
    config: DcsLMConfig | None = None,
    initial: FloatArray | Estimate | None = None,
    *,
    method: str = "gtsam-lm-dcs",
) -> Estimate:
    """LM with `Robust.Create(mEstimator.DCS(phi), Gaussian.Information(I))` on every edge."""
    config = config or DcsLMConfig()
    phi = float(config.kernel_k)
    kernel = RobustKernel(
        gtsam.noiseModel.mEstimator.DCS.Create(phi),
        lambda d: dcs_weight(d, phi),
        config.rejected_weight,
    )
    return solve_nonlinear(graph, config, initial, method=method, robust=kernel)
