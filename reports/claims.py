"""The paper's claims C1-C5 as hypotheses with verdicts computed by stated rules.

Each `judge_cN(rows)` takes the rows of its `reproduce` part (`reports.sections.reproduce.PARTS`
pairs each part name with its judge) and returns a `Claim`: the
hypothesis, the rule (stated in full, so a reader can recompute the verdict from the table),
the verdict and the evidence in one line. A part without usable rows gets the verdict
"no data", never a guess. Thresholds are module constants so the rules in the report and the
code are the same.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pandas as pd

from reports.data import with_shown_figures

Verdict = Literal["supported", "not supported", "mixed", "no data"]

#: C1: linear-best counts as "as accurate" when its median ATE is at most this times LM's
C1_ACCURACY_FACTOR = 1.5
#: C2: the EKF's cost "grows rapidly" when its log-log time slope is at least this ...
C2_MIN_SLOPE = 1.5
#: ... and exceeds every other method's slope by at least this
C2_MIN_MARGIN = 0.5
#: C3, C4: share of paired trials that must improve for "supported" (at most 0.5: "not")
PAIRED_SUPPORT = 0.8
#: C3, C4: the median paired ATE ratio (with / without) must also be below this
PAIRED_MEDIAN_RATIO = 0.9
#: C5: J must bring the median scale error below this (5 %)
C5_MAX_SCALE_ERROR = 0.05


@dataclass(frozen=True)
class Claim:
    """One hypothesis and its verdict."""

    key: str
    """C1 ... C5."""
    hypothesis: str
    """The paper's claim, as a testable statement."""
    rule: str
    """How the verdict follows from the data."""
    verdict: Verdict
    """supported, not supported, mixed, or no data."""
    evidence: str
    """The figures the verdict rests on, in one line."""
    figures: list[str] = field(default_factory=list)
    """Report-relative paths of the figure(s) and table(s) behind it."""


def _ok(rows: pd.DataFrame) -> pd.DataFrame:
    return rows[rows["status"] != "failed"] if "status" in rows else rows


def _median(rows: pd.DataFrame, graph: str, method_base: str, col: str) -> float:
    sel = rows[(rows["graph"] == graph) & (rows["method_base"] == method_base)]
    v = pd.to_numeric(sel[col], errors="coerce").dropna()
    return float(v.median()) if len(v) else float("nan")


C1_HYPOTHESIS = ("The linear back-end is faster than nonlinear optimisation (GTSAM LM), at "
                 "comparable accuracy.")
C1_RULE = (
    "Per graph, medians over seeds of time (setup + solve of the first call on the graph after "
    "a warm-up on another graph, time.first_s; total_s for an untimed run, which is no "
    "evidence) and ATE against the truth. "
    f"Supported: linear-best is faster than gtsam-lm and its ATE is at most {C1_ACCURACY_FACTOR}x "
    "LM's on every graph. Not supported: neither linear-best nor linear-paper is faster than "
    "gtsam-lm on any graph. Mixed: anything between (e.g. only the paper preset is faster, at "
    "worse accuracy, or only on some graphs)."
)


def judge_c1(rows: pd.DataFrame) -> Claim:
    ok = with_shown_figures(_ok(rows))
    graphs = list(dict.fromkeys(ok["graph"]))
    best_wins, any_fast, parts = 0, 0, []
    usable = 0
    for g in graphs:
        t_lm, a_lm = (_median(ok, g, "gtsam-lm", "time_s"),
                      _median(ok, g, "gtsam-lm", "ate_rmse"))
        t_b, a_b = (_median(ok, g, "linear-best", "time_s"),
                    _median(ok, g, "linear-best", "ate_rmse"))
        t_p, a_p = (_median(ok, g, "linear-paper", "time_s"),
                    _median(ok, g, "linear-paper", "ate_rmse"))
        if not (np.isfinite(t_lm) and (np.isfinite(t_b) or np.isfinite(t_p))):
            continue
        usable += 1
        fast_b = np.isfinite(t_b) and t_b < t_lm
        acc_b = np.isfinite(a_b) and a_b <= C1_ACCURACY_FACTOR * a_lm
        best_wins += bool(fast_b and acc_b)
        any_fast += bool(fast_b or (np.isfinite(t_p) and t_p < t_lm))
        parts.append(f"{g}: time/LM best {t_b / t_lm:.2f}, paper {t_p / t_lm:.2f}; "
                     f"ATE/LM best {a_b / a_lm:.2f}, paper {a_p / a_lm:.3g}")
    if usable == 0:
        return Claim("C1", C1_HYPOTHESIS, C1_RULE, "no data", "no graph with both methods")
    verdict: Verdict = ("supported" if best_wins == usable else
                        "not supported" if any_fast == 0 else "mixed")
    return Claim("C1", C1_HYPOTHESIS, C1_RULE, verdict, "; ".join(parts))


C2_HYPOTHESIS = "The EKF's cost grows rapidly with the map (time and memory against poses)."
C2_RULE = (
    "Least-squares slope of log(median time: time.first_s, or total_s untimed) on log(poses) "
    "per method. Supported: the "
    f"EKF's slope is at least {C2_MIN_SLOPE} and exceeds every other method's by at least "
    f"{C2_MIN_MARGIN}. Not supported: the EKF's slope is not above every other method's. "
    "Mixed: between. Peak memory slopes are reported beside."
)


def slopes(rows: pd.DataFrame, col: str) -> dict[str, float]:
    """Log-log slope of the per-size median of `col` for each method base."""
    from reports.figures import fit_slope

    out = {}
    for base, group in _ok(rows).groupby("method_base", sort=False):
        med = group.groupby("poses")[col].median().dropna()
        out[str(base)] = fit_slope(med.index.to_numpy(dtype=float), med.to_numpy(dtype=float))
    return out


def judge_c2(rows: pd.DataFrame) -> Claim:
    rows = with_shown_figures(rows)
    time_slopes = slopes(rows, "time_s")
    mem = slopes(rows, "memory_mb")
    ekf = time_slopes.get("ekf", float("nan"))
    others = [v for k, v in time_slopes.items() if k != "ekf" and np.isfinite(v)]
    if not np.isfinite(ekf) or not others:
        return Claim("C2", C2_HYPOTHESIS, C2_RULE, "no data", "need the EKF and another method "
                     "at two or more sizes")
    top = max(others)
    verdict: Verdict = ("supported" if ekf >= C2_MIN_SLOPE and ekf - top >= C2_MIN_MARGIN else
                        "not supported" if ekf <= top else "mixed")
    ev = "time slopes " + ", ".join(f"{k} {v:.2f}" for k, v in time_slopes.items())
    mem = {k: v for k, v in mem.items() if np.isfinite(v)}
    if mem:
        ev += "; memory slopes " + ", ".join(f"{k} {v:.2f}" for k, v in mem.items())
    return Claim("C2", C2_HYPOTHESIS, C2_RULE, verdict, ev)


def paired_ratios(rows: pd.DataFrame, with_label: str, without_label: str,
                  col: str = "ate_rmse", keys: tuple[str, ...] = ("graph", "seed")) -> pd.Series:
    """col(with) / col(without) for every (graph, seed) where both methods have a value."""
    ok = _ok(rows)
    a = ok[ok["method"] == with_label].set_index(list(keys))[col]
    b = ok[ok["method"] == without_label].set_index(list(keys))[col]
    joined = pd.concat([a.rename("a"), b.rename("b")], axis=1).dropna()
    joined = joined[joined["b"] > 0]
    return (joined["a"] / joined["b"]).astype(float)


def _paired_verdict(ratios: pd.Series) -> Verdict:
    if ratios.empty:
        return "no data"
    share = float((ratios < 1).mean())
    if share >= PAIRED_SUPPORT and float(ratios.median()) < PAIRED_MEDIAN_RATIO:
        return "supported"
    return "not supported" if share <= 0.5 else "mixed"


def _paired_rule(what: str, with_label: str, without_label: str) -> str:
    return (
        f"Paired by (graph, seed): ratio = ATE({with_label}) / ATE({without_label}), ATE against "
        f"the truth. Supported: the ratio is below 1 in at least {PAIRED_SUPPORT:.0%} of pairs "
        f"and its median is below {PAIRED_MEDIAN_RATIO}. Not supported: below 1 in at most half "
        f"of the pairs. Mixed: between. ({what})"
    )


C3_HYPOTHESIS = "GPS cross-node triangles improve the global shape of large maps."
C3_WITH, C3_WITHOUT = "linear-gps", "linear-nogps"


def judge_c3(rows: pd.DataFrame) -> Claim:
    rule = _paired_rule("linear-best with GPS triangles against the same without GPS",
                        C3_WITH, C3_WITHOUT)
    r = paired_ratios(rows, C3_WITH, C3_WITHOUT)
    ev = (f"{len(r)} pairs; ratio < 1 in {float((r < 1).mean()):.0%}, median ratio "
          f"{float(r.median()):.3g}" if len(r) else "no pairs")
    absolute = paired_ratios(rows, "linear-gps-absolute", C3_WITHOUT)
    if len(absolute):  # context, not part of the rule
        ev += (f" (beside, absolute GPS equations, beyond the paper: median ratio "
               f"{float(absolute.median()):.3g})")
    return Claim("C3", C3_HYPOTHESIS, rule, _paired_verdict(r), ev)


C4_HYPOTHESIS = "Outlier removal protects the least-squares solve from false loop closures."
C4_WITH, C4_WITHOUT = "linear-removal", "linear-plain"


def judge_c4(rows: pd.DataFrame) -> Claim:
    rule = _paired_rule("linear-best with outlier removal against without, graphs with "
                        "injected outliers only", C4_WITH, C4_WITHOUT)
    with_outliers = rows
    if "graph.outliers" in rows:
        ratio = pd.to_numeric(rows["graph.outliers"], errors="coerce").fillna(0)
        with_outliers = rows[ratio > 0]
    r = paired_ratios(with_outliers, C4_WITH, C4_WITHOUT)
    ev = (f"{len(r)} pairs; ratio < 1 in {float((r < 1).mean()):.0%}, median ratio "
          f"{float(r.median()):.3g}" if len(r) else "no pairs")
    return Claim("C4", C4_HYPOTHESIS, rule, _paired_verdict(r), ev)


C5_HYPOTHESIS = "The quartic J recovers the map scale (against rho fixed at 1)."
C5_RULE = (
    "Per graph, median over seeds of the Sim(2) scale error |s - 1| of linear-paper (rho from J) "
    "and of linear-rho1 (scale_terms = none, rho = 1). Supported: J's median is below rho = 1's "
    f"and below {C5_MAX_SCALE_ERROR:.0%} on every graph. Not supported: J's median is not below "
    "rho = 1's on any graph. Mixed: between."
)


def judge_c5(rows: pd.DataFrame) -> Claim:
    ok = _ok(rows)
    graphs = list(dict.fromkeys(ok["graph"]))
    better, good, usable, parts = 0, 0, 0, []
    for g in graphs:
        sel = ok[ok["graph"] == g]
        j = pd.to_numeric(sel[sel["method"] == "linear-paper"]["scale_error"], errors="coerce")
        one = pd.to_numeric(sel[sel["method"] == "linear-rho1"]["scale_error"], errors="coerce")
        if j.dropna().empty or one.dropna().empty:
            continue
        usable += 1
        mj, m1 = float(j.median()), float(one.median())
        better += mj < m1
        good += mj < m1 and mj < C5_MAX_SCALE_ERROR
        parts.append(f"{g}: scale error J {mj:.3g}, rho=1 {m1:.3g}")
    if usable == 0:
        return Claim("C5", C5_HYPOTHESIS, C5_RULE, "no data", "no graph with both variants")
    verdict: Verdict = ("supported" if good == usable else
                        "not supported" if better == 0 else "mixed")
    return Claim("C5", C5_HYPOTHESIS, C5_RULE, verdict, "; ".join(parts))

