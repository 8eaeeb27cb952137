"""Graph statistics, checked on the real data sets' known counts."""

from __future__ import annotations

import numpy as np
import pytest

from datasets import registry
from datasets.stats import graph_statistics


def test_real_data_statistics(shared_data):
    intel = graph_statistics(registry.load("intel", shared_data))
    assert (intel["poses"], intel["edges"], intel["loops"]) == (1728, 2512, 785)
    assert intel["step_mean"] == pytest.approx(0.2978, abs=1e-4)
    manhattan = graph_statistics(registry.load("manhattan", shared_data))
    assert (manhattan["odometry"], manhattan["loops"]) == (3499, 1954)
    assert manhattan["loops_per_pose"] == pytest.approx(1954 / 3500)
    assert manhattan["step_mean"] == pytest.approx(1.0, abs=1e-3)
    assert manhattan["loop_span_q05"] >= 4
    assert all(np.isfinite(v) for v in manhattan.values())
