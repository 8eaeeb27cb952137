"""Outlier removal before any back-end's solve (paper section 6, after Wu's reference [3]).

Each edge's measured relative pose is compared with the same relative pose composed along other
paths: parallel edges and paths of two and three edges (`paths`), preferring edges with a low
prior outlier probability from their variance (the paper's three-level rule). Per component,
an IQR fence over those alternatives decides (`detect`). `remove_outliers(graph, knobs)` gives
the kept-edge mask, per-edge support counts and fence distances, and precision and recall where
the graph has labels; `solve_with_removal` runs it in front of a back-end. The registry
(`linslam.methods`) applies it as one phase before the solve of every method that accepts it
(`linear-*`, `gtsam-lm` and its robust variants, `gtsam-gnc`; `--set outlier_removal=true`).

A loop closure with no short path beside it (a false closure between unrelated places, or a
genuine closure of a long loop) is tested instead against the estimate of the verified graph,
by a chi-square test with the relative pose's marginal covariance (`verify`, beyond the paper;
`outlier_unsupported="verify"`, the default). The estimator of that graph is an argument: this
package solves nothing itself and imports no back-end.

Where it cannot work: it verifies an edge by its neighbourhood, so a group of mutually
consistent false closures (Vertigo's `group` policies, a stretch mistaken for another) supports
itself, is kept, and bends the estimate the unsupported closures are then tested against.
"""

from linslam.outliers.detect import (
    MAX_PASSES,
    Fences,
    OutlierResult,
    detection_diagnostics,
    detection_scores,
    iqr_fences,
    prior_probabilities,
    remove_outliers,
    solve_with_removal,
)
from linslam.outliers.options import (
    OutlierKnobs,
    OutlierOptions,
    UnsupportedPolicy,
    validate_outlier_knobs,
)
from linslam.outliers.paths import Alternatives, alternatives, odometry_mask
from linslam.outliers.verify import (
    Verification,
    VerifiedEstimator,
    VerifiedSolution,
    relative_covariances,
    verify_unsupported,
)

__all__ = [
    "MAX_PASSES",
    "Alternatives",
    "Fences",
    "OutlierKnobs",
    "OutlierOptions",
    "OutlierResult",
    "UnsupportedPolicy",
    "Verification",
    "VerifiedEstimator",
    "VerifiedSolution",
    "alternatives",
    "detection_diagnostics",
    "detection_scores",
    "iqr_fences",
    "odometry_mask",
    "prior_probabilities",
    "relative_covariances",
    "remove_outliers",
    "solve_with_removal",
    "validate_outlier_knobs",
    "verify_unsupported",
]
