"""The decision: IQR fences over each edge's alternative transforms, and removal before a solve.

For every edge e = (i, j) the alternatives T_ij^k (`linslam.outliers.paths`) are written as
(x, y, theta) with theta wrapped relative to the direct measurement's. Per component the fence
is [Q1 - k IQR, Q3 + k IQR] over the alternatives (k = `outlier_iqr_k`), with the IQR raised to
at least `outlier_iqr_floor` standard deviations of e's own component. The direct measurement
is an outlier when it falls outside the fence in any component.

Two readings of the paper's text are fixed here. The fence is taken over the alternatives
only, not over a set that includes the tested measurement: with two alternatives and the
direct value d, the quartiles of {a1, a2, d} put the upper fence near 1.25 d, so a gross
outlier would widen its own fence and never be flagged. And the IQR floor (beyond the paper):
with one or two nearly equal alternatives the IQR collapses to zero, and on a noise-free
graph rounding alone would flag edges.

An edge with fewer than `outlier_min_support` alternatives cannot be verified here; it follows
`outlier_unsupported`: "keep", "drop", or "verify" (the default, beyond the paper): dropped
from the support while the fences decide, then tested by a chi-square test against the
estimate of the verified graph (`linslam.outliers.verify`). Odometry (|i - j| = 1) is never
dropped for lack of support. The removal never disconnects the graph: removed edges that join
two components of the kept graph are put back (`n_restored`, before the chi-square test, which
needs a connected verified graph). With `outlier_iterate` the fence test is repeated with only
the kept edges as support until the kept set stops changing, or no selected path used an edge
it lost (the next pass would decide the same), at most `MAX_PASSES` times.

Under "drop" and "keep" precision is bounded by support, not by the fences: a random false
closure lies on no short cycle, and neither do the genuine closures without a cycle of at most
`outlier_max_length` edges, so "drop" removes both and "keep" neither; "verify" tells them
apart. Group outliers (a + k, b + k) with one shared false transform support each other through
the 3-edge paths a+k -> a+k+1 -> b+k+1 -> b+k, so path composition accepts them: a limit of the
method, not of its knobs. The measurements behind the defaults are in
experiments/evidence/linear_best_evidence.md.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from linslam import se2
from linslam.estimate import Estimate
from linslam.graph import EdgeKind, PoseGraph
from linslam.outliers.options import OutlierOptions
from linslam.outliers.paths import (
    Alternatives,
    alternatives,
    concatenate,
    covariances,
    group_rank,
    measurement_covariance,
    odometry_mask,
    subset,
    sym6,
)
from linslam.outliers.verify import VerifiedEstimator, verify_unsupported
from linslam.types import BoolArray, FloatArray, IntArray

#: most passes of the iterated test (`outlier_iterate`)
MAX_PASSES = 10


def prior_probabilities(graph: PoseGraph, knobs: OutlierOptions) -> FloatArray:
    """p_ij by the paper's three-level rule on sigma^2 = mean of the covariance diagonal."""
    if graph.n_edges == 0:
        return np.zeros(0)
    cov = covariances(graph.information)
    s2 = np.trace(cov, axis1=1, axis2=2) / 3.0
    median = float(np.median(s2))
    t1 = knobs.outlier_sigma_thres1
    t2 = knobs.outlier_sigma_thres2
    t1_sq = 1.5**2 * median if t1 is None else t1 * t1
    t2_sq = 3.0**2 * median if t2 is None else t2 * t2
    t2_sq = max(t2_sq, t1_sq)
    return np.where(
        s2 < t1_sq,
        knobs.outlier_prior_low,
        np.where(s2 < t2_sq, knobs.outlier_prior_mid, knobs.outlier_prior_high),
    )


@dataclass(frozen=True)
class Fences:
    """Per-edge IQR fences (NaN where the edge has no alternative)."""

    support: IntArray
    """(m,) number of alternatives of each edge."""
    support_by_length: IntArray
    """(m, 5) alternatives of length 1 (parallel), 2, 3, 4 and 5 edges."""
    lower: FloatArray
    """(m, 3) Q1 - k IQR of x, y and theta (theta relative to the direct measurement)."""
    upper: FloatArray
    """(m, 3) Q3 + k IQR."""
    excess: FloatArray
    """(m, 3) how far the direct measurement lies outside the fence, in units of the
    (floored) IQR of that component; <= 0 inside."""


def _quartiles(sorted_vals: FloatArray, count: IntArray, q: float) -> FloatArray:
    """Linear-interpolation quantile q of each row's first `count` values (rows sorted)."""
    pos = q * np.maximum(count - 1, 0)
    lo = np.floor(pos).astype(np.int64)
    hi = np.minimum(lo + 1, np.maximum(count - 1, 0))
    frac = (pos - lo)[:, None]
    a = np.take_along_axis(sorted_vals, lo[:, None, None].repeat(3, axis=2), axis=1)[:, 0]
    b = np.take_along_axis(sorted_vals, hi[:, None, None].repeat(3, axis=2), axis=1)[:, 0]
    return a + frac * (b - a)


def iqr_fences(graph: PoseGraph, alt: Alternatives, k: float, floor: float) -> Fences:
    """The fences of every edge from its alternatives, and the direct measurement's excess."""
    m = graph.n_edges
    count = np.bincount(alt.edge, minlength=m)
    by_len = np.stack(
        [np.bincount(alt.edge[alt.length == L], minlength=m) for L in range(1, 6)], axis=1
    )
    kmax = max(int(count.max(initial=0)), 1)
    order = np.argsort(alt.edge, kind="stable")
    e = alt.edge[order]
    slot = group_rank(e)
    vals = np.full((m, kmax, 3), np.nan)
    T = alt.transform[order]
    direct = graph.measurement
    vals[e, slot, 0] = T[:, 0]
    vals[e, slot, 1] = T[:, 1]
    vals[e, slot, 2] = se2.wrap_angle(T[:, 2] - direct[e, 2])
    vals.sort(axis=1)  # NaN padding sorts last
    q1 = _quartiles(vals, count, 0.25)
    q3 = _quartiles(vals, count, 0.75)
    # the floor: the predicted standard deviation of (direct - alternative), median over the
    # edge's alternatives, from the direct edge's covariance and each path's propagated one
    direct_var = measurement_covariance(direct, sym6(covariances(graph.information)))[:3].T
    alt_var = np.full((m, kmax, 3), np.nan)
    alt_var[e, slot] = alt.cov[:3, order].T
    alt_var.sort(axis=1)
    sigma = np.sqrt(direct_var + np.nan_to_num(_quartiles(alt_var, count, 0.5)))
    iqr = np.maximum(q3 - q1, floor * sigma)
    lower, upper = q1 - k * iqr, q3 + k * iqr
    d = np.column_stack([direct[:, 0], direct[:, 1], np.zeros(m)])
    with np.errstate(invalid="ignore", divide="ignore"):
        excess = np.maximum(lower - d, d - upper) / iqr
    none = count == 0
    for arr in (lower, upper, excess):
        arr[none] = np.nan
    return Fences(count, by_len, lower, upper, excess)


@dataclass(frozen=True)
class OutlierResult:
    """What the removal decided, per edge, and how it scores against labels."""

    kept: BoolArray
    """(m,) True for the edges to solve on."""
    rejected: IntArray
    """Sorted indices of the removed edges."""
    fences: Fences
    """Support counts, fences and the direct measurements' excess from the last pass."""
    flagged: BoolArray
    """(m,) outside the fence in some component (supported edges only)."""
    unsupported: BoolArray
    """(m,) fewer than `outlier_min_support` alternatives."""
    chi2: FloatArray
    """(m,) with `outlier_unsupported="verify"`, the chi-square statistic of each tested
    unsupported loop closure against the verified graph (`linslam.outliers.verify`); NaN for
    the edges not tested."""
    prior: FloatArray
    """(m,) prior outlier probability p_ij."""
    passes: int
    """Passes of the test (1 unless `outlier_iterate`)."""
    n_restored: int
    """Removed edges put back because the kept graph would be disconnected."""
    seconds: float
    """Wall time of the whole removal step."""
    precision: float | None
    """Removed true outliers / removed edges (None without labels or with nothing removed)."""
    recall: float | None
    """Removed true outliers / true outliers (None without labels or outliers)."""

    def diagnostics(self) -> dict[str, Any]:
        """The Estimate diagnostics of the removal step."""
        return {
            "rejected_edges": self.rejected.tolist(),
            "n_rejected": int(len(self.rejected)),
            "precision": self.precision,
            "recall": self.recall,
            "outlier_removal_rejected": self.rejected.tolist(),
            "outlier_n_flagged": int(self.flagged.sum()),
            "outlier_n_unsupported": int(self.unsupported.sum()),
            "outlier_n_chi2_tested": int(np.isfinite(self.chi2).sum()),
            "outlier_chi2": self.chi2,
            "outlier_n_verified": int((~self.unsupported).sum()),
            "outlier_passes": self.passes,
            "outlier_n_restored": self.n_restored,
            "outlier_support": self.fences.support,
            "outlier_excess": self.fences.excess,
        }


def detection_scores(graph: PoseGraph, rejected: IntArray) -> tuple[float | None, float | None]:
    """(precision, recall) of `rejected` against the graph's OUTLIER labels (None if undefined)."""
    if graph.kind is None:
        return None, None
    truth = graph.kind == EdgeKind.OUTLIER
    hits = int(truth[rejected].sum())
    precision = hits / len(rejected) if len(rejected) else None
    recall = hits / int(truth.sum()) if truth.any() else None
    return precision, recall


def detection_diagnostics(graph: PoseGraph, rejected: IntArray) -> dict[str, Any]:
    """`rejected_edges`, `n_rejected`, `precision`, `recall`: what every robust method reports."""
    rejected = np.unique(np.asarray(rejected, dtype=np.int64))
    precision, recall = detection_scores(graph, rejected)
    return {
        "rejected_edges": rejected.tolist(),
        "n_rejected": int(len(rejected)),
        "precision": precision,
        "recall": recall,
    }


def _restore_bridges(graph: PoseGraph, kept: BoolArray) -> tuple[BoolArray, int]:
    """Put back removed edges joining components of the kept graph until it is connected."""
    kept = kept.copy()
    restored = 0
    n = graph.n_poses
    whole, _ = graph.components()
    while True:
        adj = coo_matrix((np.ones(int(kept.sum())), (graph.i[kept], graph.j[kept])), shape=(n, n))
        count, labels = connected_components(adj, directed=False)
        if count <= whole:
            return kept, restored
        bridge = ~kept & (labels[graph.i] != labels[graph.j])
        if not bridge.any():
            return kept, restored
        kept |= bridge
        restored += int(bridge.sum())


def _affected(
    graph: PoseGraph, support: BoolArray, previous: BoolArray, alt: Alternatives,
    knobs: OutlierOptions,
) -> IntArray | None:
    """The edges whose alternatives can change when the support shrinks from `previous` to
    `support`: those whose selected paths used a lost edge (losing candidates an edge did not
    select cannot change its selection). None when every edge must be enumerated again: the
    support gained edges, or a lost edge lets another half-edge into a capped row (a node of
    degree above `outlier_max_degree`)."""
    if np.any(support & ~previous):
        return None
    lost = previous & ~support
    degree = np.bincount(
        np.r_[graph.i[previous], graph.j[previous]], minlength=graph.n_poses
    )
    ends = np.r_[graph.i[lost], graph.j[lost]]
    if np.any(degree[ends] > knobs.outlier_max_degree):
        return None
    used = alt.path >= 0
    hit = (used & lost[np.where(used, alt.path, 0)]).any(axis=1)
    return np.unique(alt.edge[hit])


def _alternatives(
    graph: PoseGraph,
    support: BoolArray,
    alt: Alternatives | None,
    affected: IntArray | None,
    prior: FloatArray,
    knobs: OutlierOptions,
) -> Alternatives:
    """The alternatives on `support`: all enumerated (`alt` or `affected` None), or `alt` with
    the `affected` edges' enumerated again (`_affected`)."""
    args = (prior, knobs.outlier_max_paths, knobs.outlier_max_degree, knobs.outlier_max_length)
    if alt is None or affected is None:
        return alternatives(graph, support, *args)
    fresh = alternatives(graph, support, *args, query=affected)
    return concatenate([subset(alt, ~np.isin(alt.edge, affected)), fresh])


def remove_outliers(
    graph: PoseGraph,
    knobs: OutlierOptions | None = None,
    estimate: VerifiedEstimator | None = None,
) -> OutlierResult:
    """Run the removal on `graph` (module docstring); `knobs` defaults to `OutlierOptions()`.

    `estimate` solves the verified graph for the chi-square test of unsupported closures
    (`outlier_unsupported="verify"`); it is needed only when there are such closures to test,
    and a `ValueError` says so when it is missing then."""
    knobs = knobs or OutlierOptions()
    t0 = time.perf_counter()
    m = graph.n_edges
    prior = prior_probabilities(graph, knobs)
    odometry = odometry_mask(graph)
    support = np.ones(m, dtype=bool)
    passes = 0
    alt: Alternatives | None = None
    affected: IntArray | None = None
    while True:
        passes += 1
        alt = _alternatives(graph, support, alt, affected, prior, knobs)
        fences = iqr_fences(graph, alt, knobs.outlier_iqr_k, knobs.outlier_iqr_floor)
        unsupported = fences.support < knobs.outlier_min_support
        with np.errstate(invalid="ignore"):
            flagged = ~unsupported & np.any(fences.excess > 0, axis=1)
        rejected = flagged.copy()
        if knobs.outlier_unsupported != "keep":  # "verify" tests them after the passes
            rejected |= unsupported & ~odometry
        kept = ~rejected
        if not knobs.outlier_iterate or passes >= MAX_PASSES or np.array_equal(kept, support):
            break
        affected = _affected(graph, kept, support, alt, knobs)
        if affected is not None and len(affected) == 0:
            break  # no selected path used a lost edge: the next pass would decide the same
        support = kept
    kept, restored = _restore_bridges(graph, kept)
    chi2 = np.full(m, np.nan)
    if knobs.outlier_unsupported == "verify":
        tested = np.flatnonzero(unsupported & ~odometry & ~kept)
        if len(tested):
            if estimate is None:
                raise ValueError(
                    'outlier_unsupported="verify" needs an estimator of the verified graph '
                    "(remove_outliers(..., estimate=...); the registry passes linear-best's)"
                )
            check = verify_unsupported(
                graph, kept, tested, knobs.outlier_verify_alpha, estimate
            )
            chi2[tested] = check.chi2
            kept[tested[check.accepted]] = True
    removed = np.flatnonzero(~kept)
    precision, recall = detection_scores(graph, removed)
    return OutlierResult(
        kept, removed, fences, flagged, unsupported, chi2, prior, passes, restored,
        time.perf_counter() - t0, precision, recall,
    )


def solve_with_removal(
    graph: PoseGraph,
    knobs: OutlierOptions,
    solve: Callable[[PoseGraph], Estimate],
    estimate: VerifiedEstimator | None = None,
) -> Estimate:
    """`solve(graph)`, or with `knobs.outlier_removal` `solve` on the kept edges (`estimate`:
    as for `remove_outliers`).

    The removal time is the phase `outlier_removal` and is added to `solve_s`. Per-edge
    diagnostics of the back-end (`weights`, `rejected_edges`, `outliers`) are mapped back to
    the full graph's edge indices; `rejected_edges` is then the union of what the removal and
    the back-end rejected, with `precision` and `recall` against the labels.
    """
    if not knobs.outlier_removal:
        return solve(graph)
    result = remove_outliers(graph, knobs, estimate)
    est = solve(graph.with_edges(result.kept))
    kept_idx = np.flatnonzero(result.kept)
    diag = dict(est.diagnostics)
    inner = np.asarray(diag.get("rejected_edges", []), dtype=np.int64)
    for key in ("outliers",):
        if key in diag:
            diag[key] = kept_idx[np.asarray(diag[key], dtype=np.int64)]
    if "weights" in diag and len(diag["weights"]) == len(kept_idx):
        weights = np.zeros(graph.n_edges)
        weights[kept_idx] = diag["weights"]
        diag["weights"] = weights
    diag.update(result.diagnostics())
    diag.update(detection_diagnostics(graph, np.concatenate([result.rejected, kept_idx[inner]])))
    phases = {**est.phases, "outlier_removal": result.seconds}
    return replace(est, solve_s=est.solve_s + result.seconds, phases=phases, diagnostics=diag)
