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
from dataclasses import dataclass, field, replace
from functools import partial
from typing import Any

import numpy as np
import pandas as pd

from reports.data import with_shown_figures
from reports.stats import (
    CONFIDENCE,
    MIN_PAIRS,
    MIN_SLOPE_TRIALS,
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
#: C2: the EKF's memory "grows rapidly" when its log-log memory slope is at least this ...
C2_MIN_MEMORY_SLOPE = 1.5
#: ... and each of its slopes exceeds every other method's by at least this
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
    """Claim-specific detail: C1 `accuracy`, `peer`, `peers`, `choice`, `lago`,
    `time_verdict`; C2 `slopes`, `time_verdict`, `memory`; C4 `policies`; C5 `graphs` (with
    each graph's `control` and `floor`)."""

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
#: C1: the LM pipelines the preset is judged against (labels of the c1 part): LM from its
#: default start (the spanning tree; the odometry chain on generated graphs), LM from LAGO
#: (conditional diagonalisation) and Shonan + LM
C1_PIPELINES = ("gtsam-lm", "gtsam-lm-lago", "shonan+lm")
#: C1: the pipeline a user gets without tuning, always reported beside the chosen one
C1_DEFAULT = "gtsam-lm"
#: C1: LAGO's settings (marginal diagonalisation = the default, conditional), reported beside
C1_LAGO = ("lago", "lago-conditional")
#: C1: on graphs without a truth, the preset's median f/f* must be below this; a peer setting
#: counts as accurate when its median f/f* is at most this
C1_MAX_F_RATIO = 1.01

_C1_PICK = (
    f"the peer is the LM pipeline a user would pick among {', '.join(C1_PIPELINES)}: of those "
    f"that solved every (graph, seed) of the part, the fastest (median first-call time over "
    f"the shared pairs) whose median f/f* is at most {C1_MAX_F_RATIO}, else the one with the "
    f"lowest median f/f* (without f/f*: {C1_DEFAULT}); the default {C1_DEFAULT} and the other "
    f"pipelines are judged the same way beside it, and LAGO ({' / '.join(C1_LAGO)}) is picked "
    "by the same rule and compared beside, outside the verdict")
C1_RULE = _interval_rule(
    "Per (graph, seed), time ratio = time(preset) / time(peer) (setup + solve: the first call "
    "after a warm-up, time.first_s, or total_s untimed), pooled over generated and real graphs; "
    "on generated graphs ATE ratio = ATE(preset) / ATE(peer) against the truth; on graphs "
    "without a truth (real files) the preset's f/f* against the best-known optimum (its ATE "
    f"against the optimum beside); thresholds {C1_TIME_RATIO} for time, {C1_ACCURACY_FACTOR} "
    f"for the ATE ratio and {C1_MAX_F_RATIO} for f/f*, and the claim needs time and every "
    f"accuracy part that has data (not supported when any lies above); {_C1_PICK}")


def _combine(*verdicts: Verdict) -> Verdict:
    """All supported: supported; any not supported: not supported; any no data: no data."""
    if "no data" in verdicts:
        return "no data"
    if all(v == "supported" for v in verdicts):
        return "supported"
    return "not supported" if "not supported" in verdicts else "inconclusive"


def _numeric(rows: pd.DataFrame, col: str) -> pd.Series:
    if col not in rows:
        return pd.Series(np.nan, index=rows.index, dtype="float64")
    return pd.to_numeric(rows[col], errors="coerce").astype("float64")


def _has_truth(rows: pd.DataFrame) -> pd.Series:
    """Which rows were scored against a truth (`reference` "truth"; without the column, those
    with an ATE)."""
    if "reference" in rows:
        return (rows["reference"].astype(object) == "truth").astype(bool)
    return _numeric(rows, "ate_rmse").notna()


def with_accuracy_columns(rows: pd.DataFrame) -> pd.DataFrame:
    """`rows` with `ate_truth` (ATE against the truth, rows that have one) and `ate_optimum`
    (ATE against the best-known optimum: `opt_ate_rmse` beside a truth, else `ate_rmse` of
    rows scored against the optimum) (a copy)."""
    truth = _has_truth(rows)
    ate = _numeric(rows, "ate_rmse")
    reference = (rows["reference"].astype(object) if "reference" in rows
                 else pd.Series(None, index=rows.index, dtype=object))
    out = rows.copy()
    out["ate_truth"] = ate.where(truth)
    out["ate_optimum"] = _numeric(rows, "opt_ate_rmse").fillna(
        ate.where(reference == "optimum"))
    return out


def _interval_json(iv: Interval, verdict: Verdict | None = None,
                   threshold: float = float("nan")) -> dict[str, Any]:
    """An interval as the fields of a level (without a verdict: a figure beside the rule)."""
    out: dict[str, Any] = {"n_pairs": iv.n, "statistic": iv.statistic, "ci_low": iv.low,
                           "ci_high": iv.high}
    if verdict is not None:
        out.update(verdict=verdict, threshold=threshold)
    return out


def best_setting(rows: pd.DataFrame, labels: tuple[str, ...], default: str
                 ) -> tuple[str | None, dict[str, dict[str, Any]]]:
    """The label a user would pick among `labels` (the rule in `C1_RULE`) and, per label
    present, what the pick rests on: complete (solved every (graph, seed) any of them was run
    on), median time over the pairs the complete ones share, median f/f*, accurate."""
    present = [lab for lab in labels if (rows["method"] == lab).any()]
    if not present:
        return None, {}
    ok = with_shown_figures(_ok(rows))
    keys = ["graph", "seed"]
    asked = set(map(tuple, rows[rows["method"].isin(present)][keys].to_numpy().tolist()))
    solved = {lab: set(map(tuple, ok[(ok["method"] == lab) & ok["time_s"].notna()][keys]
                           .to_numpy().tolist())) for lab in present}
    complete = [lab for lab in present if solved[lab] >= asked]
    shared = set.intersection(*(solved[lab] for lab in complete)) if complete else set()
    facts: dict[str, dict[str, Any]] = {}
    for lab in present:
        sel = ok[ok["method"] == lab]
        on_shared = sel[[tuple(k) in shared for k in sel[keys].to_numpy().tolist()]]
        f_ratio = _numeric(sel, "f_ratio").dropna()
        med_f = float(f_ratio.median()) if len(f_ratio) else float("nan")
        facts[lab] = {"complete": lab in complete,
                      "median_time_s": float(on_shared["time_s"].median())
                      if len(on_shared) else float("nan"),
                      "median_f_ratio": med_f,
                      "accurate": bool(med_f <= C1_MAX_F_RATIO)}
    accurate = [lab for lab in complete if facts[lab]["accurate"]]
    if accurate:
        return min(accurate, key=lambda lab: facts[lab]["median_time_s"]), facts
    rated = [lab for lab in complete if math.isfinite(facts[lab]["median_f_ratio"])]
    if rated:
        return min(rated, key=lambda lab: facts[lab]["median_f_ratio"]), facts
    return (default if default in present else (complete or present)[0]), facts


def _c1_level(rows: pd.DataFrame, preset: str, peer: str) -> Level:
    missing = _missing(rows, [(preset, preset), (peer, None)])
    if missing:
        return no_data(preset, missing, C1_TIME_RATIO, peer=peer)
    rows = with_accuracy_columns(rows)
    truth = _has_truth(rows)
    time = median_interval(paired_ratios(rows, preset, peer, "time_s", with_preset=preset))
    ate = median_interval(paired_ratios(rows[truth], preset, peer, "ate_truth",
                                        with_preset=preset))
    mine = _trials_of(rows[~truth], preset, preset)
    f_ratio = median_interval(_numeric(mine, "f_ratio"))
    ate_optimum = median_interval(_numeric(mine, "ate_optimum"))
    if time.n == 0 or ate.n + f_ratio.n == 0:
        return no_data(preset, f"no (graph, seed) where both it and {peer} have a time and an "
                       "accuracy", C1_TIME_RATIO, peer=peer)
    parts = [below_threshold(time, C1_TIME_RATIO)]
    accuracy: dict[str, Any] = {}
    if ate.n:
        parts.append(below_threshold(ate, C1_ACCURACY_FACTOR))
        accuracy["generated"] = _interval_json(ate, parts[-1], C1_ACCURACY_FACTOR)
    if f_ratio.n:
        parts.append(below_threshold(f_ratio, C1_MAX_F_RATIO))
        accuracy["real"] = _interval_json(f_ratio, parts[-1], C1_MAX_F_RATIO)
        accuracy["real_ate_optimum"] = _interval_json(ate_optimum)  # beside, no threshold
    note = f"against {peer}" + "".join(
        f"; {what} {interval_text(iv.statistic, iv.low, iv.high)}"
        for what, iv in (("ATE ratio (generated)", ate), ("f/f* (real)", f_ratio),
                         ("ATE against the optimum (real) [m]", ate_optimum)) if iv.n)
    return _level(time, _combine(*parts), preset, C1_TIME_RATIO, note, accuracy=accuracy,
                  peer=peer, time_verdict=parts[0])


def _beside(level: Level) -> dict[str, Any]:
    """A peer's level as the C1 level's `peers` entry (its own fields, no nested peers)."""
    out = level.to_json()
    out.pop("peers", None)
    return out


def judge_c1(rows: pd.DataFrame) -> Claim:
    ok = with_shown_figures(_ok(rows))
    peer, choice = best_setting(rows, C1_PIPELINES, C1_DEFAULT)
    lago, lago_choice = best_setting(rows, C1_LAGO, C1_LAGO[0])
    levels = {}
    for name, preset in LEVELS.items():
        if peer is None:
            levels[name] = no_data(preset, "no trials of " + ", ".join(
                f"`{p}`" for p in C1_PIPELINES) + " in the part", C1_TIME_RATIO)
            continue
        level = with_leave_one_out(ok, partial(_c1_level, preset=preset, peer=peer))
        others = {p: _beside(with_leave_one_out(ok, partial(_c1_level, preset=preset, peer=p)))
                  for p in C1_PIPELINES if p != peer and choice.get(p)}
        lago_level = (_beside(_c1_level(ok, preset, lago)) if lago is not None else None)
        beside = "; ".join(f"vs {p}: {v['verdict']}, time ratio "
                           f"{interval_text(v['statistic'], v['ci_low'], v['ci_high'])}"
                           for p, v in others.items())
        if lago_level is not None:
            beside += ("; " if beside else "") + (
                f"vs {lago} (LAGO's pick, outside the verdict): time ratio " + interval_text(
                    lago_level["statistic"], lago_level["ci_low"], lago_level["ci_high"]))
        note = level.note + (f" (the rule's pick; default {C1_DEFAULT})"
                             if peer != C1_DEFAULT else " (the rule's pick, also the default)")
        levels[name] = replace(level, note=note + (f"; {beside}" if beside else ""),
                               extra={**level.extra, "peers": others, "choice": choice,
                                      "lago": {"pick": lago, "choice": lago_choice,
                                               "level": lago_level}})
    return Claim("C1", C1_HYPOTHESIS, C1_RULE, levels,
                 "statistic: median time ratio against the chosen LM pipeline")


C2_HYPOTHESIS = "The EKF's cost grows rapidly with the map (time and memory against poses)."
C2_RULE = (
    "Least-squares slopes of log(time: time.first_s, or total_s untimed) and of log(memory: the "
    "first call's peak resident memory above the level just before it, solve_rss_mb) on "
    f"log(poses) over the trials of each method, each with its {_CI} t-interval; per figure, "
    f"threshold = the larger of {C2_MIN_SLOPE} (time) or {C2_MIN_MEMORY_SLOPE} (memory) and the "
    f"steepest other method's slope + {C2_MIN_MARGIN} (other methods: the level's preset and "
    "the non-linear solvers); a figure is supported when the EKF's interval lies above its "
    "threshold, not supported when it lies below, inconclusive otherwise or with fewer than "
    f"{MIN_SLOPE_TRIALS} trials; the claim needs both (not supported when either is; without "
    "memory readings, inconclusive at best)"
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
                          _numeric(rows, col))


def _c2_figure(rows: pd.DataFrame, preset: str, col: str, floor: float
               ) -> tuple[Interval, Verdict, float, str, dict[str, float]]:
    """The EKF's slope of `col`, its verdict, threshold, steepest other method and all slopes
    ("no data" when the EKF or the preset lacks two sizes)."""
    other_linear = {p for p in LEVELS.values() if p != preset}
    ekf = _trial_slope(rows[rows["method"] == "ekf"], col)
    others = {str(m): _trial_slope(g, col).statistic
              for m, g in rows[(rows["method"] != "ekf") & ~_preset(rows).isin(other_linear)
                               ].groupby("method", sort=False)}
    others = {m: s for m, s in others.items() if np.isfinite(s)}
    if not np.isfinite(ekf.statistic) or preset not in others:
        return ekf, "no data", float("nan"), "", {"ekf": ekf.statistic, **others}
    steepest = max(others, key=lambda m: others[m])
    threshold = max(floor, others[steepest] + C2_MIN_MARGIN)
    return (ekf, above_threshold(ekf, threshold), threshold,
            f"{steepest} {others[steepest]:.2f}", {"ekf": ekf.statistic, **others})


def _c2_level(rows: pd.DataFrame, preset: str) -> Level:
    missing = _missing(rows, [("ekf", None), (preset, preset)])
    if missing:
        return no_data(preset, missing)
    ekf, verdict, threshold, steepest, time_slopes = _c2_figure(rows, preset, "time_s",
                                                                C2_MIN_SLOPE)
    if verdict == "no data":
        return no_data(preset, "need the EKF and the preset at two or more sizes")
    mem, mem_verdict, mem_threshold, mem_steepest, mem_slopes = _c2_figure(
        rows, preset, "memory_mb", C2_MIN_MEMORY_SLOPE)
    if mem_verdict == "no data":
        combined: Verdict = "not supported" if verdict == "not supported" else "inconclusive"
        mem_note = "no memory slope of the EKF and the preset (memory readings missing)"
    else:
        combined = _combine(verdict, mem_verdict)
        mem_note = (f"memory slope {interval_text(mem.statistic, mem.low, mem.high)} against "
                    f"{mem_threshold:.3g} ({mem_verdict}; steepest other: {mem_steepest})")
    memory = {**_interval_json(mem, mem_verdict, mem_threshold), "slopes": mem_slopes}
    return _level(ekf, combined, preset, threshold,
                  f"time: {verdict}, steepest other {steepest}; {mem_note}",
                  slopes=time_slopes, time_verdict=verdict, memory=memory)


def judge_c2(rows: pd.DataFrame) -> Claim:
    ok = with_shown_figures(_ok(rows))
    levels = {name: with_leave_one_out(ok, partial(_c2_level, preset=preset))
              for name, preset in LEVELS.items()}
    return Claim("C2", C2_HYPOTHESIS, C2_RULE, levels,
                 "statistic: the EKF's time slope; its memory slope in the note")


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
#: the outlier policies C4 is judged on one by one (each "no data" when the part lacks it)
C4_POLICIES = ("random", "local", "group", "local-group")
C4_RULE = _paired_rule("preset with outlier removal", "the same without") + (
    ", graphs with injected outliers only, over all policies and per policy (each of "
    f"{', '.join(C4_POLICIES)} judged alone: no data when the part lacks it); methods "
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
    names = list(C4_POLICIES) + [str(p) for p in dict.fromkeys(policy)
                                 if str(p) not in C4_POLICIES]
    for name, level in levels.items():
        per_policy = {p: _judge_paired(ok[policy.astype(str) == p], {name: C4_METHODS[name]}
                                       )[name] for p in names}
        note = "; ".join(f"{p}: {lv.verdict}" for p, lv in per_policy.items())
        levels[name] = replace(level, note=(level.note + "; " if level.note else "")
                               + f"per policy {note}",
                               extra={**level.extra,
                                      "policies": {p: lv.to_json()
                                                   for p, lv in per_policy.items()}})
    return Claim("C4", C4_HYPOTHESIS, C4_RULE, levels)


C5_HYPOTHESIS = "The quartic J recovers the map scale (against rho fixed at 1)."
#: method labels per level: (rho from J, the rho = 1 control: scale_terms = none)
C5_METHODS = {"paper": ("linear-paper", "linear-rho1"),
              "improved": ("linear-best", "linear-best-rho1")}
#: C5: the floor beside the verdict: the Sim(2) scale error of the optimum LM reaches (the best
#: Sim(2) scale an estimate of these measurements gets)
C5_FLOOR = "gtsam-lm"
C5_RULE = (
    f"Per graph, the median over seeds of the Sim(2) scale error |s - 1| of the preset with rho "
    f"from J, with its {_CI} bootstrap interval; supported when the interval lies below "
    f"{C5_MAX_SCALE_ERROR:.0%} on every graph, not supported when it lies above on more than "
    f"half of the graphs, inconclusive otherwise (a graph with fewer than {MIN_PAIRS} seeds is "
    "inconclusive); the statistic is the worst graph's, and the rho = 1 control (methods "
    f"{', '.join(f'{j} / {one}' for j, one in C5_METHODS.values())}) and the floor, "
    f"{C5_FLOOR}'s median scale error per graph (the best Sim(2) scale), are reported beside"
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
        floor = pd.to_numeric(_trials_of(sel, C5_FLOOR, None)["scale_error"],
                              errors="coerce").dropna()
        iv = median_interval(j)
        if iv.n == 0:
            continue
        intervals[str(g)] = iv
        graphs[str(g)] = {"verdict": below_threshold(iv, C5_MAX_SCALE_ERROR), "n_pairs": iv.n,
                          "statistic": iv.statistic, "ci_low": iv.low, "ci_high": iv.high,
                          "control": float(one.median()) if len(one) else float("nan"),
                          "floor": float(floor.median()) if len(floor) else float("nan")}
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
    floors = ", ".join(f"{g} {v['floor']:.3g}" for g, v in graphs.items()
                       if math.isfinite(v["floor"]))
    note = (f"worst graph {worst}" + (f"; rho = 1 control medians: {control}" if control else
                                      f"; no {control_label} control")
            + (f"; floor ({C5_FLOOR}) medians: {floors}" if floors else f"; no {C5_FLOOR} floor"))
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
