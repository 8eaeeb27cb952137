"""The shipped experiment configs parse and name registered methods."""

from __future__ import annotations

from pathlib import Path

import pytest

from experiments.spec import load_spec
from linslam.methods import available_methods

CONFIGS = sorted((Path(__file__).resolve().parents[2] / "experiments" / "configs").glob("*.toml"))


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_config_parses(path):
    spec = load_spec(path)
    methods = available_methods()
    for m in spec.methods:
        assert m.name in methods, m.name
