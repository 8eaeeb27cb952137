"""Bar-chart limits: every bar visible on a log axis, headroom for the legend."""

from __future__ import annotations

import math

import pytest

from reports.figures import bar_limits


def test_a_log_axis_starts_a_factor_three_below_the_shortest_bar():
    low, high = bar_limits([3.6e-3, 7e-3, math.nan, 1.6e-2], (3.5e-3, 1.7e-2), logy=True)
    assert low == pytest.approx(1.2e-3) and high == pytest.approx(6.8e-2)
    # matplotlib's own bottom is kept when it is already lower
    assert bar_limits([1.0, 2.0], (0.1, 2.2), logy=True)[0] == 0.1


def test_a_linear_axis_keeps_its_bottom_and_gets_headroom():
    assert bar_limits([1.0, 2.0], (0.0, 2.1), logy=False) == (0.0, pytest.approx(2.835))
