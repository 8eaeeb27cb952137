"""Statistics behind the claims' verdicts: medians with seeded percentile-bootstrap intervals,
log-log slopes with t-intervals, an interval read against a threshold, and leave-one-seed-out.

Pure functions over numpy arrays. The bootstrap draws from a fixed seed so a report built twice
from the same results states the same intervals.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

Verdict = Literal["supported", "not supported", "inconclusive", "no data"]

CONFIDENCE = 0.95
"""Coverage of every interval the claims state."""
BOOTSTRAP_RESAMPLES = 10_000
"""Resamples of each percentile bootstrap."""
BOOTSTRAP_SEED = 20_220_522
"""Seed of the bootstrap's generator (fixed: the report is reproducible)."""
MIN_PAIRS = 2
"""Fewer values than this give an interval no verdict can rest on."""
MIN_SLOPE_TRIALS = 3
"""Fewer trials than this give a slope without a t-interval (no degree of freedom left)."""
_MAX_DRAWN = 4_000_000
"""Resampled values held at once (the bootstrap runs in chunks of resamples)."""


@dataclass(frozen=True)
class Interval:
    """A statistic of `n` values and its two-sided interval (NaN where undefined)."""

    n: int
    statistic: float
    low: float
    high: float


def median_interval(values: npt.ArrayLike, confidence: float = CONFIDENCE,
                    resamples: int = BOOTSTRAP_RESAMPLES,
                    seed: int = BOOTSTRAP_SEED) -> Interval:
    """The median of the finite `values` and its percentile-bootstrap interval."""
    x = np.asarray(values, dtype=float).ravel()
    x = x[np.isfinite(x)]
    n = len(x)
    if n == 0:
        return Interval(0, float("nan"), float("nan"), float("nan"))
    rng = np.random.default_rng(seed)
    chunk = max(1, _MAX_DRAWN // n)
    medians = np.empty(resamples)
    for start in range(0, resamples, chunk):
        stop = min(resamples, start + chunk)
        medians[start:stop] = np.median(x[rng.integers(0, n, size=(stop - start, n))], axis=1)
    tail = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(medians, [tail, 100.0 - tail])
    return Interval(n, float(np.median(x)), float(low), float(high))


def slope_interval(x: npt.ArrayLike, y: npt.ArrayLike,
                   confidence: float = CONFIDENCE) -> Interval:
    """Least-squares slope of log(y) on log(x) over the positive finite points, with its
    t-interval (NaN bounds with fewer than three points or a single x)."""
    from scipy import stats

    xs, ys = np.asarray(x, dtype=float).ravel(), np.asarray(y, dtype=float).ravel()
    keep = np.isfinite(xs) & np.isfinite(ys) & (xs > 0) & (ys > 0)
    lx, ly = np.log(xs[keep]), np.log(ys[keep])
    n = len(lx)
    if n < 2 or np.ptp(lx) == 0:
        return Interval(n, float("nan"), float("nan"), float("nan"))
    fit = stats.linregress(lx, ly)
    slope = float(fit.slope)
    if n < MIN_SLOPE_TRIALS:
        return Interval(n, slope, float("nan"), float("nan"))
    half = float(stats.t.ppf(0.5 + confidence / 2.0, n - 2)) * float(fit.stderr)
    return Interval(n, slope, slope - half, slope + half)


def below_threshold(interval: Interval, threshold: float) -> Verdict:
    """A claim that the statistic is below `threshold`: supported when the whole interval is
    below it, not supported when the whole interval is above it, else inconclusive."""
    if interval.n == 0:
        return "no data"
    if interval.n < MIN_PAIRS or not np.isfinite([interval.low, interval.high]).all():
        return "inconclusive"
    if interval.high < threshold:
        return "supported"
    return "not supported" if interval.low > threshold else "inconclusive"


def above_threshold(interval: Interval, threshold: float) -> Verdict:
    """A claim that the statistic is above `threshold` (the mirror of `below_threshold`)."""
    flipped = Interval(interval.n, -interval.statistic, -interval.high, -interval.low)
    return below_threshold(flipped, -threshold)


def survives_leave_one_out(groups: Sequence[Hashable], verdict: Verdict,
                           verdict_without: Callable[[Hashable], Verdict]) -> bool | None:
    """Whether `verdict` stays the same when any one group (seed) is left out:
    `verdict_without(g)` re-judges without group `g`. None when there is nothing to leave out
    (verdict "no data"); leaving out the only group leaves no data, so it does not survive."""
    distinct = list(dict.fromkeys(groups))
    if verdict == "no data" or not distinct:
        return None
    return all(verdict_without(g) == verdict for g in distinct)
