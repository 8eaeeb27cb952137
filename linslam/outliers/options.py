"""`OutlierOptions`: the knobs of outlier removal, the phase the registry runs before a solve.

`linslam.methods` holds, per method, whether it accepts removal; those methods' configs carry
these fields beside the back-end's (`--set outlier_removal=true` means the same on `linear-*`,
`gtsam-lm` and its robust variants, and `gtsam-gnc`). The evidence behind the defaults is in
experiments/evidence/linear_best_evidence.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from linslam.errors import InputError

UnsupportedPolicy = Literal["keep", "drop", "verify"]


@dataclass(frozen=True)
class OutlierOptions:
    """Outlier removal before the solve (paper section 6), its prior and its decision rule."""

    outlier_removal: bool = False
    """Remove edges whose measurement disagrees with the same relative pose composed along
    other paths (paper section 6) before the back-end runs; the removed edges are listed in
    `diagnostics["rejected_edges"]` and the time is the phase `outlier_removal`."""
    outlier_unsupported: UnsupportedPolicy = "verify"
    """A non-odometry edge with fewer than `outlier_min_support` alternatives is kept, dropped,
    or tested by a chi-square test against the verified graph's estimate
    (`linslam.outliers.verify`, beyond the paper). Odometry is never dropped for lack of support."""
    outlier_verify_alpha: float = 1e-4
    """With "verify": the test's false-rejection probability for a genuine closure whose
    information is right (rejected above the (1 - alpha) quantile of chi2(3))."""
    outlier_iqr_k: float = 1.5
    """k of the IQR fence [Q1 - k IQR, Q3 + k IQR] per component (Tukey's 1.5)."""
    outlier_max_paths: int = 4
    """At most this many alternatives of each length per edge, those with the lowest summed
    prior outlier probability."""
    outlier_max_length: int = 5
    """Longest path composed, in edges (1-5): 3 is the paper's; longer paths verify genuine
    closures that lie on no short cycle, at more enumeration time."""
    outlier_min_support: int = 1
    """Fewest alternatives for the IQR test to decide an edge; with fewer the edge follows
    `outlier_unsupported`."""
    outlier_sigma_thres1: float | None = None
    """sigma_thres1 of the paper's prior: sigma^2 below its square gives `outlier_prior_low`
    (sigma^2: mean of the covariance diagonal). None: 1.5 times the graph's median sigma."""
    outlier_sigma_thres2: float | None = None
    """sigma_thres2: below it `outlier_prior_mid`, above it `outlier_prior_high`. None: 3 times
    the graph's median sigma."""
    outlier_prior_low: float = 0.1
    """Prior outlier probability below sigma_thres1 (paper: 0.1)."""
    outlier_prior_mid: float = 0.2
    """Prior outlier probability between the thresholds (paper: 0.2)."""
    outlier_prior_high: float = 0.3
    """Prior outlier probability above sigma_thres2 (paper: 0.3)."""
    outlier_iqr_floor: float = 3.0
    """Smallest IQR the fence uses, in standard deviations of (direct - alternative) per
    component (beyond the paper): noise alone, or rounding on a noise-free graph, flags no edge."""
    outlier_max_degree: int = 16
    """Paths leave each node only along its this-many half-edges of lowest prior probability
    (odometry first among equals), which bounds the enumeration at hubs."""
    outlier_iterate: bool = True
    """Repeat the test with only the kept edges as support until the kept set stops changing
    (at most `MAX_PASSES` passes): a removed edge no longer supports others."""

    def __post_init__(self) -> None:
        validate_outlier_knobs(self)


def validate_outlier_knobs(k: OutlierOptions) -> None:
    """`InputError` naming the first knob with an impossible value."""
    if not k.outlier_iqr_k >= 0:
        raise InputError(f"outlier_iqr_k must be >= 0, got {k.outlier_iqr_k!r}")
    if k.outlier_max_paths < 1:
        raise InputError(f"outlier_max_paths must be >= 1, got {k.outlier_max_paths!r}")
    if not 0 < k.outlier_verify_alpha < 1:
        raise InputError(f"outlier_verify_alpha must be in (0, 1), got {k.outlier_verify_alpha!r}")
    if not 1 <= k.outlier_max_length <= 5:
        raise InputError(f"outlier_max_length must be in 1..5, got {k.outlier_max_length!r}")
    if k.outlier_min_support < 1:
        raise InputError(f"outlier_min_support must be >= 1, got {k.outlier_min_support!r}")
    if k.outlier_max_degree < 2:
        raise InputError(f"outlier_max_degree must be >= 2, got {k.outlier_max_degree!r}")
    if not k.outlier_iqr_floor >= 0:
        raise InputError(f"outlier_iqr_floor must be >= 0, got {k.outlier_iqr_floor!r}")
    for name in ("outlier_sigma_thres1", "outlier_sigma_thres2"):
        v = getattr(k, name)
        if v is not None and not v > 0:
            raise InputError(f"{name} must be > 0, got {v!r}")
    if (
        k.outlier_sigma_thres1 is not None
        and k.outlier_sigma_thres2 is not None
        and k.outlier_sigma_thres2 < k.outlier_sigma_thres1
    ):
        raise InputError("outlier_sigma_thres2 must be >= outlier_sigma_thres1")
    for name in ("outlier_prior_low", "outlier_prior_mid", "outlier_prior_high"):
        v = getattr(k, name)
        if not 0 <= v <= 1:
            raise InputError(f"{name} must be in [0, 1], got {v!r}")


OutlierKnobs = OutlierOptions
"""The former name of `OutlierOptions`."""
