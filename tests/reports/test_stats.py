"""The statistics behind the verdicts: the bootstrap interval against a known distribution,
exact small cases, slopes, the threshold reading and leave-one-out."""

from __future__ import annotations

import math

import numpy as np
import pytest

from reports import stats


def test_bootstrap_interval_covers_the_true_median_of_a_lognormal_about_95_percent():
    # log-normal ratios with median exp(0) = 1; 400 samples of 30 pairs each
    rng = np.random.default_rng(7)
    simulations, n = 400, 30
    covered = 0
    for _ in range(simulations):
        iv = stats.median_interval(rng.lognormal(0.0, 0.5, n), resamples=2000)
        covered += iv.low <= 1.0 <= iv.high
    # 95 % coverage, within four binomial standard deviations (sd = 0.011 at 400 samples)
    tolerance = 4 * math.sqrt(0.95 * 0.05 / simulations)
    assert abs(covered / simulations - 0.95) <= tolerance


def test_bootstrap_interval_of_a_large_sample_brackets_the_true_median_tightly():
    x = np.random.default_rng(1).lognormal(math.log(0.8), 0.4, 5000)
    iv = stats.median_interval(x)
    assert iv.n == 5000 and iv.low < 0.8 < iv.high and iv.high - iv.low < 0.05
    assert iv.low <= iv.statistic <= iv.high


def test_bootstrap_exact_small_cases_and_reproducibility():
    assert stats.median_interval([0.5, 0.5, 0.5]) == stats.Interval(3, 0.5, 0.5, 0.5)
    assert stats.median_interval([2.0, float("nan")]) == stats.Interval(1, 2.0, 2.0, 2.0)
    empty = stats.median_interval([])
    assert empty.n == 0 and math.isnan(empty.statistic) and math.isnan(empty.low)
    # two values: resampled medians are min, mean or max, so the 95 % interval is [min, max]
    assert stats.median_interval([1.0, 3.0]) == stats.Interval(2, 2.0, 1.0, 3.0)
    x = np.random.default_rng(3).normal(size=17)
    assert stats.median_interval(x) == stats.median_interval(x)  # the seed is fixed


def test_bootstrap_in_chunks_matches_a_single_draw(monkeypatch):
    x = np.random.default_rng(5).normal(size=50)
    whole = stats.median_interval(x, resamples=300)
    monkeypatch.setattr(stats, "_MAX_DRAWN", 50 * 7)  # 7 resamples per chunk
    assert stats.median_interval(x, resamples=300) == whole


def test_slope_interval():
    n = np.array([100, 200, 400, 800, 100, 200, 400, 800])
    exact = stats.slope_interval(n, 1e-6 * n**2.0)
    assert exact.n == 8 and exact.statistic == pytest.approx(2.0)
    assert exact.low == pytest.approx(2.0) and exact.high == pytest.approx(2.0)
    noisy = stats.slope_interval(n, n**1.0 * np.exp(np.random.default_rng(0).normal(0, .2, 8)))
    assert noisy.low < noisy.statistic < noisy.high
    two = stats.slope_interval([100, 200], [1.0, 4.0])
    assert two.statistic == pytest.approx(2.0) and math.isnan(two.low)
    assert stats.slope_interval([100, 100, 100], [1.0, 2.0, 3.0]).n == 3  # one size: no slope


def test_threshold_reading():
    iv = stats.Interval
    assert stats.below_threshold(iv(5, 0.5, 0.4, 0.8), 0.9) == "supported"
    assert stats.below_threshold(iv(5, 1.2, 1.0, 1.4), 0.9) == "not supported"
    assert stats.below_threshold(iv(5, 0.8, 0.5, 1.1), 0.9) == "inconclusive"
    assert stats.below_threshold(iv(1, 0.1, 0.1, 0.1), 0.9) == "inconclusive"
    assert stats.below_threshold(iv(0, *[float("nan")] * 3), 0.9) == "no data"
    assert stats.above_threshold(iv(5, 2.0, 1.8, 2.2), 1.5) == "supported"
    assert stats.above_threshold(iv(5, 1.0, 0.8, 1.2), 1.5) == "not supported"
    assert stats.above_threshold(iv(5, 1.5, 1.2, 1.8), 1.5) == "inconclusive"


def test_survives_leave_one_out():
    assert stats.survives_leave_one_out([0, 1, 2], "supported", lambda s: "supported")
    assert not stats.survives_leave_one_out(
        [0, 1, 2], "supported", lambda s: "inconclusive" if s == 1 else "supported")
    assert stats.survives_leave_one_out([], "no data", lambda s: "no data") is None
