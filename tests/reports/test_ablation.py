"""Conclusions and curves of `reports.ablation` on constructed rows with known outcomes."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from reports import ablation
from reports.tables import Column

ATE = Column("ate_rmse", "ATE [m]")
SEEDS = range(6)


def _rows(levels: dict[float, float], noise: float, policy: str | None = None,
          graph: str = "g", method: str = "removal-k", knob: str = "set.outlier_iqr_k",
          seed_offset: int = 0) -> pd.DataFrame:
    """One trial per (value, seed): metric = level + noise * a fixed seed pattern."""
    pattern = np.array([-1.0, -0.5, -0.2, 0.2, 0.5, 1.0])  # median 0
    rows = []
    for value, level in levels.items():
        for s in SEEDS:
            rows.append({
                "graph_base": graph, "method_base": method, "seed": s + seed_offset,
                "method": f"{method}/{knob.split('.')[1]}={value:g}", "status": "ok",
                "graph": graph if policy is None else f"{graph}/outlier_policy={policy}",
                knob: value, "ate_rmse": level + noise * pattern[s],
                **({"graph.outlier_policy": policy} if policy is not None else {})})
    return pd.DataFrame(rows)


def _only(found: list[ablation.Conclusion]) -> ablation.KnobSummary:
    assert len(found) == 1
    return found[0].summary


def test_a_clear_best_is_the_single_best():
    rows = _rows({0.5: 2.0, 1.5: 1.0, 3.0: 3.0}, noise=0.01)
    summary = _only(ablation.conclusions(rows, ATE))
    assert summary.best.value == 1.5
    assert summary.single_best and not summary.inert and summary.within == ()
    assert [s.value for s in summary.others] == [0.5, 3.0]
    text = ablation.conclusions(rows, ATE)[0].text
    assert "single best" in text and "outlier_iqr_k = 1.5" in text


def test_overlapping_values_have_no_single_best():
    # 1.0 and 1.5 differ by far less than the seed noise; 3.0 lies far above both
    rows = _rows({1.0: 1.02, 1.5: 1.0, 3.0: 5.0}, noise=0.3)
    summary = _only(ablation.conclusions(rows, ATE))
    assert summary.best.value == 1.5
    assert [s.value for s in summary.within] == [1.0]
    assert [s.value for s in summary.others] == [3.0]
    assert not summary.single_best and not summary.inert
    assert "no single best" in ablation.conclusions(rows, ATE)[0].text


def test_an_inert_knob_is_named_inert():
    rows = _rows({0.01: 1.0, 0.1: 1.001, 0.2: 0.999}, noise=0.2, knob="set.outlier_sigma_thres1")
    summary = _only(ablation.conclusions(rows, ATE))
    assert summary.inert and not summary.single_best
    block = ablation.conclusions_block(ablation.conclusions(rows, ATE), ATE)
    assert "outlier_sigma_thres1 is inert" in block
    assert "Inert in every cell: outlier_sigma_thres1" in block


def test_identical_values_are_inert_even_with_one_seed():
    rows = _rows({1.0: 0.5, 2.0: 0.5}, noise=0.0)
    rows = rows[rows["seed"] == 0]
    summary = _only(ablation.conclusions(rows, ATE))
    assert summary.inert and summary.seeds == 1


def test_one_seed_orders_but_never_bolds():
    rows = _rows({1.0: 0.5, 2.0: 0.7}, noise=0.0)
    rows = rows[rows["seed"] == 0]
    summary = _only(ablation.conclusions(rows, ATE))
    assert not summary.inert and not summary.single_best
    table = ablation.interval_table(rows, [ATE], "t", "c")
    assert not table.best_mask(ATE).any()


def test_higher_is_better_picks_the_highest():
    rows = _rows({1.0: 0.2, 2.0: 0.9}, noise=0.01).rename(columns={"ate_rmse": "recall"})
    summary = _only(ablation.conclusions(rows, Column("recall", "recall [-]", better="higher")))
    assert summary.best.value == 2.0 and summary.single_best


def test_two_policies_give_two_curves_and_two_conclusions(tmp_path):
    # the knob helps under one policy and hurts under the other: pooled, it would look flat
    rows = pd.concat([_rows({1.0: 1.0, 3.0: 2.0}, 0.01, policy="random"),
                      _rows({1.0: 2.0, 3.0: 1.0}, 0.01, policy="group")], ignore_index=True)
    found = ablation.conclusions(rows, ATE)
    assert sorted(c.cell.graph for c in found) == ["g, outlier_policy=group",
                                                   "g, outlier_policy=random"]
    best = {c.cell.graph: c.summary.best.value for c in found}
    assert best == {"g, outlier_policy=random": 1.0, "g, outlier_policy=group": 3.0}
    figs = ablation.curve_figures(rows, ATE, tmp_path, "iqr")
    assert sorted(f.graph for f in figs) == sorted(best)
    assert all(p.exists() for f in figs for p in f.paths)
    cells = ablation.cells(rows)
    curves = [ablation.cell_curves([c], ATE) for c in cells]
    assert [len(c) for c in curves] == [1, 1]
    assert {tuple(c[0].median) for c in curves} == {(1.0, 2.0), (2.0, 1.0)}


def test_two_graphs_are_never_pooled():
    rows = pd.concat([_rows({1.0: 1.0, 3.0: 2.0}, 0.01, graph="a"),
                      _rows({1.0: 2.0, 3.0: 1.0}, 0.01, graph="b")], ignore_index=True)
    assert sorted(c.cell.graph for c in ablation.conclusions(rows, ATE)) == ["a", "b"]


def test_a_part_without_knobs_compares_its_methods():
    a = _rows({1.0: 1.0}, 0.01, method="linear-paper")
    b = _rows({1.0: 3.0}, 0.01, method="linear-best")
    rows = pd.concat([a, b], ignore_index=True).drop(columns=["set.outlier_iqr_k"])
    rows["method"] = rows["method_base"]
    summary = _only(ablation.conclusions(rows, ATE))
    assert summary.best.value == "linear-paper" and summary.single_best


def test_table_bolds_only_a_single_best():
    clear = _rows({0.5: 2.0, 1.5: 1.0}, noise=0.01, graph="clear")
    overlap = _rows({0.5: 1.01, 1.5: 1.0}, noise=0.3, graph="overlap")
    table = ablation.interval_table(pd.concat([clear, overlap], ignore_index=True), [ATE],
                                    "t", "caption")
    bold = table.frame.loc[table.best_mask(ATE), ["graph", "value"]].values.tolist()
    assert bold == [["clear", "1.5"]]
    assert "**" in table.markdown() and "[" in table.cells(ATE, ".3g")[0]


def test_a_knob_within_one_method_is_separated_from_a_constant_setting():
    # edge_variance differs between the two variants but never within one: not a knob
    a = _rows({1.0: 1.0, 10.0: 2.0}, 0.01, method="best-paper", knob="set.axis_length")
    b = _rows({1.0: 1.0, 10.0: 2.0}, 0.01, method="best-prop", knob="set.axis_length")
    rows = pd.concat([a.assign(**{"set.edge_variance": "paper"}),
                      b.assign(**{"set.edge_variance": "propagated"})], ignore_index=True)
    assert ablation.knob_columns(rows) == ["set.axis_length"]
    assert sorted(c.cell.series for c in ablation.conclusions(rows, ATE)) == ["best-paper",
                                                                             "best-prop"]


@pytest.mark.parametrize("log", [False, True])
def test_value_limits_never_zoom_onto_rounding(log):
    lo, hi = ablation.value_limits([1.72337e-4, 1.72337e-4 * (1 + 1e-12)],
                                   [1.72337e-4, 1.72337e-4 * (1 + 1e-12)], log)
    assert lo < 1.72337e-4 < hi
    if log:
        assert hi / lo >= ablation.MIN_LOG_SPAN * (1 - 1e-12)
    else:
        assert hi - lo >= ablation.MIN_REL_SPAN * 1.72337e-4


def test_value_limits_follow_the_data_spread():
    lo, hi = ablation.value_limits([1.0, 5.0], [2.0, 9.0], False)
    assert lo < 1.0 and hi > 9.0 and hi - lo < 2 * 8.0


def test_sigma_thres_is_labelled_a_standard_deviation_with_its_unit():
    label = ablation.knob_label("set.outlier_sigma_thres1")
    assert "standard deviation" in label and "[m]" in label
