"""The shipped experiment configs parse, full and quick, against the registry and generator."""

from __future__ import annotations

from pathlib import Path

import pytest

from datasets.registry import data_dir
from experiments.spec import load_spec, tomllib  # tomli before Python 3.11
from linslam.methods import available_methods


def has_quick(path: Path) -> bool:
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    return "quick" in data or any("quick" in p for p in data.get("parts", []))


CONFIGS = sorted((Path(__file__).resolve().parents[2] / "experiments" / "configs").glob("*.toml"))


@pytest.mark.parametrize("quick", [False, True], ids=["full", "quick"])
@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_config_parses(path, quick):
    if "resimulate:" in path.read_text() and not (data_dir() / "manhattan.g2o").exists():
        pytest.skip("needs the real data sets (resimulate kinds are checked at parse time)")
    if quick and not has_quick(path):
        pytest.skip(f"{path.name} has no [quick] table")
    spec = load_spec(path, quick=quick)
    methods = available_methods()
    assert spec.trials() and spec.variant == ("quick" if quick else "full")
    for m in spec.methods:
        assert m.name in methods, m.name
