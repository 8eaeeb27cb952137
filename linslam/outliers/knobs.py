"""`OutlierKnobs`: the outlier-removal fields, declared once and inherited by back-end configs.

`linslam.linear.config.LinearConfig` and `baselines.gtsam_optim.LMConfig` both inherit this
frozen dataclass, so `--set outlier_removal=true` (and every other `outlier_*` knob) means the
same on `linear-*` and on `gtsam-lm` and its robust variants. The defaults were chosen on
generated Manhattan-like graphs with 5 % and 10 % false loop closures of each Vertigo policy,
5 seeds (see `linslam.outliers.detect`'s module docstring for the figures and the reasons).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from linslam.errors import InputError

UnsupportedPolicy = Literal["keep", "drop", "verify"]


@dataclass(frozen=True)
class OutlierKnobs:
    """Outlier removal before the solve (paper section 6), its prior and its decision rule."""

    outlier_removal: bool = False
    """Remove edges whose measurement disagrees with the same relative pose composed along
    other paths (paper section 6) before the back-end runs; the removed edges are listed in
    `diagnostics["rejected_edges"]` and the time is the phase `outlier_removal`."""
    outlier_unsupported: UnsupportedPolicy = "verify"
    """What happens to a non-odometry edge with fewer than `outlier_min_support` alternative
    transforms: "keep" it (it cannot be verified), "drop" it, or "verify" it (beyond the
    paper, `linslam.outliers.verify`): a chi-square test of its residual against the estimate
    of the graph of verified edges, with the relative pose's marginal covariance. Odometry
    edges (consecutive poses, |i - j| = 1) are never dropped for lack of support. "verify" is
    the default: a false loop closure between unrelated places has no short path beside it,
    and neither have some genuine ones, so "keep" leaves recall of random outliers at 0.02
    and "drop" precision at 0.45 (figures in `linslam.outliers.detect`)."""
    outlier_verify_alpha: float = 1e-4
    """With `outlier_unsupported="verify"`: the test's false-rejection probability for a
    genuine closure whose information is right; it is rejected above the (1 - alpha) quantile
    of chi2(3) (1e-4: 21.1)."""
    outlier_iqr_k: float = 1.5
    """k of the IQR fence [Q1 - k IQR, Q3 + k IQR] per component (Tukey's 1.5)."""
    outlier_max_paths: int = 4
    """At most this many alternatives of each length (parallel edge, 2 and 3 edges) per edge,
    those with the lowest summed prior outlier probability."""
    outlier_max_length: int = 5
    """Longest path composed, in edges: 3 is the paper's (parallel edges, 2- and 3-edge
    paths); 4 and 5 are beyond the paper. On the generator's Manhattan graphs 45 % of the
    genuine loop closures lie on no cycle of at most 3 edges, 18 % on none of at most 4 and
    4 % on none of at most 5, so longer paths verify more of them (random outliers, drop,
    iterate: precision 0.08 at 3, 0.27 at 4, 0.45 at 5, recall 1.00). With "verify" the
    unsupported ones are tested instead, so precision on random outliers is 1.00 at every
    length; 5 is the default because each tested closure costs three solves with the
    Gauss-Newton factor: on city10000 the whole step takes 0.80 s at 5, 1.07 s at 4 and
    5.1 s at 3."""
    outlier_min_support: int = 1
    """Fewest alternative transforms for the IQR test to decide an edge; with fewer the edge
    follows `outlier_unsupported`. 1: a single path already separates a gross outlier from
    noise once the fence is floored at the propagated noise (`outlier_iqr_floor`); 2 drops
    more genuine closures unverified (measured: lower precision at lengths 4 and 5)."""
    outlier_sigma_thres1: float | None = None
    """sigma_thres1 of the paper's prior: an edge with sigma^2 < sigma_thres1^2 has outlier
    probability `outlier_prior_low` (sigma^2 is the mean of the diagonal of the edge's
    covariance, as the linear back-end's "paper" variance). None: 1.5 times the graph's median
    sigma (scale-free; beyond the paper, which leaves the value open)."""
    outlier_sigma_thres2: float | None = None
    """sigma_thres2: sigma^2 below it (and not below sigma_thres1^2) gives `outlier_prior_mid`,
    above it `outlier_prior_high`. None: 3 times the graph's median sigma."""
    outlier_prior_low: float = 0.1
    """Prior outlier probability below sigma_thres1 (paper: 0.1)."""
    outlier_prior_mid: float = 0.2
    """Prior outlier probability between the thresholds (paper: 0.2)."""
    outlier_prior_high: float = 0.3
    """Prior outlier probability above sigma_thres2 (paper: 0.3)."""
    outlier_iqr_floor: float = 3.0
    """Smallest IQR the fence uses, in standard deviations of (direct - alternative) per
    component: sqrt of the direct edge's variance plus the median over its alternatives of
    their first-order propagated variance (beyond the paper). With k = 1.5 a lone
    alternative gives a fence of +-4.5 such sigma, so noise alone (or rounding on a
    noise-free graph) does not flag edges, while the longer paths' larger spread is allowed."""
    outlier_max_degree: int = 16
    """Paths leave each node only along its `outlier_max_degree` half-edges of lowest prior
    probability (odometry first among equals), which bounds the enumeration at hubs: at most
    D^2 partial 3-paths per edge (D this value)."""
    outlier_iterate: bool = True
    """Repeat the test with only the kept edges as support until the kept set stops changing
    (at most `MAX_PASSES` = 10 passes): a removed edge no longer supports others. Default on:
    in the measurement a genuine edge whose few paths ran through a false closure was flagged
    in the first pass and cleared in the second (random, drop, length 5: precision 0.43 ->
    0.45, recall 0.94 -> 1.00); the later passes re-enumerate only the edges whose selected
    paths lost an edge, and the loop stops when there are none (the next pass would decide
    the same), so there are usually 1 or 2."""

    def __post_init__(self) -> None:
        validate_outlier_knobs(self)


def validate_outlier_knobs(k: OutlierKnobs) -> None:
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
