"""The rules of issue 22 on constructed result sets: C1 against the LM pipeline a stated rule
picks (the default and the other pipelines beside), with accuracy against the truth on generated
graphs and against the best-known optimum on real ones; C4 judged per outlier policy; C5 with its
floor. Each verdict outcome follows from the intervals and thresholds of `reports.claims`."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from reports import claims
from tests.reports.test_claims import (
    FIELDS,
    INCONCLUSIVE,
    NOT_SUPPORTED,
    SUPPORTED,
    c5_rows,
    paired,
    rows,
)

GENERATED = ("m", "i")
REAL = ("r1.g2o", "r2.g2o", "r3.g2o")
#: label -> (first-call time [s], f/f*) of each LM pipeline; ATE 0.1 against the truth
PIPELINES = {"gtsam-lm": (1.0, 1.0), "gtsam-lm-lago": (0.8, 1.0), "shonan+lm": (0.5, 1.3),
             "lago": (0.05, 1.5), "lago-conditional": (0.05, 1.2)}


def c1_set(time, ate, f_ratio, pipelines=PIPELINES, seeds=(0, 1, 2), real=REAL):
    """linear-best with `time` [s], ATE `ate` (generated) and f/f* `f_ratio` (real), each
    spread a little per pair; linear-paper slow and inaccurate; the LM pipelines as given."""
    out = []
    graphs = [(g, s, "truth") for g in GENERATED for s in seeds] + [(g, 0, "optimum")
                                                                    for g in real]
    for k, (g, seed, ref) in enumerate(graphs):
        spread = 1.0 + 0.01 * (k - len(graphs) // 2)  # distinct pairs around 1
        truth = ref == "truth"
        for label, (t, f) in pipelines.items():
            out.append(dict(graph=g, seed=seed, method=label, reference=ref,
                            **{"time.first_s": t}, ate_rmse=0.1 if truth else 1e-3,
                            f_ratio=f))
        out.append(dict(graph=g, seed=seed, method="linear-best", reference=ref,
                        **{"time.first_s": time * spread}, ate_rmse=ate * spread if truth
                        else 0.05, f_ratio=f_ratio * (1 + 0.1 * (spread - 1)) if not truth
                        else 1.001))
        out.append(dict(graph=g, seed=seed, method="linear-paper", reference=ref,
                        **{"time.first_s": 5.0}, ate_rmse=5.0, f_ratio=3.0))
    return rows(out)


def test_the_peer_is_the_fastest_accurate_complete_pipeline():
    pick, facts = claims.best_setting(c1_set(0.4, 0.1, 1.0), claims.C1_PIPELINES,
                                      claims.C1_DEFAULT)
    assert pick == "gtsam-lm-lago"  # shonan+lm is faster but its f/f* 1.3 is above 1.01
    assert facts["shonan+lm"]["accurate"] is False and facts["gtsam-lm-lago"]["accurate"]
    fast_and_good = {**PIPELINES, "shonan+lm": (0.5, 1.0)}
    frame = c1_set(0.4, 0.1, 1.0, fast_and_good)
    assert claims.best_setting(frame, claims.C1_PIPELINES, claims.C1_DEFAULT)[0] == "shonan+lm"
    # Shonan + LM failed on one pair: a user cannot rely on it
    failed = (frame["method"] == "shonan+lm") & (frame["graph"] == "m") & (frame["seed"] == 1)
    frame.loc[failed, "status"] = "failed"
    pick, facts = claims.best_setting(frame, claims.C1_PIPELINES, claims.C1_DEFAULT)
    assert pick == "gtsam-lm-lago" and facts["shonan+lm"]["complete"] is False
    # none within the f/f* threshold: the most accurate; no f/f* at all: the default
    poor = {k: (t, 1.1 + 0.1 * n) for n, (k, (t, _)) in enumerate(PIPELINES.items())}
    assert claims.best_setting(c1_set(0.4, 0.1, 1.0, poor), claims.C1_PIPELINES,
                               claims.C1_DEFAULT)[0] == "gtsam-lm"
    unrated = c1_set(0.4, 0.1, 1.0).drop(columns="f_ratio")
    assert claims.best_setting(unrated, claims.C1_PIPELINES, claims.C1_DEFAULT)[0] \
        == claims.C1_DEFAULT
    # LAGO by the same rule: neither within 1.01, so the lower f/f* (conditional)
    assert claims.best_setting(c1_set(0.4, 0.1, 1.0), claims.C1_LAGO, "lago")[0] \
        == "lago-conditional"


def test_c1_is_judged_against_the_pick_with_the_default_beside():
    claim = claims.judge_c1(c1_set(0.4, 0.1, 1.0))  # time 0.4 / 0.8 = 0.5 against the pick
    level = claim.levels["improved"]
    assert level.verdict == "supported" and level.extra["peer"] == "gtsam-lm-lago"
    assert level.statistic == pytest.approx(0.5, rel=0.05)
    assert level.n_pairs == len(GENERATED) * 3 + len(REAL)
    default = level.extra["peers"]["gtsam-lm"]
    assert default["statistic"] == pytest.approx(0.4, rel=0.05)
    assert default["verdict"] == "supported" and FIELDS <= set(default)
    assert set(level.extra["peers"]) == {"gtsam-lm", "shonan+lm"}
    assert level.extra["lago"]["pick"] == "lago-conditional"
    assert "gtsam-lm-lago" in level.note and "default gtsam-lm" in level.note
    assert claim.levels["paper"].verdict == "not supported"  # 5 s, ATE 50x
    json.dumps(claims.claims_json([claim]), allow_nan=False)


@pytest.mark.parametrize("time, ate, f_ratio, expected", [
    (0.4, 0.1, 1.0, "supported"),
    (1.6, 0.1, 1.0, "not supported"),      # twice the pick's time
    (0.4, 0.2, 1.0, "not supported"),      # ATE twice the pick's on generated graphs
    (0.4, 0.1, 1.05, "not supported"),     # real graphs: f/f* 1.05 above 1.01
    (0.8, 0.1, 1.0, "inconclusive"),       # the time ratio straddles 1
])
def test_c1_verdicts_on_generated_and_real_graphs(time, ate, f_ratio, expected):
    level = claims.judge_c1(c1_set(time, ate, f_ratio)).levels["improved"]
    assert level.verdict == expected
    accuracy = level.extra["accuracy"]
    assert accuracy["generated"]["threshold"] == claims.C1_ACCURACY_FACTOR
    assert accuracy["real"]["threshold"] == claims.C1_MAX_F_RATIO
    assert accuracy["real"]["statistic"] == pytest.approx(f_ratio, rel=0.05)
    assert accuracy["real_ate_optimum"]["statistic"] == pytest.approx(0.05)


def test_c1_without_real_graphs_or_pipelines():
    generated_only = claims.judge_c1(c1_set(0.4, 0.1, 1.0, real=()))
    assert generated_only.levels["improved"].verdict == "supported"
    assert "real" not in generated_only.levels["improved"].extra["accuracy"]
    frame = c1_set(0.4, 0.1, 1.0)
    no_lm = frame[~frame["method"].isin(claims.C1_PIPELINES)]
    level = claims.judge_c1(no_lm).levels["improved"]
    assert level.verdict == "no data" and "gtsam-lm" in level.note


def test_real_graphs_are_scored_against_the_optimum():
    frame = claims.with_accuracy_columns(c1_set(0.4, 0.1, 1.0))
    real = frame["graph"].isin(REAL)
    assert frame.loc[real, "ate_truth"].isna().all()
    assert frame.loc[~real, "ate_truth"].notna().all()
    assert (frame.loc[real, "ate_optimum"] == frame.loc[real, "ate_rmse"]).all()


def test_c4_has_a_full_level_per_policy():
    w, wo = claims.C4_WITH, claims.C4_WITHOUT
    outcome = {"random": (SUPPORTED, "supported"), "local": (NOT_SUPPORTED, "not supported"),
               "group": (INCONCLUSIVE, "inconclusive"), "local-group": (SUPPORTED, "supported")}
    frames = []
    for policy, (ratios, _) in outcome.items():
        f = paired(w, wo, ratios, **{"graph.outliers": 0.05, "graph.outlier_policy": policy})
        f["graph"] = f"manhattan-{policy}"
        frames.append(f)
    level = claims.judge_c4(pd.concat(frames, ignore_index=True)).levels["improved"]
    policies = level.extra["policies"]
    assert list(policies) == list(claims.C4_POLICIES)
    for policy, (ratios, expected) in outcome.items():
        assert policies[policy]["verdict"] == expected, policy
        assert policies[policy]["n_pairs"] == len(ratios)
        assert FIELDS <= set(policies[policy])
        assert policies[policy]["survives_leave_one_out"] is not None
    assert level.n_pairs == sum(len(r) for r, _ in outcome.values())
    assert "local: not supported" in level.note


def test_c5_reports_the_floor_beside_the_control():
    frame = c5_rows({"a": 0.01, "b": 0.02})
    lm = rows([dict(graph=g, seed=s, method="gtsam-lm", scale_error=0.001 * (1 + s))
               for g in ("a", "b") for s in (0, 1, 2)])
    level = claims.judge_c5(pd.concat([frame, lm], ignore_index=True)).levels["paper"]
    assert level.verdict == "supported"
    assert level.extra["graphs"]["a"]["floor"] == pytest.approx(0.002)
    assert "floor (gtsam-lm)" in level.note
    without = claims.judge_c5(frame).levels["paper"]
    assert without.verdict == "supported" and "no gtsam-lm floor" in without.note
    for by_graph, expected in (({"a": 0.2, "b": 0.3}, "not supported"),
                               ({"a": 0.01, "b": 0.3}, "inconclusive")):
        assert claims.judge_c5(c5_rows(by_graph)).levels["paper"].verdict == expected
