"""The C1-C5 rules on constructed rows: each verdict (supported / not supported / inconclusive /
no data) at each level follows from the stated intervals and thresholds; claims.json's schema."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from reports import claims
from reports.build import SMOKE_TEST, claims_table

FIELDS = {"verdict", "preset", "n_pairs", "statistic", "ci_low", "ci_high", "threshold",
          "survives_leave_one_out"}


def rows(records, presets=None):
    f = pd.DataFrame(records)
    f["method_base"] = f["method"]
    f["method_name"] = [(presets or {}).get(m, m) for m in f["method"]]
    f["status"] = "ok"
    return f


def c1_rows(best_time, paper_time, best_ate, seeds=(0, 1, 2), methods=None):
    out = []
    for g in ("m", "i"):
        for seed in seeds:
            spread = 1.0 + 0.01 * seed  # distinct pairs, so the interval is not a point
            trial = [dict(graph=g, seed=seed, method="gtsam-lm", total_s=1.0, ate_rmse=0.1),
                     dict(graph=g, seed=seed, method="linear-best", total_s=best_time * spread,
                          ate_rmse=best_ate * spread),
                     dict(graph=g, seed=seed, method="linear-paper", total_s=paper_time * spread,
                          ate_rmse=5.0)]
            out += [t for t in trial if methods is None or t["method"] in methods]
    return rows(out)


def verdicts(claim):
    return claim.levels["paper"].verdict, claim.levels["improved"].verdict


def test_c1_verdicts():
    assert verdicts(claims.judge_c1(c1_rows(0.5, 0.2, 0.12))) == ("not supported", "supported")
    assert verdicts(claims.judge_c1(c1_rows(2.0, 3.0, 0.1))) == ("not supported",) * 2
    assert claims.judge_c1(c1_rows(0.5, 0.2, 0.2)).levels["improved"].verdict \
        == "not supported"  # fast, but ATE 2x LM's
    straddles = c1_rows(1.0, 0.2, 0.1)
    straddles.loc[(straddles["method"] == "linear-best") & (straddles["seed"] == 0),
                  "total_s"] = 0.5
    straddles.loc[(straddles["method"] == "linear-best") & (straddles["seed"] == 2),
                  "total_s"] = 1.5
    assert claims.judge_c1(straddles).levels["improved"].verdict == "inconclusive"
    only_ekf = rows([dict(graph="m", seed=0, method="ekf", total_s=1.0, ate_rmse=1.0)])
    assert verdicts(claims.judge_c1(only_ekf)) == ("no data", "no data")


def test_c1_accuracy_is_stated_beside_the_time_ratio():
    level = claims.judge_c1(c1_rows(0.5, 0.2, 0.12)).levels["improved"]
    assert level.n_pairs == 6 and level.threshold == claims.C1_TIME_RATIO
    assert level.ci_high < 1 and level.statistic == pytest.approx(0.5, rel=0.02)
    accuracy = level.extra["accuracy"]["generated"]
    assert accuracy["statistic"] == pytest.approx(1.2, rel=0.02)
    assert accuracy["threshold"] == claims.C1_ACCURACY_FACTOR
    assert "real" not in level.extra["accuracy"]  # no graph without a truth


def test_the_paper_is_never_credited_with_linear_best():
    only_best = claims.judge_c1(c1_rows(0.5, 0.2, 0.12, methods={"gtsam-lm", "linear-best"}))
    assert verdicts(only_best) == ("no data", "supported")
    assert "linear-paper" in only_best.levels["paper"].note


def test_c1_judges_the_first_call_when_the_trials_were_timed():
    frame = c1_rows(2.0, 3.0, 0.1)  # by total_s: not supported
    frame["time.first_s"] = frame["method"].map({"gtsam-lm": 1.0, "linear-best": 0.5,
                                                 "linear-paper": 0.2})
    frame.loc[frame["method"] == "linear-best", "time.first_s"] *= 1 + 0.01 * frame["seed"]
    assert claims.judge_c1(frame).levels["improved"].verdict == "supported"


def c2_rows(ekf_exponent, seeds=(0,), noise=0.0, paper=False, ekf_memory=2.0, memory=True):
    rng = np.random.default_rng(0)
    out = []
    for k in (100, 200, 400, 800):
        for seed in seeds:
            jitter = float(np.exp(rng.normal(0, noise))) if noise else 1.0
            out += [dict(graph=f"m/n={k}", seed=seed, poses=k, method="ekf",
                         total_s=1e-6 * k**ekf_exponent * jitter,
                         solve_rss_mb=1e-4 * k**ekf_memory),
                    dict(graph=f"m/n={k}", seed=seed, poses=k, method="gtsam-lm",
                         total_s=1e-4 * k, solve_rss_mb=1e-2 * k),
                    dict(graph=f"m/n={k}", seed=seed, poses=k, method="linear-best",
                         total_s=1e-5 * k, solve_rss_mb=1e-2 * k)]
            if paper:
                out.append(dict(graph=f"m/n={k}", seed=seed, poses=k, method="linear-paper",
                                total_s=1e-5 * k**1.2, solve_rss_mb=1e-2 * k))
    frame = rows(out)
    return frame if memory else frame.drop(columns="solve_rss_mb")


def test_c2_slopes_are_the_exponents():
    s = claims.slopes(c2_rows(2.5), "total_s")
    assert s["ekf"] == pytest.approx(2.5) and s["gtsam-lm"] == pytest.approx(1.0)
    m = claims.slopes(c2_rows(2.5), "solve_rss_mb")
    assert m["ekf"] == pytest.approx(2.0) and m["linear-best"] == pytest.approx(1.0)


def test_c2_verdicts():
    assert verdicts(claims.judge_c2(c2_rows(2.5))) == ("no data", "supported")
    assert verdicts(claims.judge_c2(c2_rows(2.5, paper=True))) == ("supported", "supported")
    assert claims.judge_c2(c2_rows(0.8)).levels["improved"].verdict == "not supported"
    level = claims.judge_c2(c2_rows(1.5, seeds=(0, 1), noise=0.3)).levels["improved"]
    assert level.verdict == "inconclusive" and level.ci_low < level.threshold < level.ci_high
    assert level.threshold == pytest.approx(claims.C2_MIN_SLOPE)  # LM 1.0 + 0.5
    no_ekf = c2_rows(2.5)
    assert verdicts(claims.judge_c2(no_ekf[no_ekf["method"] != "ekf"])) == ("no data",) * 2


def test_c2_needs_time_and_memory():
    both = claims.judge_c2(c2_rows(2.5, ekf_memory=2.0)).levels["improved"]
    assert both.verdict == "supported" and both.extra["memory"]["verdict"] == "supported"
    assert both.extra["memory"]["statistic"] == pytest.approx(2.0)
    assert both.extra["memory"]["threshold"] == pytest.approx(claims.C2_MIN_MEMORY_SLOPE)
    # time grows fast, memory as fast as the others': not supported
    flat = claims.judge_c2(c2_rows(2.5, ekf_memory=1.0)).levels["improved"]
    assert flat.extra["time_verdict"] == "supported"
    assert flat.extra["memory"]["verdict"] == "not supported" and flat.verdict == "not supported"
    # memory grows fast, time does not: not supported
    assert claims.judge_c2(c2_rows(0.8, ekf_memory=2.0)).levels["improved"].verdict \
        == "not supported"
    # no memory readings: at best inconclusive
    unread = claims.judge_c2(c2_rows(2.5, memory=False)).levels["improved"]
    assert unread.verdict == "inconclusive" and "memory" in unread.note
    assert claims.judge_c2(c2_rows(0.8, memory=False)).levels["improved"].verdict \
        == "not supported"


def paired(with_label, without_label, ratios, preset="linear-best", **extra):
    out = []
    for seed, r in enumerate(ratios):
        out += [dict(graph="g", seed=seed, method=without_label, ate_rmse=1.0, **extra),
                dict(graph="g", seed=seed, method=with_label, ate_rmse=r, **extra)]
    return rows(out, {with_label: preset, without_label: preset})


SUPPORTED = [0.5, 0.45, 0.55, 0.5, 0.52]
NOT_SUPPORTED = [1.2, 1.1, 1.3, 1.2, 1.25]
INCONCLUSIVE = [0.5, 1.2, 0.5, 1.2, 0.8]


@pytest.mark.parametrize("judge, methods, extra", [
    (claims.judge_c3, claims.C3_METHODS, {}),
    (claims.judge_c4, claims.C4_METHODS, {"graph.outliers": 0.1}),
])
def test_paired_rules(judge, methods, extra):
    for level, preset in claims.LEVELS.items():
        w, wo = methods[level]
        other = "paper" if level == "improved" else "improved"
        for ratios, expected in ((SUPPORTED, "supported"), (NOT_SUPPORTED, "not supported"),
                                 (INCONCLUSIVE, "inconclusive"), ([0.1], "inconclusive")):
            claim = judge(paired(w, wo, ratios, preset, **extra))
            assert claim.levels[level].verdict == expected, (level, ratios)
            assert claim.levels[level].preset == preset
            assert claim.levels[other].verdict == "no data"
    w, wo = methods["improved"]
    wrong_preset = judge(paired(w, wo, SUPPORTED, "linear-paper", **extra))
    assert verdicts(wrong_preset) == ("no data", "no data")


def test_c4_counts_graphs_with_outliers_only_and_per_policy():
    w, wo = claims.C4_WITH, claims.C4_WITHOUT
    no_outliers = paired(w, wo, SUPPORTED, **{"graph.outliers": 0.0})
    assert claims.judge_c4(no_outliers).levels["improved"].verdict == "no data"
    random = paired(w, wo, SUPPORTED, **{"graph.outliers": 0.1, "graph.outlier_policy": "random"})
    group = paired(w, wo, NOT_SUPPORTED, **{"graph.outliers": 0.1,
                                            "graph.outlier_policy": "group"})
    group["graph"] = "h"
    level = claims.judge_c4(pd.concat([random, group], ignore_index=True)).levels["improved"]
    assert level.n_pairs == 10
    policies = level.extra["policies"]
    assert {p: v["verdict"] for p, v in policies.items()} == {
        "random": "supported", "group": "not supported", "local": "no data",
        "local-group": "no data"}
    assert all(FIELDS <= set(v) for v in policies.values())


def test_leave_one_seed_out_detects_the_seed_that_decides():
    w, wo = claims.C3_WITH, claims.C3_WITHOUT
    steady = claims.judge_c3(paired(w, wo, SUPPORTED)).levels["improved"]
    assert steady.survives_leave_one_out is True
    decided = claims.judge_c3(paired(w, wo, [0.5, 0.5, 3.0])).levels["improved"]
    # with seed 2 the interval reaches 3.0 (inconclusive); without it, supported
    assert decided.verdict == "inconclusive" and decided.survives_leave_one_out is False
    one_seed = claims.judge_c3(paired(w, wo, [0.5])).levels["improved"]
    assert one_seed.survives_leave_one_out is False  # leaving it out leaves no data
    nothing = claims.judge_c3(paired("other", "another", SUPPORTED)).levels["improved"]
    assert nothing.verdict == "no data" and nothing.survives_leave_one_out is None


def c5_rows(j_by_graph, control=0.5, seeds=(0, 1, 2), j="linear-paper", one="linear-rho1",
            preset="linear-paper"):
    return rows([dict(graph=g, seed=s, method=m, scale_error=v * (1 + 0.05 * s))
                 for g, jv in j_by_graph.items() for s in seeds
                 for m, v in ((j, jv), (one, control))], {j: preset, one: preset})


def test_c5_rule():
    def paper(frame):
        return claims.judge_c5(frame).levels["paper"]

    assert paper(c5_rows({"a": 0.01, "b": 0.02})).verdict == "supported"
    assert paper(c5_rows({"a": 0.2, "b": 0.3})).verdict == "not supported"
    assert paper(c5_rows({"a": 0.01, "b": 0.3})).verdict == "inconclusive"  # bad on half only
    assert paper(c5_rows({"a": 0.01, "b": 0.3, "c": 0.4})).verdict == "not supported"
    assert paper(c5_rows({"a": 0.01, "b": 0.02}, seeds=(0,))).verdict == "inconclusive"
    level = paper(c5_rows({"a": 0.01, "b": 0.03}))
    assert level.statistic == pytest.approx(0.03 * 1.05) and "worst graph b" in level.note
    assert level.extra["graphs"]["a"]["control"] == pytest.approx(0.5 * 1.05)
    assert verdicts(claims.judge_c5(c5_rows({"a": 0.01}))) == ("supported", "no data")
    best = c5_rows({"a": 0.01}, j="linear-best", one="linear-best-rho1", preset="linear-best")
    assert verdicts(claims.judge_c5(best)) == ("no data", "supported")


def all_claims():
    w3, wo3 = claims.C3_METHODS["improved"]
    w4, wo4 = claims.C4_METHODS["improved"]
    return [claims.judge_c1(c1_rows(0.5, 0.2, 0.12)), claims.judge_c2(c2_rows(2.5)),
            claims.judge_c3(paired(w3, wo3, SUPPORTED)),
            claims.judge_c4(paired(w4, wo4, SUPPORTED, **{"graph.outliers": 0.1,
                                                          "graph.outlier_policy": "random"})),
            claims.judge_c5(c5_rows({"a": 0.01}))]


def test_claims_json_schema():
    data = json.loads(json.dumps(claims.claims_json(all_claims()), allow_nan=False))
    assert list(data) == ["C1", "C2", "C3", "C4", "C5"]
    for key, claim in data.items():
        for level in ("paper", "improved"):
            assert FIELDS <= set(claim[level]), (key, level)
            assert claim[level]["verdict"] in claims.VERDICTS
            assert claim[level]["preset"] == claims.LEVELS[level]
    assert data["C2"]["paper"]["statistic"] is None  # no data: null, never NaN
    for level in ("paper", "improved"):
        assert "random" in data["C4"][level]["policies"]
        assert FIELDS <= set(data["C4"][level]["policies"]["random"])


def test_claims_table_is_rendered_from_the_data_and_says_quick_is_a_smoke_test():
    judged = all_claims()
    data = claims.claims_json(judged)
    table = claims_table(data)
    assert SMOKE_TEST not in table
    for key, claim in data.items():
        line = next(row for row in table.splitlines() if row.startswith(f"| {key} |"))
        assert f"**{claim['paper']['verdict']}**" in line
        assert f"**{claim['improved']['verdict']}**" in line
    quick = claims.claims_json([type(c)(**{**c.__dict__, "variant": "quick"}) for c in judged])
    assert claims_table(quick).startswith(f"**{SMOKE_TEST}**")


def test_the_claims_table_names_the_part_that_decided_a_verdict():
    """A C1 level whose time passes but whose accuracy fails shows both parts with their own
    verdicts, so a reader sees why a time ratio below 1 reads "not supported"."""
    part = {"n_pairs": 30, "statistic": 24.9, "ci_low": 17.4, "ci_high": 48.4,
            "verdict": "not supported", "threshold": 1.5}
    level = {"verdict": "not supported", "preset": "linear-paper", "n_pairs": 33,
             "statistic": 0.115, "ci_low": 0.109, "ci_high": 0.123, "threshold": 1.0,
             "survives_leave_one_out": True, "note": "", "time_verdict": "supported",
             "accuracy": {"generated": part}}
    data = {"C1": {"hypothesis": "h", "rule": "r", "evidence": "", "paper": level,
                   "improved": level, "figures": []}}
    row = next(r for r in claims_table(data).splitlines() if r.startswith("| C1 |"))
    assert "time 0.115 [0.109, 0.123] vs 1 (supported)" in row
    assert "ATE ratio 24.9 [17.4, 48.4] vs 1.5 (not supported)" in row
    single = {**level, "accuracy": {}, "time_verdict": None}
    data = {"C1": {"hypothesis": "h", "rule": "r", "evidence": "", "paper": single,
                   "improved": single, "figures": []}}
    row = next(r for r in claims_table(data).splitlines() if r.startswith("| C1 |"))
    assert "| 0.115 [0.109, 0.123] vs 1 |" in row
