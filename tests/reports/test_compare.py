"""`reports.compare`: two results folders of one config, matched by trial id, ratios B/A."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from linslam.cli import main
from linslam.errors import InputError
from reports.compare import compare, compare_folders
from reports.data import load_results

CONFIG = """name = "{name}"
section = "noise"
seeds = [0, 1]
[[graphs]]
label = "m"
kind = "manhattan"
n = 30
[[methods]]
name = "linear-best"
{extra}"""


def run(tmp_path: Path, folder: str, name: str = "tiny", extra: str = "") -> Path:
    config = tmp_path / f"{folder}.toml"
    config.write_text(CONFIG.format(name=name, extra=extra), encoding="utf-8")
    out = tmp_path / folder
    assert main(["run", str(config), "-o", str(out), "--no-progress"]) == 0
    return out


@pytest.fixture(scope="module")
def folder_a(tmp_path_factory) -> Path:
    return run(tmp_path_factory.mktemp("cmp"), "A")


def scaled_copy(src: Path, dst: Path, factors: dict[str, float]) -> Path:
    """A copy of a results folder whose trials' metrics are multiplied by known factors."""
    shutil.copytree(src, dst)
    for trial in (dst / "trials").glob("*.json"):
        record = json.loads(trial.read_text(encoding="utf-8"))
        for key, factor in factors.items():
            if record["row"].get(key) is not None:
                record["row"][key] *= factor
        trial.write_text(json.dumps(record), encoding="utf-8")
    return dst


def test_ratios_are_the_known_factors_per_graph_and_method(folder_a, tmp_path):
    b = scaled_copy(folder_a, tmp_path / "B", {"ate_rmse": 2.0, "rpe_1": 0.5, "total_s": 3.0})
    cmp = compare(load_results(folder_a), load_results(b))
    assert list(cmp.ratios["method"]) == ["linear-best"]
    row = cmp.ratios.iloc[0]
    assert row["matched"] == 2 and row["ate_rmse.n"] == 2
    assert row["ate_rmse"] == pytest.approx(2.0) and row["rpe_1"] == pytest.approx(0.5)
    assert row["total_s"] == pytest.approx(3.0) and row["rpe_10"] == pytest.approx(1.0)
    # an untimed run has no time.first_s: no pair, no ratio
    assert row["time.first_s.n"] == 0 and pd.isna(row["time.first_s"])
    assert not cmp.only_a and not cmp.only_b and not cmp.status_changed


def test_the_same_folder_against_itself_gives_ratio_one(folder_a):
    cmp = compare(load_results(folder_a), load_results(folder_a))
    assert cmp.ratios["ate_rmse"].tolist() == [1.0]
    assert cmp.ratios["f_ratio.n"].tolist() == [0]  # generated graph without an optimum


def test_trials_of_one_folder_only_are_listed(folder_a, tmp_path):
    b = run(tmp_path, "B", extra='[[methods]]\nname = "gtsam-lm"\n')
    paths = compare_folders(folder_a, b, tmp_path / "out")
    assert [p.name for p in paths] == ["compare.md", "compare.csv", "compare.html"]
    cmp = compare(load_results(folder_a), load_results(b))
    assert len(cmp.only_b) == 2 and all("gtsam-lm" in t for t in cmp.only_b)
    assert list(cmp.ratios["method"]) == ["linear-best"]
    md = paths[0].read_text(encoding="utf-8")
    assert "**Trials only in B** (2):" in md and "| main | m | linear-best | 2 |" in md
    back = pd.read_csv(paths[1])
    assert back["ate_rmse"].tolist() == pytest.approx([1.0])  # the method is deterministic


def test_folders_of_different_configs_are_refused(folder_a, tmp_path):
    other = run(tmp_path, "other", name="other")
    with pytest.raises(InputError, match="different configs"):
        compare(load_results(folder_a), load_results(other))


def test_a_trial_failing_in_one_folder_only_is_listed(folder_a, tmp_path):
    b = scaled_copy(folder_a, tmp_path / "B", {})
    trial = sorted((b / "trials").glob("*.json"))[0]
    record = json.loads(trial.read_text(encoding="utf-8"))
    record["row"].update(status="failed", ate_rmse=None, error="boom")
    trial.write_text(json.dumps(record), encoding="utf-8")
    cmp = compare(load_results(folder_a), load_results(b))
    assert len(cmp.status_changed) == 1 and "-> failed" in cmp.status_changed[0]
    assert cmp.ratios["matched"].tolist() == [2] and cmp.ratios["ate_rmse.n"].tolist() == [1]
