"""The shared section helpers: the time columns (setup and solve apart, headers naming the
call), the precision-recall figure only where the trials' points differ, and figure titles
that name the graph."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from reports.data import Results
from reports.sections.common import (
    Context,
    Section,
    graph_title,
    precision_recall_figure,
    time_columns,
    with_time_split,
)


def _timed() -> pd.DataFrame:
    return pd.DataFrame({"status": "ok", "total_s": [9.0, 9.0], "setup_s": [4.0, 4.0],
                         "solve_s": [5.0, 5.0], "time.first_s": [3.0, 2.0],
                         "time.first_setup_s": [1.0, 0.5], "time.first_solve_s": [2.0, 1.5],
                         "time.median_s": [1.0, 1.0]})


def test_timed_trials_show_the_first_call_split_and_name_it():
    rows = with_time_split(_timed())
    assert rows["time_s"].tolist() == [3.0, 2.0]
    assert rows["time_setup_s"].tolist() == [1.0, 0.5]
    assert rows["time_solve_s"].tolist() == [2.0, 1.5]
    titles = [c.title for c in time_columns(rows)]
    assert titles[:3] == ["first call [ms]", "first call: setup [ms]", "first call: solve [ms]"]
    assert "repeat median: setup [ms]" in titles and "repeat median: solve [ms]" in titles


def test_untimed_trials_show_the_in_process_split_and_say_so():
    rows = with_time_split(_timed().drop(columns=[c for c in _timed() if c.startswith("time.")]))
    assert rows["time_s"].tolist() == [9.0, 9.0]
    assert rows["time_setup_s"].tolist() == [4.0, 4.0]
    assert rows["time_solve_s"].tolist() == [5.0, 5.0]
    assert [(c.key, c.title) for c in time_columns(rows)] == [
        ("time_s", "in-process call [ms]"), ("time_setup_s", "in-process call: setup [ms]"),
        ("time_solve_s", "in-process call: solve [ms]")]


def test_mixed_trials_fall_back_per_row():
    mixed = _timed()
    mixed.loc[1, ["time.first_s", "time.first_setup_s", "time.first_solve_s"]] = np.nan
    rows = with_time_split(mixed)
    assert rows["time_setup_s"].tolist() == [1.0, 4.0]
    assert time_columns(rows)[0].title == "time [ms]"


def _context(tmp_path) -> Context:
    rows = pd.DataFrame({"status": ["ok"]})
    return Context(Results(tmp_path, rows, {}), tmp_path / "report", "t")


def _pr_rows(recall: list[float], precision: list[float]) -> pd.DataFrame:
    n = len(recall)
    return pd.DataFrame({"status": "ok", "method": [f"m{k % 2}" for k in range(n)],
                         "method_base": "linear-best", "recall": recall,
                         "precision": precision})


def test_precision_recall_of_one_point_is_a_sentence_not_a_figure(tmp_path):
    sec = Section("s")
    precision_recall_figure(_context(tmp_path), sec, _pr_rows([1.0, 1.0], [1.0, 1.0]), "pr",
                            "Precision and recall")
    assert sec.figures == 0 and not (tmp_path / "report" / "figures").exists()
    (line,) = sec.blocks
    assert "recall 1 and precision 1" in line and "m0, m1" in line


def test_precision_recall_of_different_points_is_a_figure(tmp_path):
    sec = Section("s")
    precision_recall_figure(_context(tmp_path), sec, _pr_rows([1.0, 0.5], [1.0, 0.0]), "pr",
                            "Precision and recall")
    assert sec.figures == 1
    assert (tmp_path / "report" / "figures" / "t-pr.png").exists()
    assert (tmp_path / "report" / "figures" / "t-pr.pdf").exists()
    assert "[PDF](figures/t-pr.pdf)" in sec.blocks[0]


@pytest.mark.parametrize(("graphs", "poses", "title"), [
    (["intel", "intel"], [1728, 1728], "intel, 1,728 poses"),
    (["m/n=100", "m/n=100"], [100, 100], "m/n=100, 100 poses"),
    (["a", "b"], [1, 2], "2 graphs"),
])
def test_graph_title_names_the_graph_and_its_size(graphs, poses, title):
    assert graph_title(pd.DataFrame({"graph": graphs, "poses": poses})) == title
