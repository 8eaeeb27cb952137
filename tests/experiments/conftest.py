"""A tiny experiment config (50-pose graphs) shared by the runner tests."""

from __future__ import annotations

from pathlib import Path

import pytest

TINY = """
name = "tiny"
seeds = [0, 1]
[quick]
seeds = [0]
[[graphs]]
label = "m"
kind = "manhattan"
n = 50
sweep = { noise_t = [0.02, 0.05] }
[[graphs]]
label = "io"
kind = "intel"
n = 50
outlier_count = 2
[[methods]]
name = "gtsam-lm"
[[methods]]
name = "linear-best"
[[methods]]
name = "ekf"
label = "ekf-tiny"
set = { memory_limit_gb = 1e-12 }
"""
"""3 graphs x 2 seeds x 3 methods = 18 trials; ekf-tiny always fails (its memory guard)."""

METRICS = ["ate_rmse", "rot_rmse", "rpe_1", "rpe_10", "scale_error", "f", "f_truth",
           "f_ratio_truth", "iterations", "status", "error", "poses", "edges"]
"""Columns that must agree between runs of the same trials (timings never do)."""


@pytest.fixture
def tiny(tmp_path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def same_metrics(a, b) -> None:
    """Two results tables hold the same trials with the same metrics (row order by trial id)."""
    import pandas as pd

    a = a.set_index("trial_id").sort_index()
    b = b.set_index("trial_id").sort_index()
    assert list(a.index) == list(b.index)
    pd.testing.assert_frame_equal(a[METRICS], b[METRICS])
