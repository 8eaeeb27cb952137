"""Shared fixtures: the real data directory and small graphs."""

from __future__ import annotations

import os
from collections.abc import Iterator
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


@pytest.fixture(scope="session", autouse=True)
def _tmp_optimum_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """Best-known optima (`linslam.optimum`) cached in a temporary folder, not the user's."""
    before = os.environ.get("LINSLAM_CACHE")
    os.environ["LINSLAM_CACHE"] = str(tmp_path_factory.mktemp("linslam-cache"))
    yield
    if before is None:
        os.environ.pop("LINSLAM_CACHE", None)
    else:
        os.environ["LINSLAM_CACHE"] = before
