"""The ladder section: constructed rows give the table per part and graph in rung order, the
changes against the rung before and the sentence naming the largest gain and time cost; the
quick variant of experiments/configs/ladder.toml runs and reports end to end."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
import pytest

from linslam.cli import main
from reports.data import Results
from reports.sections import CATALOGUE
from reports.sections.common import Context
from reports.sections.ladder import attribution, rung_medians

LADDER = Path(__file__).resolve().parents[2] / "experiments" / "configs" / "ladder.toml"
#: rung -> (ATE [m], time [s]) on every seed, times a small per-seed spread
RUNGS = {"r0": (1.0, 1.0), "r1": (0.5, 1.5), "r2": (0.1, 1.4), "r3": (0.1, 1.4)}


def ladder_rows(rungs=RUNGS, seeds=(0, 1, 2), graph="g"):
    return pd.DataFrame([dict(part="core", graph=graph, seed=s, method=m, method_base=m,
                              method_name="linear-paper", status="ok", reference="truth",
                              ate_rmse=a * (1 + 0.01 * s), total_s=t, setup_s=t / 4,
                              solve_s=3 * t / 4)
                         for s in seeds for m, (a, t) in rungs.items()])


def test_changes_are_ratios_of_medians_to_the_rung_before():
    med = rung_medians(ladder_rows().assign(time_s=lambda f: f["total_s"]), list(RUNGS),
                       "ate_rmse")
    assert list(med.index) == list(RUNGS)
    assert pd.isna(med.loc["r0", "accuracy_change"])
    assert med.loc["r1", "accuracy_change"] == pytest.approx(0.5)
    assert med.loc["r2", "accuracy_change"] == pytest.approx(0.2)
    assert med.loc["r1", "time_change"] == pytest.approx(1.5)
    assert med.loc["r1", "time_added"] == pytest.approx(0.5)
    sentence = attribution(med, "ATE")
    assert "largest gain is `r2`" in sentence and "× 0.2 " in sentence
    assert "largest time cost is `r1`" in sentence and "+500 ms" in sentence


def test_no_gain_and_no_cost_are_said_so():
    flat = {"a": (1.0, 1.0), "b": (1.0, 0.9), "c": (1.2, 0.8)}
    med = rung_medians(ladder_rows(flat).assign(time_s=lambda f: f["total_s"]), list(flat),
                       "ate_rmse")
    sentence = attribution(med, "ATE")
    assert "no rung lowered the median ATE" in sentence and "no rung added time" in sentence


def test_the_section_has_a_table_per_part_and_graph_in_rung_order(tmp_path):
    order = ["r3", "r0", "r2", "r1"]  # the config's order, whatever the rows' order
    rows = pd.concat([ladder_rows(), ladder_rows(graph="h")], ignore_index=True)
    spec = {"name": "ladder", "section": "ladder",
            "parts": [{"name": "core", "description": "the core ladder",
                       "methods": [{"method": m} for m in order]}]}
    ctx = Context(Results(tmp_path, rows, spec), tmp_path, "ladder")
    sec = CATALOGUE["ladder"].build(ctx, "Ladder")
    tables = [b for b in sec.blocks if "| method |" in b]
    assert len(tables) == 2 and sec.tables == 2
    body = [line.split(" | ")[0].strip("| ") for line in tables[0].splitlines()
            if line.startswith("| r")]
    assert body == order
    sentences = [b for b in sec.blocks if b.startswith("On ")]
    assert [s.split(",")[0] for s in sentences] == ["On g", "On h"]
    assert (tmp_path / "tables" / "ladder-core-g.csv").exists()


def test_the_quick_ladder_runs_and_reports(tmp_path, capsys):
    out = tmp_path / "results"
    assert main(["run", str(LADDER), "--quick", "-o", str(out), "--no-progress",
                 "--optimum-cache", str(tmp_path / "optima")]) == 0
    assert main(["report", str(out), "-o", str(tmp_path / "report")]) == 0
    capsys.readouterr()
    text = (tmp_path / "report" / "report.md").read_text(encoding="utf-8")
    assert "## Attribution ladder" in text and "## Method labels" in text
    for part in ("core", "outliers", "gps"):
        assert f"### Ladder {part}" in text
    sentences = re.findall(r"^On (\S+), (.+)$", text, flags=re.M)
    assert {g for g, _ in sentences} == {"manhattan", "intel", "manhattan-random",
                                         "manhattan-gps"}
    assert all("largest" in s or "no rung" in s for _, s in sentences)
    assert "| r7+gauss-newton-step |" in text and "| o1-paper-removal |" in text
