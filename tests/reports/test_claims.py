"""The C1-C5 rules on constructed rows: each verdict follows from the stated thresholds."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from reports import claims


def rows(records):
    f = pd.DataFrame(records)
    f["method_base"] = f["method"]
    f["status"] = "ok"
    return f


def c1_rows(best_time, paper_time, best_ate):
    out = []
    for g in ("m", "i"):
        for seed in (0, 1):
            out += [dict(graph=g, seed=seed, method="gtsam-lm", total_s=1.0, ate_rmse=0.1),
                    dict(graph=g, seed=seed, method="linear-best", total_s=best_time,
                         ate_rmse=best_ate),
                    dict(graph=g, seed=seed, method="linear-paper", total_s=paper_time,
                         ate_rmse=5.0)]
    return rows(out)


def test_c1_verdicts():
    assert claims.judge_c1(c1_rows(0.5, 0.2, 0.12)).verdict == "supported"
    assert claims.judge_c1(c1_rows(0.5, 0.2, 0.2)).verdict == "mixed"  # best not accurate
    assert claims.judge_c1(c1_rows(2.0, 0.2, 0.1)).verdict == "mixed"  # only paper faster
    assert claims.judge_c1(c1_rows(2.0, 3.0, 0.1)).verdict == "not supported"
    assert claims.judge_c1(rows([dict(graph="m", seed=0, method="ekf", total_s=1.0,
                                      ate_rmse=1.0)])).verdict == "no data"


def c2_rows(ekf_exponent):
    n = np.array([100, 200, 400, 800])
    out = []
    for k in n:
        out += [dict(graph=f"m/n={k}", seed=0, poses=k, method="ekf",
                     total_s=1e-6 * k**ekf_exponent),
                dict(graph=f"m/n={k}", seed=0, poses=k, method="gtsam-lm", total_s=1e-4 * k)]
    return rows(out)


def test_c2_slopes_are_the_exponents():
    s = claims.slopes(c2_rows(2.5), "total_s")
    assert s["ekf"] == pytest.approx(2.5) and s["gtsam-lm"] == pytest.approx(1.0)
    assert claims.judge_c2(c2_rows(2.5)).verdict == "supported"
    assert claims.judge_c2(c2_rows(1.3)).verdict == "mixed"
    assert claims.judge_c2(c2_rows(0.8)).verdict == "not supported"


def paired(with_label, without_label, ratios, **extra):
    out = []
    for seed, r in enumerate(ratios):
        out += [dict(graph="g", seed=seed, method=without_label, ate_rmse=1.0, **extra),
                dict(graph="g", seed=seed, method=with_label, ate_rmse=r, **extra)]
    return rows(out)


def test_c3_c4_paired_rules():
    w, wo = claims.C3_WITH, claims.C3_WITHOUT
    assert claims.judge_c3(paired(w, wo, [0.5] * 5)).verdict == "supported"
    assert claims.judge_c3(paired(w, wo, [0.5, 0.5, 0.5, 1.2, 1.2])).verdict == "mixed"
    assert claims.judge_c3(paired(w, wo, [0.95] * 5)).verdict == "mixed"  # median 0.95
    assert claims.judge_c3(paired(w, wo, [1.1, 1.1, 0.5, 0.5])).verdict == "not supported"
    w, wo = claims.C4_WITH, claims.C4_WITHOUT
    no_outliers = paired(w, wo, [0.1] * 4, **{"graph.outliers": 0.0})
    assert claims.judge_c4(no_outliers).verdict == "no data"  # only graphs with outliers count
    assert claims.judge_c4(paired(w, wo, [0.1] * 4, **{"graph.outliers": 0.1})).verdict \
        == "supported"


def test_c5_rule():
    def c5(j, one):
        return rows([dict(graph=g, seed=0, method=m, scale_error=v) for g in ("a", "b")
                     for m, v in (("linear-paper", j), ("linear-rho1", one))])

    assert claims.judge_c5(c5(0.01, 0.5)).verdict == "supported"
    assert claims.judge_c5(c5(0.2, 0.5)).verdict == "mixed"
    assert claims.judge_c5(c5(0.6, 0.5)).verdict == "not supported"


def test_c1_judges_the_first_call_when_the_trials_were_timed():
    frame = c1_rows(2.0, 3.0, 0.1)  # by total_s: not supported
    frame["time.first_s"] = frame["method"].map({"gtsam-lm": 1.0, "linear-best": 0.5,
                                                 "linear-paper": 0.2})
    assert claims.judge_c1(frame).verdict == "supported"


def test_time_captions_say_what_was_timed():
    from reports.data import timing_note
    from reports.sections.common import time_column

    untimed = pd.DataFrame({"total_s": [0.1, 0.2]})
    assert timing_note(untimed) == ("untimed run: times are single in-process calls, "
                                    "not evidence")
    assert time_column(untimed).title == "time [ms]"
    older = untimed.assign(timing=[True, True])  # timed results before the protocol
    assert timing_note(older).startswith("timed before the warm-up protocol")
    timed = untimed.assign(**{"time.first_s": [0.1, 0.2], "time.repeats": [5, 5]})
    note = timing_note(timed)
    assert note.startswith("time: first call on the graph after a warm-up on another graph")
    assert "median of 5 repeats beside" in note and time_column(timed).title == "first call [ms]"
    mixed = timed.assign(**{"time.first_s": [0.1, None]})
    assert "1 timed trials" in timing_note(mixed) and "untimed" in timing_note(mixed)
