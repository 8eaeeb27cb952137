"""Aggregated tables: centre and spread, best value in bold, three renderings agree."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from reports.tables import Column, aggregate, centre_spread


def frame():
    return pd.DataFrame({
        "graph": ["g"] * 6 + ["h"] * 3,
        "method": ["a", "a", "a", "b", "b", "b", "a", "b", "b"],
        "ate_rmse": [1.0, 2.0, 4.0, 0.5, 0.5, 3.5, 2.0, 1.0, np.nan],
        "f_ratio": [1.0] * 9,
        "status": ["ok"] * 8 + ["failed"],
    })


def test_centre_and_spread_are_the_textbook_statistics():
    v = pd.Series([1.0, 2.0, 4.0, 9.0])
    assert centre_spread(v, "mean") == pytest.approx((4.0, np.std([1, 2, 4, 9], ddof=1)))
    q1, q2, q3 = np.percentile([1, 2, 4, 9], [25, 50, 75])
    assert centre_spread(v, "median") == pytest.approx((q2, q3 - q1))
    assert all(np.isnan(centre_spread(pd.Series([np.nan]), "median")))


def test_aggregate_skips_failed_trials_and_bolds_the_best_per_graph():
    t = aggregate(frame(), ["graph", "method"], [Column("ate_rmse", "ATE [m]")], "t", "Cap.",
                  "median", bold_within=["graph"])
    assert list(t.frame["n"]) == [3, 3, 1, 1]  # the failed trial of (h, b) is left out
    assert list(t.frame["ate_rmse"]) == [2.0, 0.5, 2.0, 1.0]
    assert list(t.best_mask(t.columns[0])) == [False, True, False, True]
    md = t.markdown()
    assert "| g | b | **0.5 ± 1.5** | 3 |" in md and "| h | a | 2 | 1 |" in md
    assert "median ± inter-quartile range" in t.caption and "within each graph" in t.caption


def test_latex_is_booktabs_with_the_same_bold_cells(tmp_path):
    t = aggregate(frame(), ["graph", "method"], [Column("ate_rmse", "ATE [m]")], "t_x",
                  "Cap 10%.", "mean", bold_within=["graph"])
    tex = t.latex()
    assert r"\toprule" in tex and r"\midrule" in tex and r"\bottomrule" in tex
    assert tex.count(r"\textbf{") == 2 and r"Cap 10\%." in tex and r"$\pm$" in tex
    paths = t.write(tmp_path)
    assert [p.suffix for p in paths] == [".md", ".csv", ".tex"]
    back = pd.read_csv(tmp_path / "t_x.csv")
    assert back["ate_rmse"].tolist() == pytest.approx([7 / 3, 1.5, 2.0, 1.0])


def test_higher_is_better_columns_bold_the_maximum():
    f = frame().assign(recall=[0.1, 0.9, 0.5, 0.2, 0.3, 0.4, 1.0, 0.0, 0.0])
    t = aggregate(f, ["method"], [Column("recall", "recall", better="higher")], "r", "C.",
                  "median")
    assert list(t.best_mask(t.columns[0])) == [True, False]


def text_table():
    from reports.tables import TextTable

    values = pd.DataFrame({"graph": ["g", "g", "h"], "method": ["a", "b", "a"],
                           "x": [1.0, 2.0, 3.0]})
    return TextTable("t_text", "Cap 5%.", ("data set", "method", "x [m]"),
                     (("g", "a", "1"), ("", "b|c", "2"), ("h", "a", "3")), values,
                     frozenset({(0, 2), (2, 2)}), (0, 2), align="llr")


def test_text_table_renders_blocks_and_bold_cells_in_every_format(tmp_path):
    t = text_table()
    md = t.markdown().splitlines()
    assert md[0] == "| data set | method | x [m] |" and len(md) == 5
    assert md[2] == "| g | a | **1** |" and md[3] == r"|  | b\|c | 2 |"
    tex = t.latex()
    assert tex.count(r"\midrule") == 2  # after the header, and between the two blocks
    assert tex.count(r"\textbf{") == 2 and r"Cap 5\%." in tex and r"\begin{tabular}{llr}" in tex
    assert tex.index(r"\textbf{1}") < tex.rindex(r"\midrule") < tex.index(r"\textbf{3}")
    paths = t.write(tmp_path)
    assert [p.name for p in paths] == ["t_text.md", "t_text.csv", "t_text.tex"]
    assert pd.read_csv(paths[1])["x"].tolist() == [1.0, 2.0, 3.0]


def test_text_table_refuses_rows_of_the_wrong_width():
    from reports.tables import TextTable

    with pytest.raises(ValueError, match="3 cells"):
        TextTable("t", "c", ("a", "b", "c"), (("1", "2"),), pd.DataFrame())
