"""Outlier removal before any back-end's solve (paper section 6, after Wu's reference [3]).

Each edge's measured relative pose is compared with the same relative pose composed along other
paths: parallel edges and paths of two and three edges (`paths`), preferring edges with a low
prior outlier probability from their variance (the paper's three-level rule). Per component,
an IQR fence over those alternatives decides (`detect`). `remove_outliers(graph, knobs)` gives
the kept-edge mask, per-edge support counts and fence distances, and precision and recall where
the graph has labels; `solve_with_removal` runs it in front of a back-end (`linear-*` and
`gtsam-lm` and its robust variants do so with `--set outlier_removal=true`).

Where it cannot work: it verifies an edge only by its neighbourhood, so a group of mutually
consistent false closures (Vertigo's `group` policies, a stretch mistaken for another) supports
itself and is kept, and a false closure with no short path beside it can only be dropped
unverified (`outlier_unsupported="drop"`), together with genuine unsupported closures.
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
from linslam.outliers.knobs import OutlierKnobs, UnsupportedPolicy, validate_outlier_knobs
from linslam.outliers.paths import Alternatives, alternatives, odometry_mask

__all__ = [
    "MAX_PASSES",
    "Alternatives",
    "Fences",
    "OutlierKnobs",
    "OutlierResult",
    "UnsupportedPolicy",
    "alternatives",
    "detection_diagnostics",
    "detection_scores",
    "iqr_fences",
    "odometry_mask",
    "prior_probabilities",
    "remove_outliers",
    "solve_with_removal",
    "validate_outlier_knobs",
]
