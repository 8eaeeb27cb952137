"""The paper's claims C1-C5 as hypotheses with verdicts computed by stated rules.

Each `judge_cN(rows)` takes the rows of its `reproduce` part (`reports.sections.reproduce.PARTS`
pairs each part name with its judge) and returns a `Claim` judged at two levels: `paper` (the
paper's method, preset linear-paper) and `improved` (our preset, linear-best). A level is a
statement on an interval (`reports.stats`): a median with its 95 % percentile-bootstrap
interval over (graph, seed) pairs, or a slope with its t-interval, read against a threshold;
each level also says whether its verdict survives leaving out any one seed. A level whose
methods are not in the rows is "no data" with a note naming what is missing: the paper is
never credited with linear-best's numbers. Thresholds are module constants so the rules in the
report and the code are the same.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np
import pandas as pd

from reports.data import with_shown_figures
from reports.stats import (
    CONFIDENCE,
    Interval,
    Verdict,
    above_threshold,
    below_threshold,
    median_interval,
    slope_interval,
    survives_leave_one_out,
)

VERDICTS: tuple[Verdict, ...] = ("supported", "not supported", "inconclusive", "no data")

#: The two levels every claim is judged at, and the preset (method) each stands for
LEVELS = {"paper": "linear-paper", "improved": "linear-best"}
#: C1: the median time ratio linear / LM must be below this
C1_TIME_RATIO = 1.0
#: C1: the median ATE ratio linear / LM must be below this ("comparable accuracy")
C1_ACCURACY_FACTOR = 1.5
#: C2: the EKF's cost "grows rapidly" when its log-log time slope is at least this ...
C2_MIN_SLOPE = 1.5
#: ... and exceeds every other method's slope by at least this
C2_MIN_MARGIN = 0.5
#: C3, C4: the median paired ATE ratio (with / without) must be below this
PAIRED_MEDIAN_RATIO = 0.9
#: C5: J must bring the median scale error below this (5 %)
C5_MAX_SCALE_ERROR = 0.05

_CI = f"{CONFIDENCE:.0%}"


@dataclass(frozen=True)
class Level:
    """One claim judged for one preset."""

    verdict: Verdict
    preset: str
    """The method (preset) this level judges."""
    n_pairs: int
    """Pairs (or trials, for C2 and C5) the statistic rests on."""
    statistic: float
    """The rule's statistic (a median ratio, a slope, a median scale error)."""
    ci_low: float
    ci_high: float
    threshold: float
    survives_leave_one_out: bool | None
    """Same verdict with any one seed left out (None: nothing to leave out)."""
    note: str = ""
    """Why there is no verdict, or what else the verdict rests on."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Claim-specific detail: C1 `accuracy`, C2 `slopes`, C4 `policies`, C5 `graphs`."""

    def to_json(self) -> dict[str, Any]:
        """Strict-JSON fields (NaN as null)."""
        out: dict[str, Any] = {
            "verdict": self.verdict, "preset": self.preset, "n_pairs": self.n_pairs,
            "statistic": _finite(self.statistic), "ci_low": _finite(self.ci_low),
            "ci_high": _finite(self.ci_high), "threshold": _finite(self.threshold),
            "survives_leave_one_out": self.survives_leave_one_out, "note": self.note}
        out.update(_json_safe(self.extra))
        return out


@dataclass(frozen=True)
class Claim:
    """One hypothesis and its verdict at each level."""

    key: str
    """C1 ... C5."""
    hypothesis: str
    """The paper's claim, as a testable statement."""
    rule: str
    """How the verdict follows from the data, in one sentence (per level)."""
    levels: dict[str, Level]
    """`paper` and `improved`."""
    evidence: str = ""
    """Context beside the rule (not part of it), in one line."""
    figures: list[str] = field(default_factory=list)
    """Report-relative paths of the figure(s) and table(s) behind it."""
    variant: str = ""
    """The results' variant (`quick`: a smoke test, not evidence)."""

    def to_json(self) -> dict[str, Any]:
        return {**{name: level.to_json() for name, level in self.levels.items()},
                "hypothesis": self.hypothesis, "rule": self.rule, "evidence": self.evidence,
                "figures": list(self.figures), "variant": self.variant}


def _finite(value: float) -> float | None:
    return float(value) if value is not None and math.isfinite(value) else None


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return _finite(float(value))
    return value


def _ok(rows: pd.DataFrame) -> pd.DataFrame:
    return rows[rows["status"] != "failed"] if "status" in rows else rows


def _preset(rows: pd.DataFrame) -> pd.Series:
    """Each row's preset: `method_name` (the registry name behind a label) where known."""
    if "method_name" in rows:
        return rows["method_name"].fillna(rows["method_base"])
    return rows["method_base"] if "method_base" in rows else rows["method"]


def _trials_of(rows: pd.DataFrame, label: str, preset: str | None) -> pd.DataFrame:
    sel = rows[rows["method"] == label]
    return sel if preset is None else sel[_preset(sel) == preset]


def no_data(preset: str, note: str, threshold: float = float("nan"), **extra: Any) -> Level:
    """A level without the methods or values its rule needs."""
    nan = float("nan")
    return Level("no data", preset, 0, nan, nan, nan, threshold, None, note, dict(extra))


def _missing(rows: pd.DataFrame, needs: list[tuple[str, str | None]]) -> str:
    """'' when every (label, preset) has trials, else a note naming the missing ones."""
    gone = [f"`{label}`" + (f" (preset {preset})" if preset and preset != label else "")
            for label, preset in needs if _trials_of(rows, label, preset).empty]
    return "no trials of " + ", ".join(gone) + " in the part" if gone else ""


def _level(interval: Interval, verdict: Verdict, preset: str, threshold: float, note: str = "",
           **extra: Any) -> Level:
    return Level(verdict, preset, interval.n, interval.statistic, interval.low, interval.high,
                 threshold, None, note, dict(extra))


def with_leave_one_out(rows: pd.DataFrame, judge: Callable[[pd.DataFrame], Level]) -> Level:
    """`judge(rows)` with `survives_leave_one_out` filled in by re-judging without each seed."""
    level = judge(rows)
    seeds = list(rows["seed"]) if "seed" in rows else []
    survives = survives_leave_one_out(
        seeds, level.verdict, lambda s: judge(rows[rows["seed"] != s]).verdict)
    return Level(level.verdict, level.preset, level.n_pairs, level.statistic, level.ci_low,
                 level.ci_high, level.threshold, survives, level.note, level.extra)


def paired_ratios(rows: pd.DataFrame, with_label: str, without_label: str,
                  col: str = "ate_rmse", keys: tuple[str, ...] = ("graph", "seed"),
                  with_preset: str | None = None,
                  without_preset: str | None = None) -> pd.Series:
    """col(with) / col(without) for every (graph, seed) where both methods have a value (each
    method's trials restricted to its preset when one is given)."""
    ok = _ok(rows)
    a = _trials_of(ok, with_label, with_preset).set_index(list(keys))[col]
    b = _trials_of(ok, without_label, without_preset).set_index(list(keys))[col]
    joined = pd.concat([pd.to_numeric(a, errors="coerce").rename("a"),
                        pd.to_numeric(b, errors="coerce").rename("b")], axis=1).dropna()
    joined = joined[joined["b"] > 0]
    return (joined["a"] / joined["b"]).astype(float)


def summary(level: Level, what: str = "median") -> str:
    """One level in a few words: verdict, n, statistic [interval], leave-one-out."""
    if level.verdict == "no data":
        return f"{level.preset}: no data ({level.note})" if level.note else \
            f"{level.preset}: no data"
    loo = {True: "survives", False: "does not survive", None: "n/a"}[level.survives_leave_one_out]
    return (f"{level.preset}: {level.verdict}, n {level.n_pairs}, {what} "
            f"{interval_text(level.statistic, level.ci_low, level.ci_high)} against "
            f"{level.threshold:.3g}, leave-one-seed-out {loo}"
            + (f" ({level.note})" if level.note else ""))


def interval_text(statistic: float | None, low: float | None, high: float | None) -> str:
    """'0.21 [0.15, 0.3]' ('—' for a missing statistic, '[—]' for a missing interval)."""
    def fmt(v: float | None) -> str:
        return "—" if v is None or not math.isfinite(v) else f"{v:.3g}"

    if statistic is None or not math.isfinite(statistic):
        return "—"
    if low is None or high is None or not (math.isfinite(low) and math.isfinite(high)):
        return f"{fmt(statistic)} [—]"
    return f"{fmt(statistic)} [{fmt(low)}, {fmt(high)}]"


def _interval_rule(what: str) -> str:
    return (f"{what}; supported when the {_CI} bootstrap interval of the median lies below the "
            "threshold, not supported when it lies above it, inconclusive otherwise or with "
            "fewer than 2 pairs")


C1_HYPOTHESIS = ("The linear back-end is faster than nonlinear optimisation (GTSAM LM), at "
                 "comparable accuracy.")
C1_RULE = _interval_rule(
    "Per (graph, seed), time ratio = time(preset) / time(gtsam-lm) (setup + solve: the first "
    "call after a warm-up, time.first_s, or total_s untimed) and ATE ratio = ATE(preset) / "
    f"ATE(gtsam-lm) against the truth, pooled over graphs; thresholds {C1_TIME_RATIO} for time "
    f"and {C1_ACCURACY_FACTOR} for ATE, and the claim needs both (not supported when either "
    "lies above)")


def _combine(*verdicts: Verdict) -> Verdict:
    """All supported: supported; any not supported: not supported; any no data: no data."""
    if "no data" in verdicts:
        return "no data"
    if all(v == "supported" for v in verdicts):
        return "supported"
    return "not supported" if "not supported" in verdicts else "inconclusive"


def _c1_level(rows: pd.DataFrame, preset: str) -> Level:
    missing = _missing(rows, [(preset, preset), ("gtsam-lm", None)])
    if missing:
        return no_data(preset, missing, C1_TIME_RATIO)
    time = median_interval(paired_ratios(rows, preset, "gtsam-lm", "time_s", with_preset=preset))
    ate = median_interval(paired_ratios(rows, preset, "gtsam-lm", "ate_rmse",
                                        with_preset=preset))
    if time.n == 0 or ate.n == 0:
        return no_data(preset, "no (graph, seed) where both it and gtsam-lm have a value",
                       C1_TIME_RATIO)
    verdict = _combine(below_threshold(time, C1_TIME_RATIO),
                       below_threshold(ate, C1_ACCURACY_FACTOR))
    accuracy = {"verdict": below_threshold(ate, C1_ACCURACY_FACTOR), "n_pairs": ate.n,
                "statistic": ate.statistic, "ci_low": ate.low, "ci_high": ate.high,
                "threshold": C1_ACCURACY_FACTOR}
    note = f"ATE ratio {interval_text(ate.statistic, ate.low, ate.high)}"
    return _level(time, verdict, preset, C1_TIME_RATIO, note, accuracy=accuracy)


def judge_c1(rows: pd.DataFrame) -> Claim:
    ok = with_shown_figures(_ok(rows))
    levels = {name: with_leave_one_out(ok, partial(_c1_level, preset=preset))
              for name, preset in LEVELS.items()}
    return Claim("C1", C1_HYPOTHESIS, C1_RULE, levels, "statistic: median time ratio")


C2_HYPOTHESIS = "The EKF's cost grows rapidly with the map (time and memory against poses)."
C2_RULE = (
    "Least-squares slope of log(time: time.first_s, or total_s untimed) on log(poses) over the "
    f"trials of each method, with its {_CI} t-interval; threshold = the larger of "
    f"{C2_MIN_SLOPE} and the steepest other method's slope + {C2_MIN_MARGIN} (other methods: the "
    "level's preset and the non-linear solvers); supported when the EKF's interval lies above "
    "the threshold, not supported when it lies below, inconclusive otherwise or with fewer "
    "than 3 trials"
)


def slopes(rows: pd.DataFrame, col: str) -> dict[str, float]:
    """Log-log slope of the per-size median of `col` for each method base."""
    from reports.figures import fit_slope

    out = {}
    for base, group in _ok(rows).groupby("method_base", sort=False):
        med = group.groupby("poses")[col].median().dropna()
        out[str(base)] = fit_slope(med.index.to_numpy(dtype=float), med.to_numpy(dtype=float))
    return out


def _trial_slope(rows: pd.DataFrame, col: str) -> Interval:
    return slope_interval(pd.to_numeric(rows["poses"], errors="coerce"),
                          pd.to_numeric(rows[col], errors="coerce"))


def _c2_level(rows: pd.DataFrame, preset: str) -> Level:
    other_linear = {p for p in LEVELS.values() if p != preset}
    missing = _missing(rows, [("ekf", None), (preset, preset)])
    if missing:
        return no_data(preset, missing)
    presets = _preset(rows)
    ekf = _trial_slope(rows[rows["method"] == "ekf"], "time_s")
    others = {str(m): _trial_slope(g, "time_s").statistic
              for m, g in rows[(rows["method"] != "ekf") & ~presets.isin(other_linear)
                               ].groupby("method", sort=False)}
    others = {m: s for m, s in others.items() if np.isfinite(s)}
    if not np.isfinite(ekf.statistic) or preset not in others:
        return no_data(preset, "need the EKF and the preset at two or more sizes")
    steepest = max(others, key=lambda m: others[m])
    threshold = max(C2_MIN_SLOPE, others[steepest] + C2_MIN_MARGIN)
    slopes_all = {"ekf": ekf.statistic, **others}
    return _level(ekf, above_threshold(ekf, threshold), preset, threshold,
                  f"steepest other: {steepest} {others[steepest]:.2f}", slopes=slopes_all)


def judge_c2(rows: pd.DataFrame) -> Claim:
    ok = with_shown_figures(_ok(rows))
    levels = {name: with_leave_one_out(ok, partial(_c2_level, preset=preset))
              for name, preset in LEVELS.items()}
    mem = {k: v for k, v in slopes(ok, "memory_mb").items() if np.isfinite(v)}
    ev = "statistic: the EKF's time slope"
    if mem:
        ev += "; memory slopes (per-size medians) " + ", ".join(f"{k} {v:.2f}"
                                                                for k, v in mem.items())
    return Claim("C2", C2_HYPOTHESIS, C2_RULE, levels, ev)


def _paired_level(rows: pd.DataFrame, preset: str, with_label: str,
                  without_label: str) -> Level:
    missing = _missing(rows, [(with_label, preset), (without_label, preset)])
    if missing:
        return no_data(preset, missing, PAIRED_MEDIAN_RATIO)
    r = median_interval(paired_ratios(rows, with_label, without_label, with_preset=preset,
                                      without_preset=preset))
    if r.n == 0:
        return no_data(preset, "no (graph, seed) with both methods", PAIRED_MEDIAN_RATIO)
    return _level(r, below_threshold(r, PAIRED_MEDIAN_RATIO), preset, PAIRED_MEDIAN_RATIO,
                  f"{with_label} / {without_label}")


def _paired_rule(with_what: str, without_what: str) -> str:
    return _interval_rule(
        f"Per (graph, seed), ratio = ATE({with_what}) / ATE({without_what}) against the truth; "
        f"threshold {PAIRED_MEDIAN_RATIO}")


C3_HYPOTHESIS = "GPS cross-node triangles improve the global shape of large maps."
#: method labels per level: (with GPS triangles, without GPS)
C3_METHODS = {"paper": ("linear-paper-gps", "linear-paper-nogps"),
              "improved": ("linear-gps", "linear-nogps")}
C3_WITH, C3_WITHOUT = C3_METHODS["improved"]
C3_RULE = _paired_rule("preset with GPS triangles", "the same without GPS") + (
    f"; methods {', '.join(f'{w} / {wo}' for w, wo in C3_METHODS.values())}")


def _judge_paired(rows: pd.DataFrame, methods: dict[str, tuple[str, str]]) -> dict[str, Level]:
    return {name: with_leave_one_out(rows, partial(_paired_level, preset=LEVELS[name],
                                                     with_label=methods[name][0],
                                                     without_label=methods[name][1]))
            for name in methods}


def judge_c3(rows: pd.DataFrame) -> Claim:
    ok = _ok(rows)
    levels = _judge_paired(ok, C3_METHODS)
    absolute = paired_ratios(ok, "linear-gps-absolute", C3_WITHOUT)
    ev = ""
    if len(absolute):  # context, not part of the rule
        ev = (f"beside, absolute GPS equations (beyond the paper): median ratio "
              f"{float(absolute.median()):.3g} over {len(absolute)} pairs")
    return Claim("C3", C3_HYPOTHESIS, C3_RULE, levels, ev)


C4_HYPOTHESIS = "Outlier removal protects the least-squares solve from false loop closures."
#: method labels per level: (with outlier removal, without)
C4_METHODS = {"paper": ("linear-paper-removal", "linear-paper-plain"),
              "improved": ("linear-removal", "linear-plain")}
C4_WITH, C4_WITHOUT = C4_METHODS["improved"]
C4_POLICY = "graph.outlier_policy"
C4_RULE = _paired_rule("preset with outlier removal", "the same without") + (
    ", graphs with injected outliers only, over all policies and per policy; methods "
    f"{', '.join(f'{w} / {wo}' for w, wo in C4_METHODS.values())}")


def judge_c4(rows: pd.DataFrame) -> Claim:
    ok = _ok(rows)
    if "graph.outliers" in ok:
        ok = ok[pd.to_numeric(ok["graph.outliers"], errors="coerce").fillna(0) > 0]
    else:
        ok = ok.iloc[:0]
    levels = _judge_paired(ok, C4_METHODS)
    policy = (ok[C4_POLICY].astype(object).where(ok[C4_POLICY].notna(), "unspecified")
              if C4_POLICY in ok else pd.Series("unspecified", index=ok.index, dtype=object))
    for name, level in levels.items():
        per_policy = {str(p): _judge_paired(group, {name: C4_METHODS[name]})[name].to_json()
                      for p, group in ok.groupby(policy, sort=False)}
        levels[name] = Level(level.verdict, level.preset, level.n_pairs, level.statistic,
                             level.ci_low, level.ci_high, level.threshold,
                             level.survives_leave_one_out, level.note,
                             {**level.extra, "policies": per_policy})
    return Claim("C4", C4_HYPOTHESIS, C4_RULE, levels)


C5_HYPOTHESIS = "The quartic J recovers the map scale (against rho fixed at 1)."
#: method labels per level: (rho from J, the rho = 1 control: scale_terms = none)
C5_METHODS = {"paper": ("linear-paper", "linear-rho1"),
              "improved": ("linear-best", "linear-best-rho1")}
C5_RULE = (
    f"Per graph, the median over seeds of the Sim(2) scale error |s - 1| of the preset with rho "
    f"from J, with its {_CI} bootstrap interval; supported when the interval lies below "
    f"{C5_MAX_SCALE_ERROR:.0%} on every graph, not supported when it lies above on more than "
    "half of the graphs, inconclusive otherwise (a graph with fewer than 2 seeds is "
    "inconclusive); the statistic is the worst graph's, and the rho = 1 control (methods "
    f"{', '.join(f'{j} / {one}' for j, one in C5_METHODS.values())}) is reported beside"
)


def _c5_level(rows: pd.DataFrame, preset: str, j_label: str, control_label: str) -> Level:
    missing = _missing(rows, [(j_label, preset)])
    if missing:
        return no_data(preset, missing, C5_MAX_SCALE_ERROR)
    graphs: dict[str, dict[str, Any]] = {}
    intervals: dict[str, Interval] = {}
    for g, sel in rows.groupby("graph", sort=False):
        j = pd.to_numeric(_trials_of(sel, j_label, preset)["scale_error"], errors="coerce")
        one = pd.to_numeric(_trials_of(sel, control_label, preset)["scale_error"],
                            errors="coerce").dropna()
        iv = median_interval(j)
        if iv.n == 0:
            continue
        intervals[str(g)] = iv
        graphs[str(g)] = {"verdict": below_threshold(iv, C5_MAX_SCALE_ERROR), "n_pairs": iv.n,
                          "statistic": iv.statistic, "ci_low": iv.low, "ci_high": iv.high,
                          "control": float(one.median()) if len(one) else float("nan")}
    if not intervals:
        return no_data(preset, "no scale error of J", C5_MAX_SCALE_ERROR)
    per_graph = [g["verdict"] for g in graphs.values()]
    verdict: Verdict = ("supported" if all(v == "supported" for v in per_graph) else
                        "not supported" if per_graph.count("not supported") > len(per_graph) / 2
                        else "inconclusive")
    worst = max(intervals, key=lambda g: intervals[g].statistic)
    n = sum(iv.n for iv in intervals.values())
    w = intervals[worst]
    control = ", ".join(f"{g} {v['control']:.3g}" for g, v in graphs.items()
                        if math.isfinite(v["control"]))
    note = f"worst graph {worst}" + (f"; rho = 1 control medians: {control}" if control else
                                     f"; no {control_label} control")
    return Level(verdict, preset, n, w.statistic, w.low, w.high, C5_MAX_SCALE_ERROR, None, note,
                 {"graphs": graphs})


def judge_c5(rows: pd.DataFrame) -> Claim:
    ok = _ok(rows)
    levels = {name: with_leave_one_out(ok, partial(_c5_level, preset=preset,
                                                   j_label=C5_METHODS[name][0],
                                                   control_label=C5_METHODS[name][1]))
              for name, preset in LEVELS.items()}
    return Claim("C5", C5_HYPOTHESIS, C5_RULE, levels)


def claim_block(claim: Claim) -> str:
    """The claim's paragraph in its subsection: hypothesis, rule, and each level's verdict."""
    verdicts = "\n".join(f"- **{name}: {level.verdict}.** {summary(level)}"
                         for name, level in claim.levels.items())
    return (f"**Hypothesis.** {claim.hypothesis}\n\n**Rule.** {claim.rule}.\n\n{verdicts}"
            + (f"\n\n{claim.evidence}." if claim.evidence else ""))


def claims_json(claims: list[Claim]) -> dict[str, dict[str, Any]]:
    """`{"C1": {"paper": {...}, "improved": {...}, ...}, ...}`: strict JSON (NaN as null); a key
    judged twice (several reproduce results) gets its position as a suffix."""
    out: dict[str, dict[str, Any]] = {}
    for c in claims:
        key = c.key if c.key not in out else f"{c.key}#{len(out) + 1}"
        out[key] = c.to_json()
    return out
