"""The shipped experiment configs parse, full and quick, against the registry and generator."""

from __future__ import annotations

from pathlib import Path

import pytest

from experiments.spec import load_spec
from linslam.methods import available_methods

CONFIGS = sorted((Path(__file__).resolve().parents[2] / "experiments" / "configs").glob("*.toml"))


@pytest.mark.parametrize("quick", [False, True], ids=["full", "quick"])
@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_config_parses(path, quick):
    spec = load_spec(path, quick=quick)
    methods = available_methods()
    assert spec.trials() and spec.variant == ("quick" if quick else "full")
    for m in spec.methods:
        assert m.name in methods, m.name
