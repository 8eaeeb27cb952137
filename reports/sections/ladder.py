"""The `ladder` section: the attribution ladder, from the paper's method to linear-best one
improvement at a time (experiments/configs/ladder.toml).

Per part and graph, one table with a row per rung (the part's methods in config order):
accuracy (ATE against the truth, ATE against the best-known optimum, f/f*), the first call's
time with its setup and solve and the repeats' median, and each rung's change against the rung
before; then a sentence, computed from the same medians, naming the rung that bought the
largest accuracy gain and the one that cost the most time.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pandas as pd

from reports.claims import with_accuracy_columns
from reports.data import ok_rows, with_shown_figures
from reports.sections.common import (
    F_RATIO,
    MEDIAN_MS,
    SOLVE_MS,
    Context,
    Section,
    add_table,
    failures_block,
    time_column,
)
from reports.tables import Column, aggregate

ATE_TRUTH = Column("ate_truth", "ATE [m]")
ATE_OPTIMUM = Column("ate_optimum", "ATE vs optimum [m]")
SETUP_MS = Column("setup_s", "setup [ms]", scale=1000.0)
ACCURACY_CHANGE = Column("accuracy_change", "accuracy ÷ previous [-]", better="none")
"""The rung's accuracy figure (its median) over the rung before's: below 1 is a gain."""
TIME_CHANGE = Column("time_change", "time ÷ previous [-]", better="none")
"""The rung's median time over the rung before's."""


def rungs(ctx: Context, part: str, rows: pd.DataFrame) -> list[str]:
    """The part's method labels in config order (the ladder's rungs), else as they appear."""
    for p in ctx.results.spec.get("parts") or []:
        if isinstance(p, dict) and p.get("name") == part:
            labels = [str(m.get("method")) for m in p.get("methods") or []
                      if isinstance(m, dict)]
            present = set(rows["method"].astype(str))
            ordered = [lab for lab in labels if lab in present]
            if ordered:
                return ordered + [m for m in dict.fromkeys(rows["method"].astype(str))
                                  if m not in ordered]
    return [str(m) for m in dict.fromkeys(rows["method"].astype(str))]


def accuracy_column(rows: pd.DataFrame) -> Column:
    """What a rung's gain is measured in: ATE against the truth when the graph has one, else
    ATE against the best-known optimum, else f/f*."""
    for col in (ATE_TRUTH, ATE_OPTIMUM, F_RATIO):
        if col.key in rows and pd.to_numeric(rows[col.key], errors="coerce").notna().any():
            return col
    return ATE_TRUTH


def rung_medians(rows: pd.DataFrame, order: list[str], accuracy: str) -> pd.DataFrame:
    """Per rung (in `order`): the median accuracy figure and time, and each one's ratio to the
    rung before (NaN for the first rung and where either is missing)."""
    ok = ok_rows(rows)
    acc = pd.to_numeric(ok[accuracy], errors="coerce") if accuracy in ok else \
        pd.Series(np.nan, index=ok.index)
    time = pd.to_numeric(ok["time_s"], errors="coerce")
    med = pd.DataFrame({"accuracy": acc.groupby(ok["method"]).median(),
                        "time": time.groupby(ok["method"]).median()}).reindex(order)
    med["accuracy_change"] = med["accuracy"] / med["accuracy"].shift(1)
    med["time_change"] = med["time"] / med["time"].shift(1)
    med["time_added"] = med["time"] - med["time"].shift(1)
    return med


def _fmt_ms(seconds: float) -> str:
    return f"{seconds * 1000:+.3g} ms"


def attribution(med: pd.DataFrame, what: str) -> str:
    """The sentence naming the rung with the largest gain in `what` and the costliest one."""
    steps = med.iloc[1:]
    gains = steps["accuracy_change"].dropna()
    times = steps["time_added"].dropna()
    parts = []
    if gains.empty:
        parts.append(f"no two consecutive rungs both have a {what}")
    elif gains.min() >= 1.0:
        parts.append(f"no rung lowered the median {what}")
    else:
        best = str(gains.idxmin())
        parts.append(f"the largest gain is `{best}` (median {what} × {gains[best]:.3g} of the "
                     "rung before)")
    if times.empty:
        parts.append("no two consecutive rungs both have a time")
    elif times.max() <= 0.0:
        parts.append("no rung added time")
    else:
        worst = str(times.idxmax())
        parts.append(f"the largest time cost is `{worst}` ({_fmt_ms(float(times[worst]))}, "
                     f"× {med.loc[worst, 'time_change']:.3g} of the rung before)")
    return "; ".join(parts) + "."


def _graph_table(ctx: Context, sec: Section, rows: pd.DataFrame, part: str, graph: str,
                 order: list[str]) -> None:
    acc = accuracy_column(rows)
    med = rung_medians(rows, order, acc.key)
    columns = [c for c in (ATE_TRUTH, ATE_OPTIMUM, F_RATIO, time_column(rows), MEDIAN_MS,
                           SETUP_MS, SOLVE_MS)
               if c.key in rows and pd.to_numeric(rows[c.key], errors="coerce").notna().any()]
    table = aggregate(rows, ["method"], columns, ctx.name(f"{part}-{graph}"),
                      f"Ladder {part} on {graph}: one rung per row, each adding one step to "
                      f"the rung above; the change columns are ratios of medians to the rung "
                      f"above ({acc.title.split(' [')[0]} and time).", ctx.statistic)
    frame = table.frame.set_index("method").reindex(
        [m for m in order if m in set(table.frame["method"])]).reset_index()
    frame["accuracy_change"] = med["accuracy_change"].reindex(frame["method"]).to_numpy()
    frame["time_change"] = med["time_change"].reindex(frame["method"]).to_numpy()
    frame["accuracy_change.spread"] = frame["time_change.spread"] = math.nan
    n = frame.pop("n")
    frame["n"] = n
    add_table(ctx, sec, replace(table, frame=frame,
                                columns=(*table.columns, ACCURACY_CHANGE, TIME_CHANGE)))
    sec.blocks.append(f"On {graph}, " + attribution(med, acc.title.split(" [")[0]))


def build(ctx: Context, title: str) -> Section:
    """A table and a sentence per part and graph."""
    sec = Section(title)
    rows = with_accuracy_columns(with_shown_figures(ctx.results.rows))
    for part, prows in rows.groupby("part", sort=False):
        part = str(part)
        desc = ctx.results.part_description(part)
        sec.blocks.append(f"### Ladder {part}" + (f"\n\n{desc}" if desc else ""))
        order = rungs(ctx, part, prows)
        for graph, grows in prows.groupby("graph", sort=False):
            if ok_rows(grows).empty:
                continue
            _graph_table(ctx, sec, grows, part, str(graph), order)
        fails = failures_block(prows)
        if fails:
            sec.blocks.append(fails)
    return sec
