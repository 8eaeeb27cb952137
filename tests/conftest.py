"""Shared fixtures: the real data directory and small graphs."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

_DEFAULT = Path(__file__).resolve().parents[1].parent / "shared" / "datasets"


def data_dir() -> Path:
    """LINSLAM_DATA, else ../shared/datasets next to the checkout."""
    return Path(os.environ.get("LINSLAM_DATA", str(_DEFAULT)))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The directory with intel.g2o, manhattan.g2o, city10000.g2o, intel_toro.graph."""
    d = data_dir()
    if not (d / "intel.g2o").exists():
        pytest.skip(f"real data sets not found in {d} (set LINSLAM_DATA)")
    return d
