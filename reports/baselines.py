"""Each baseline's best setting by a stated rule, beside its default (the `baselines` config).

A *knob* is one registered method's settings swept within one part of the results: the labels
of the rows that share a part and a `method_name` (`lago/diagonal=marginal` and
`lago/diagonal=conditional`; `lm-default` and `lm-tight`). Per knob:
- the default is the label whose `set.*` values leave the method's registry default config
  unchanged (`registry_is_default`: the registry, not a hand list);
- the pick is `reports.claims.best_setting`'s (the C1 rule: among the settings that solved every
  (graph, seed), the fastest by median first-call time whose median f/f* is at most
  `C1_MAX_F_RATIO`, else the lowest median f/f*), so a setting that failed on a graph is never
  picked while another solved them all;
- per setting: median f/f*, median ATE against the optimum, median time, graphs solved.

Beside them, whether `shonan+lm` reached the best-known optimum on each graph (f/f* within
`OPTIMUM_RTOL` of 1).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from reports.benchmark import against_optimum
from reports.claims import C1_MAX_F_RATIO, best_setting
from reports.data import ok_rows, with_shown_figures
from reports.tables import TextTable

OPTIMUM_RTOL = 1e-6
"""A trial reached the best-known optimum when its f/f* <= 1 + this (relative to f*)."""

OPTIMUM_METHOD = "shonan+lm"
"""The pipeline whose reaching the best-known optimum is reported per graph (issue 22)."""

PICK_RULE = (
    "among the settings that solved every (graph, seed) any of them was run on, the fastest "
    "by median time over the pairs they all solved whose median f/f* is at most "
    f"{C1_MAX_F_RATIO}, else the one with the lowest median f/f* (the rule C1 uses; a setting "
    "that failed on a graph is picked only when none solved them all, and then the default is)")
"""The rule that picks a knob's setting, for captions."""

IsDefault = Callable[[str, Mapping[str, str]], bool]
"""(method name, `--set` overrides) -> whether they leave the method's default config as is."""


@dataclass(frozen=True)
class SettingFigures:
    """What one setting of a knob did on the knob's graphs."""

    label: str
    """The method label (`lago/diagonal=marginal`)."""
    median_f_ratio: float
    """Median f/f* over its solved trials (NaN without one)."""
    median_ate_optimum_m: float
    """Median ATE against the best-known optimum (m) over its solved trials."""
    median_time_s: float
    """Median time (s): over the pairs every complete setting solved (what the rule compares),
    over its own solved trials where there are no such pairs."""
    graphs_solved: int
    """Graphs on which it solved every seed the knob was run on."""
    graphs_asked: int
    """Graphs the knob was run on."""
    complete: bool
    """Whether it solved every (graph, seed) the knob was run on."""


@dataclass(frozen=True)
class Knob:
    """One method's settings swept within one part, its default and the rule's pick."""

    part: str
    """The results' part."""
    method: str
    """The registered method behind the labels (`method_name`)."""
    keys: tuple[str, ...]
    """The settings that differ between its labels (`set.*` keys without the prefix)."""
    default: str | None
    """The label that is the method's registry default (None: the default was not run)."""
    pick: str | None
    """The label the rule picks (None: no setting has rows)."""
    settings: dict[str, SettingFigures]
    """Per label, in order of first appearance."""


def set_text(value: Any) -> str:
    """A `set.*` cell as `--set` text: a JSON-encoded string (a column of mixed types holds
    `"none"` for none) unquoted, other values as written."""
    if isinstance(value, str):
        if value.startswith('"'):
            try:
                decoded = json.loads(value)
            except json.JSONDecodeError:
                return value
            return decoded if isinstance(decoded, str) else value
        return value
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    return str(value)


def _present(value: Any) -> bool:
    return value is not None and value is not pd.NA and not (
        isinstance(value, float) and math.isnan(value))


def label_overrides(rows: pd.DataFrame) -> dict[str, dict[str, str]]:
    """Per method label (order of first appearance), its `set.*` values as `--set` overrides
    (the first row of the label; every row of a label has the same)."""
    columns = [c for c in rows.columns if c.startswith("set.")]
    out: dict[str, dict[str, str]] = {}
    for label, sel in rows.groupby("method", sort=False):
        first = sel.iloc[0]
        out[str(label)] = {c.removeprefix("set."): set_text(first[c]) for c in columns
                           if _present(first[c])}
    return out


def registry_is_default(method: str, overrides: Mapping[str, str]) -> bool:
    """Whether `overrides` leave `method`'s registry default config unchanged (an unknown
    method, one whose provider cannot be imported here, or a key it does not have: not its
    default)."""
    from linslam.errors import InputError
    from linslam.methods import get_method

    try:
        registered = get_method(method)
        return bool(registered.config(overrides) == registered.config())
    except (InputError, ImportError):
        return False


def default_label(method: str, overrides: Mapping[str, Mapping[str, str]],
                  is_default: IsDefault) -> str | None:
    """The first label whose overrides are `method`'s default config (None: none is)."""
    return next((label for label, over in overrides.items() if is_default(method, over)), None)


def _keys(overrides: Mapping[str, Mapping[str, str]]) -> tuple[str, ...]:
    keys = dict.fromkeys(k for over in overrides.values() for k in over)
    return tuple(k for k in keys if len({over.get(k) for over in overrides.values()}) > 1)


def _method_names(rows: pd.DataFrame) -> pd.Series:
    if "method_name" in rows:
        return rows["method_name"].astype(object).fillna(rows["method"]).astype(str)
    return rows["method"].astype(str)


def knob_of(part: str, method: str, rows: pd.DataFrame, is_default: IsDefault) -> Knob:
    """The knob of one method's rows within one part (`rows`: every trial, failed ones too)."""
    overrides = label_overrides(rows)
    labels = tuple(overrides)
    default = default_label(method, overrides, is_default)
    pick, facts = best_setting(rows, labels, default or labels[0])
    shown = with_shown_figures(ok_rows(rows))
    shown = shown.assign(ate_optimum=against_optimum(shown, "ate_rmse"))
    solved = shown[shown["time_s"].notna()]
    asked = rows.groupby("graph", sort=False)["seed"].apply(lambda s: set(s.tolist()))
    settings: dict[str, SettingFigures] = {}
    for label in labels:
        mine = solved[solved["method"] == label]
        seeds = mine.groupby("graph")["seed"].apply(lambda s: set(s.tolist()))
        done = sum(1 for graph, want in asked.items() if want <= seeds.get(graph, set()))
        fact = facts.get(label, {})
        time = float(fact.get("median_time_s", math.nan))
        if not math.isfinite(time):
            time = float(mine["time_s"].median()) if len(mine) else math.nan
        settings[label] = SettingFigures(
            label, float(fact.get("median_f_ratio", math.nan)),
            float(mine["ate_optimum"].median()) if len(mine) else math.nan, time, done,
            len(asked), bool(fact.get("complete", False)))
    return Knob(part, method, _keys(overrides), default, pick, settings)


def knobs(rows: pd.DataFrame, is_default: IsDefault = registry_is_default,
          min_settings: int = 2) -> list[Knob]:
    """Every knob of the results with at least `min_settings` settings, in order of the first
    appearance of its (part, method)."""
    out = []
    names = _method_names(rows)
    for (part, method), sel in rows.groupby([rows["part"].astype(str), names], sort=False):
        if sel["method"].nunique() >= min_settings:
            out.append(knob_of(str(part), str(method), sel, is_default))
    return out


def _num(v: float, digits: int = 3) -> str:
    if not math.isfinite(v):
        return "—"
    if v == 0 or 1e-3 <= abs(v) < 1e6:
        decimals = max(0, digits - 1 - int(math.floor(math.log10(abs(v))))) if v else 0
        return f"{v:.{decimals}f}"
    return f"{v:.{digits - 1}e}"


def _ratio(v: float) -> str:
    return "—" if not math.isfinite(v) else (f"{v:.6f}" if abs(v) < 10 else _num(v, 4))


def _role(knob: Knob, label: str) -> str:
    roles = [r for r, lab in (("default", knob.default), ("rule's pick", knob.pick))
             if lab == label]
    return ", ".join(roles)


def shown_labels(knob: Knob) -> list[str]:
    """The labels a knob's table rows show: its default (when run) and the rule's pick."""
    return list(dict.fromkeys(lab for lab in (knob.default, knob.pick) if lab is not None))


def knob_table(items: list[Knob], name: str, caption: str,
               time_title: str = "first call [ms]") -> TextTable:
    """A block per knob: its default and the rule's pick (one row when they are the same
    setting), each with median f/f*, ATE against the optimum, time and graphs solved."""
    header = ("part", "method", "knob", "setting", "role", "f/f* [-]", "ATE vs f* [m]",
              time_title, "graphs solved")
    cells: list[tuple[str, ...]] = []
    records: list[dict[str, Any]] = []
    starts: list[int] = []
    for knob in items:
        starts.append(len(cells))
        for k, label in enumerate(shown_labels(knob)):
            s = knob.settings[label]
            head = (knob.part, knob.method, ", ".join(knob.keys) or "—") if k == 0 else ("",) * 3
            cells.append(head + (label, _role(knob, label), _ratio(s.median_f_ratio),
                                 _num(s.median_ate_optimum_m), _num(1000 * s.median_time_s),
                                 f"{s.graphs_solved}/{s.graphs_asked}"))
            records.append({"part": knob.part, "method": knob.method,
                            "knob": ",".join(knob.keys), "setting": label,
                            "default": label == knob.default, "pick": label == knob.pick,
                            "median_f_ratio": s.median_f_ratio,
                            "median_ate_optimum_m": s.median_ate_optimum_m,
                            "median_time_ms": 1000 * s.median_time_s,
                            "graphs_solved": s.graphs_solved, "graphs_asked": s.graphs_asked,
                            "complete": s.complete})
    return TextTable(name, caption, header, tuple(cells), pd.DataFrame(records),
                     frozenset(), tuple(starts[1:]), align="lllll" + "r" * 4)


def _figures(s: SettingFigures, time_what: str) -> str:
    return (f"median f/f* {_ratio(s.median_f_ratio)}, ATE vs f* {_num(s.median_ate_optimum_m)} "
            f"m, {time_what} {_num(1000 * s.median_time_s)} ms, solved "
            f"{s.graphs_solved}/{s.graphs_asked} graphs")


def knob_sentence(knob: Knob, time_what: str = "first call") -> str:
    """One sentence: what the rule picks for the knob, against the default, in figures."""
    what = f"{knob.method} ({', '.join(knob.keys)})" if knob.keys else knob.method
    if knob.pick is None:
        return f"{what}: no setting has rows."
    pick = knob.settings[knob.pick]
    fallback = ("" if pick.complete else
                " (no setting solved every graph, so the rule falls back to the default)")
    if knob.default is None:
        return (f"On these graphs the rule picks {knob.pick} for {what}{fallback} "
                f"({_figures(pick, time_what)}); its registry default was not run.")
    if knob.pick == knob.default:
        return (f"On these graphs the rule picks the default {knob.pick} for {what}{fallback}: "
                f"{_figures(pick, time_what)}.")
    default = knob.settings[knob.default]
    return (f"On these graphs the rule picks {knob.pick} for {what} (default {knob.default})"
            f"{fallback}: {_figures(pick, time_what)}; the default: "
            f"{_figures(default, time_what)}.")


def optimum_lines(rows: pd.DataFrame, method: str = OPTIMUM_METHOD,
                  rtol: float = OPTIMUM_RTOL) -> list[str]:
    """Per graph `method` ran on (real files first), whether every trial reached the best-known
    optimum (f/f* <= 1 + rtol); empty when `method` has no rows."""
    sel = rows[_method_names(rows) == method]
    if sel.empty:
        return []
    real = (sel["file"].astype(object).notna() & (sel["file"].astype(str) != "")
            if "file" in sel else pd.Series(False, index=sel.index))
    lines = []
    for is_real in (True, False):
        for graph, trials in sel[real == is_real].groupby("graph", sort=False):
            kind = "real file" if is_real else "generated"
            ok = ok_rows(trials)
            ratio = pd.to_numeric(ok["f_ratio"], errors="coerce") if "f_ratio" in ok else (
                pd.Series(dtype="float64"))
            failed = len(trials) - len(ok)
            scored = ratio.dropna()
            reached = int((scored <= 1.0 + rtol).sum())
            verdict = ("reached" if len(scored) and reached == len(trials)
                       else "did not reach" if len(scored) else "has no f/f* for")
            excess = (f"; f/f* - 1 at most {float(scored.max()) - 1.0:.3g}" if len(scored)
                      else "")
            lost = f", {failed} failed" if failed else ""
            lines.append(f"- {graph} ({kind}): {method} {verdict} the best-known optimum "
                         f"({reached} of {len(trials)} trials within f/f* <= 1 + {rtol:g}"
                         f"{lost}{excess}).")
    return lines
