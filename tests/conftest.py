"""Shared fixtures: the real data directory and small graphs."""

from __future__ import annotations

from pathlib import Path

import pytest

from datasets.registry import data_dir


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The directory with intel.g2o, manhattan.g2o, city10000.g2o, intel_toro.graph."""
    d = data_dir()
    if not (d / "intel.g2o").exists():
        pytest.skip(f"real data sets not found in {d} (set LINSLAM_DATA)")
    return d
