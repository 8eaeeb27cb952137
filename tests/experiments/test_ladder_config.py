"""The ladder config: every rung resolves through the registry, each rung adds to the one
before it, and the last rung of each ladder is linear-best's config."""

from __future__ import annotations

from pathlib import Path

import pytest

from experiments.spec import load_spec
from linslam.config import to_dict
from linslam.methods import get_method

LADDER = Path(__file__).resolve().parents[2] / "experiments" / "configs" / "ladder.toml"


def resolved(method):
    return get_method(method.name).config(method.overrides)


def parts(quick=False):
    return {p.name: p for p in load_spec(LADDER, quick=quick).parts}


def test_the_config_is_a_ladder_section_with_its_three_parts():
    spec = load_spec(LADDER)
    assert spec.section == "ladder"
    assert list(parts()) == ["core", "outliers", "gps"]
    assert list(parts(quick=True)) == ["core", "outliers", "gps"]


@pytest.mark.parametrize("part, last", [("core", {}), ("outliers", {"outlier_removal": "true"})])
def test_the_last_rung_is_linear_best(part, last):
    rung = parts()[part].methods[-1]
    assert resolved(rung) == get_method("linear-best").config(last)


def test_the_gps_ladder_ends_at_linear_best_with_absolute_rows():
    rung = parts()["gps"].methods[-1]
    assert resolved(rung) == get_method("linear-best").config({"gps_mode": "absolute"})


@pytest.mark.parametrize("part", ["core", "outliers", "gps"])
def test_the_first_rung_is_the_papers_method_and_every_rung_changes_something(part):
    methods = parts()[part].methods
    configs = [to_dict(resolved(m)) for m in methods]
    assert configs[0] == to_dict(get_method("linear-paper").config())
    for before, after, m in zip(configs, configs[1:], methods[1:], strict=False):
        assert before != after, m.label


def test_the_core_rungs_are_cumulative():
    methods = parts()["core"].methods
    for before, after in zip(methods, methods[1:], strict=False):
        kept = {k: v for k, v in before.settings.items() if k != "position_refinement"}
        assert kept.items() <= dict(after.settings).items(), after.label


def test_the_papers_removal_rung_is_the_reproduce_configs():
    repro = load_spec(LADDER.parent / "reproduce.toml")
    paper = next(m for m in repro.methods if m.label == "linear-paper-removal")
    rung = parts()["outliers"].methods[1]
    assert resolved(rung) == resolved(paper)
