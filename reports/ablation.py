"""Ablations read from their own rows: which knob value is best, which are as good, which knobs
are inert, and the curves that show it.

A knob is a `set.*` column that takes several values within one method (base name), or a
numeric `graph.*` column that takes several values within one graph (base name). A cell is
everything else held fixed: the graph base, its non-numeric conditions (the outlier policy,
the GPS error model) and every other knob. Curves and conclusions are per cell and never pool
cells: two outlier policies give two curves.

Per knob value the statistic is the median over seeds with its percentile-bootstrap interval
(`reports.stats.median_interval`); the rule that turns those into a conclusion is
`CONCLUSION_RULE` (`summarize`). The functions here are pure over DataFrames and arrays, apart
from `curve_figures`, which writes PNG and PDF files through `reports.figures.save`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from reports.stats import CONFIDENCE, MIN_PAIRS, Interval, median_interval
from reports.tables import Better, Column, Table

IDENTICAL_RTOL = 1e-6
"""Values of a metric closer than this, relative to their size, are the same value (what is
left is floating-point noise, not an effect)."""
LOG_RATIO = 10.0
"""A curve figure uses a log y axis when its values span more than this factor."""
MIN_LOG_SPAN = 3.0
"""Smallest factor a log y axis spans (an inert knob is not zoomed onto its noise)."""
MIN_REL_SPAN = 0.5
"""Smallest span of a linear y axis, relative to the size of its values."""
METHOD = "method"
"""The pseudo-knob of a part that sweeps nothing: its methods, compared per graph."""

KNOB_LABELS = {
    "outlier_sigma_thres1": "sigma_thres1, a standard deviation [m]",
    "outlier_sigma_thres2": "sigma_thres2, a standard deviation [m]",
}
"""Axis labels that differ from `reports.sections.common.PARAMETER_LABELS`."""
KNOB_NOTES = {
    "outlier_sigma_thres1": "sigma_thres1 is a standard deviation, compared with the root of "
    "the mean of each edge's covariance diagonal (x and y in m^2, theta in rad^2), hence in m "
    "where translation dominates",
    "outlier_sigma_thres2": "sigma_thres2 is a standard deviation, compared like sigma_thres1",
}
"""A sentence added to a figure's caption, per knob."""

CONCLUSION_RULE = (
    f"Rule: per value, the median over seeds and its {CONFIDENCE:.0%} percentile-bootstrap "
    "interval. Best: the lowest median (highest where higher is better). Within its interval: "
    "the values whose interval overlaps the best's. A single best (bold in the tables) only "
    f"when no other value's interval overlaps it and every value has at least {MIN_PAIRS} "
    "seeds. Inert: every interval shares a common point and the medians' range is at most the "
    "seed-to-seed spread (the median over values of the inter-quartile range over seeds; "
    f"values closer than {IDENTICAL_RTOL:g} relative count as equal).")


@dataclass(frozen=True)
class Setting:
    """One value of a knob and its metric over seeds."""

    value: object
    """The knob's value."""
    interval: Interval
    """Median over seeds and its bootstrap interval."""
    iqr: float
    """Inter-quartile range over seeds (0 with one seed)."""


@dataclass(frozen=True)
class KnobSummary:
    """What the rows say about one knob in one cell."""

    settings: tuple[Setting, ...]
    """Every value, in sweep order."""
    best: Setting
    """The value with the best median."""
    within: tuple[Setting, ...]
    """Other values whose interval overlaps the best's."""
    inert: bool
    """Every value inside the seed noise (`CONCLUSION_RULE`)."""
    noise: float
    """Seed-to-seed spread: the median over values of the IQR over seeds."""

    @property
    def seeds(self) -> int:
        """Fewest seeds of any value."""
        return min(s.interval.n for s in self.settings)

    @property
    def single_best(self) -> bool:
        """A best no other value's interval overlaps, each value with enough seeds."""
        return not self.inert and not self.within and self.seeds >= MIN_PAIRS

    @property
    def others(self) -> tuple[Setting, ...]:
        """The values outside the best's interval."""
        near = {id(s) for s in self.within} | {id(self.best)}
        return tuple(s for s in self.settings if id(s) not in near)


def _tolerance(values: Sequence[float]) -> float:
    finite = [abs(v) for v in values if np.isfinite(v)]
    return IDENTICAL_RTOL * (max(finite) if finite else 0.0)


def summarize(values: Sequence[object], metric: Sequence[float],
              better: Better = "lower") -> KnobSummary | None:
    """The conclusion about one knob from paired (value, metric) observations, one per trial
    (None with fewer than two values that have a finite metric)."""
    frame = pd.DataFrame({"v": list(values), "y": pd.to_numeric(pd.Series(list(metric)),
                                                                 errors="coerce")})
    frame = frame[np.isfinite(frame["y"].to_numpy(dtype=float))]
    settings = []
    for value, g in frame.groupby("v", sort=False):
        y = g["y"].to_numpy(dtype=float)
        q1, q3 = np.percentile(y, [25, 75])
        settings.append(Setting(value, median_interval(y), float(q3 - q1)))
    if len(settings) < 2:
        return None
    settings = _ordered(settings)
    medians = [s.interval.statistic for s in settings]
    tol = _tolerance([x for s in settings for x in (s.interval.low, s.interval.high)])
    sign = -1.0 if better == "higher" else 1.0
    best = min(settings, key=lambda s: sign * s.interval.statistic)
    within = tuple(s for s in settings if s is not best and _overlap(s.interval, best.interval,
                                                                     tol))
    noise = float(np.median([s.iqr for s in settings]))
    common = (max(s.interval.low for s in settings)
              <= min(s.interval.high for s in settings) + tol)
    inert = common and max(medians) - min(medians) <= noise + tol
    return KnobSummary(tuple(settings), best, within, bool(inert), noise)


def _overlap(a: Interval, b: Interval, tol: float) -> bool:
    return a.low <= b.high + tol and b.low <= a.high + tol


def _ordered(settings: list[Setting]) -> list[Setting]:
    """Numeric values ascending; anything else in order of first appearance."""
    try:
        return sorted(settings, key=lambda s: float(s.value))  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return settings


def value_text(value: object) -> str:
    """A knob value as the report prints it."""
    try:
        return format(float(value), "g")  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return str(value)


def knob_key(column: str) -> str:
    """`set.outlier_iqr_k` -> `outlier_iqr_k`."""
    return column.split(".", 1)[-1]


def knob_label(column: str) -> str:
    """A knob's axis label with its unit."""
    from reports.sections.common import parameter_label

    return KNOB_LABELS.get(knob_key(column), parameter_label(column))


# ---------------------------------------------------------------------------- rows -> cells


def _numeric(series: pd.Series) -> bool:
    present = series.dropna()
    return bool(len(present)) and bool(pd.to_numeric(present, errors="coerce").notna().all())


def _varies_within(rows: pd.DataFrame, col: str, by: str) -> bool:
    if col not in rows or by not in rows:
        return False
    counts = rows.groupby(by, sort=False)[col].agg(lambda s: s.dropna().astype(str).nunique())
    return bool(len(counts)) and int(counts.max()) > 1


def knob_columns(rows: pd.DataFrame) -> list[str]:
    """The knobs of these rows: `set.*` columns with several values within one method base,
    numeric `graph.*` columns with several values within one graph base."""
    out = []
    for col in rows.columns:
        if col.startswith("set.") and _varies_within(rows, col, "method_base"):
            out.append(col)
        elif (col.startswith("graph.") and _numeric(rows[col])
              and _varies_within(rows, col, "graph_base")):
            out.append(col)
    return out


def condition_columns(rows: pd.DataFrame) -> list[str]:
    """Non-numeric `graph.*` columns (the outlier policy, the GPS error model): conditions
    that split cells and name them, never knobs to pool over."""
    return [c for c in rows.columns if c.startswith("graph.") and rows[c].notna().any()
            and not _numeric(rows[c])]


@dataclass(frozen=True)
class Cell:
    """The rows of one knob in one cell, for one series (variant)."""

    knob: str
    """The knob's column (`METHOD` for a part that sweeps nothing)."""
    graph: str
    """The cell's label: graph base, then its conditions and other graph knobs."""
    series: str
    """The variant's label: method base, then its other knobs ("" for `METHOD`)."""
    method_base: str
    """Method base name of the series (its style)."""
    rows: pd.DataFrame
    """Its trials (the knob non-null)."""


def _label(base: object, keys: Sequence[str], values: Sequence[object]) -> str:
    extra = [f"{knob_key(k)}={value_text(v)}" for k, v in zip(keys, values, strict=True)
             if not (pd.api.types.is_scalar(v) and pd.isna(v))]
    return ", ".join([str(base), *extra])


def cells(rows: pd.DataFrame) -> list[Cell]:
    """Every (knob, cell, series) of these rows; a part without knobs compares its methods per
    graph (pseudo-knob `METHOD`)."""
    knobs = knob_columns(rows)
    conditions = condition_columns(rows)
    out: list[Cell] = []
    if not knobs:
        graph_keys = ["graph_base", *conditions]
        for gkey, g in rows.groupby(graph_keys, sort=False, dropna=False):
            gvals = gkey if isinstance(gkey, tuple) else (gkey,)
            out.append(Cell(METHOD, _label(gvals[0], graph_keys[1:], gvals[1:]), "", "",
                            g.assign(**{METHOD: g["method"]})))
        return out
    for knob in knobs:
        data = rows[rows[knob].notna()]
        graph_keys = ["graph_base", *conditions,
                      *[k for k in knobs if k != knob and k.startswith("graph.")]]
        series_keys = ["method_base", *[k for k in knobs if k != knob and k.startswith("set.")]]
        for gkey, g in data.groupby(graph_keys, sort=False, dropna=False):
            gvals = gkey if isinstance(gkey, tuple) else (gkey,)
            graph = _label(gvals[0], graph_keys[1:], gvals[1:])
            for skey, s in g.groupby(series_keys, sort=False, dropna=False):
                svals = skey if isinstance(skey, tuple) else (skey,)
                if s[knob].astype(str).nunique() < 2:
                    continue
                out.append(Cell(knob, graph, _label(svals[0], series_keys[1:], svals[1:]),
                                str(svals[0]), s))
    return out


def summarize_cell(cell: Cell, metric: Column) -> KnobSummary | None:
    """`summarize` over one cell's trials."""
    if metric.key not in cell.rows:
        return None
    return summarize(cell.rows[cell.knob].tolist(), cell.rows[metric.key].tolist(),
                     metric.better)


# ------------------------------------------------------------------------------- sentences


def _num(x: float, column: Column) -> str:
    return format(x * column.scale, ".3g")


def _interval_text(s: Setting, column: Column) -> str:
    iv = s.interval
    if iv.n < MIN_PAIRS:
        return _num(iv.statistic, column)
    return (f"{_num(iv.statistic, column)}, {CONFIDENCE:.0%} interval "
            f"{_num(iv.low, column)}-{_num(iv.high, column)}, {iv.n} seeds")


def _values(settings: Sequence[Setting]) -> str:
    return ", ".join(value_text(s.value) for s in settings)


def sentence(cell: Cell, summary: KnobSummary, metric: Column) -> str:
    """The conclusion about one knob in one cell, every figure from `summary`."""
    name = "method" if cell.knob == METHOD else knob_key(cell.knob)
    where = f"{cell.series} on {cell.graph}" if cell.series else cell.graph
    head = f"{where} ({metric.title}): "
    best = summary.best
    if summary.inert:
        lo = min(s.interval.statistic for s in summary.settings)
        hi = max(s.interval.statistic for s in summary.settings)
        span = (f"every value gives {_num(lo, metric)}" if hi - lo <= _tolerance([lo, hi])
                else f"medians {_num(lo, metric)}-{_num(hi, metric)}, seed spread "
                f"{_num(summary.noise, metric)}")
        return (f"{head}**{name} is inert** over {_values(summary.settings)} ({span}).")
    text = f"{head}lowest median at {name} = {value_text(best.value)} " \
        f"({_interval_text(best, metric)})"
    if metric.better == "higher":
        text = text.replace("lowest median", "highest median")
    if summary.seeds < MIN_PAIRS:
        return text + "; one seed for some value, so no interval: an ordering, not evidence."
    if summary.single_best:
        return text + f"; **single best**: every other value's interval lies outside it " \
            f"({_values(summary.others)})."
    rest = f"; outside it: {_values(summary.others)}" if summary.others else ""
    same = [s for s in summary.within if abs(s.interval.statistic - best.interval.statistic)
            <= _tolerance([s.interval.statistic, best.interval.statistic])]
    tie = f" (the same median: {_values(same)})" if same else ""
    return text + f"; no single best: within its interval {_values(summary.within)}{tie}{rest}."


@dataclass(frozen=True)
class Conclusion:
    """One cell's summary and the sentence that states it."""

    cell: Cell
    summary: KnobSummary
    text: str


def conclusions(rows: pd.DataFrame, metric: Column) -> list[Conclusion]:
    """A conclusion per (knob, cell, series) of the rows."""
    out = []
    for cell in cells(rows):
        summary = summarize_cell(cell, metric)
        if summary is not None:
            out.append(Conclusion(cell, summary, sentence(cell, summary, metric)))
    return out


def conclusions_block(found: Sequence[Conclusion], metric: Column) -> str:
    """The Markdown that ends an ablation part: one line per conclusion, the rule, the inert
    knobs named together."""
    if not found:
        return f"**Conclusions** ({metric.title}): no knob with two values that have data."
    lines = [f"**Conclusions** ({metric.title}, computed from the table above):", ""]
    lines += [f"- {c.text}" for c in found]
    inert = sorted({knob_key(c.cell.knob) for c in found if c.summary.inert}
                   - {knob_key(c.cell.knob) for c in found if not c.summary.inert})
    if inert:
        lines += ["", "Inert in every cell: " + ", ".join(inert) + "."]
    lines += ["", f"*{CONCLUSION_RULE}*"]
    return "\n".join(lines)


# ----------------------------------------------------------------------------------- table


class IntervalTable(Table):
    """A `Table` whose cells are `median [low, high]` over seeds and whose bold marks a single
    best only (`CONCLUSION_RULE`): the frame holds `<key>.low`, `<key>.high`, `<key>.bold`."""

    def best_mask(self, col: Column) -> pd.Series:
        return self.frame[f"{col.key}.bold"].astype(bool)

    def cells(self, col: Column, fmt: str) -> list[str]:
        out = []
        for c, lo, hi, n in zip(self.frame[col.key], self.frame[f"{col.key}.low"],
                                self.frame[f"{col.key}.high"], self.frame["n"], strict=True):
            if not np.isfinite(c):
                out.append("—")
            elif n < MIN_PAIRS or not np.isfinite([lo, hi]).all():
                out.append(format(c * col.scale, fmt))
            else:
                out.append(f"{format(c * col.scale, fmt)} [{format(lo * col.scale, fmt)}, "
                           f"{format(hi * col.scale, fmt)}]")
        return out


TABLE_KEYS = ("graph", "variant", "knob", "value")


def interval_table(rows: pd.DataFrame, columns: Sequence[Column], name: str,
                   caption: str) -> IntervalTable:
    """One row per (cell, series, knob value): each column's median over seeds and interval,
    bold where that value is the single best of its cell."""
    records: list[dict[str, object]] = []
    for cell in cells(rows):
        summaries = {c.key: summarize_cell(cell, c) if c.better != "none" else None
                     for c in columns}
        for value, g in cell.rows.groupby(cell.knob, sort=False):
            rec: dict[str, object] = {
                "graph": cell.graph, "variant": cell.series,
                "knob": "method" if cell.knob == METHOD else knob_key(cell.knob),
                "value": value_text(value), "n": len(g), "_order": value}
            for col in columns:
                iv = median_interval(pd.to_numeric(g[col.key], errors="coerce")
                                     if col.key in g else [])
                summary = summaries[col.key]
                rec[col.key], rec[f"{col.key}.spread"] = iv.statistic, np.nan
                rec[f"{col.key}.low"], rec[f"{col.key}.high"] = iv.low, iv.high
                rec[f"{col.key}.bold"] = bool(summary is not None and summary.single_best
                                              and value_text(summary.best.value)
                                              == value_text(value))
            records.append(rec)
    frame = pd.DataFrame(records)
    if len(frame):
        frame["_rank"] = frame.groupby(["graph", "variant", "knob"], sort=False)["_order"] \
            .transform(_rank)
        order = frame.groupby(["graph", "variant", "knob"], sort=False).ngroup()
        frame = frame.assign(_group=order).sort_values(["_group", "_rank"], kind="stable")
        frame = frame.drop(columns=["_order", "_rank", "_group"]).reset_index(drop=True)
    else:
        frame = pd.DataFrame(columns=[*TABLE_KEYS, "n"] + [
            f"{c.key}{s}" for c in columns for s in ("", ".spread", ".low", ".high", ".bold")])
    full = (f"{caption} Cells: median over seeds [{CONFIDENCE:.0%} bootstrap interval of the "
            "median] (n trials per row; one trial: no interval). Bold: a single best of its "
            "graph, variant and knob, none where intervals overlap.")
    return IntervalTable(name, full, TABLE_KEYS, tuple(columns), frame,
                         ("graph", "variant", "knob"))


def _rank(values: pd.Series) -> pd.Series:
    numeric = pd.to_numeric(values, errors="coerce")
    if numeric.notna().all():
        return numeric.rank(method="first")
    return pd.Series(np.arange(len(values), dtype=float), index=values.index)


# --------------------------------------------------------------------------------- figures


def value_limits(lows: Sequence[float], highs: Sequence[float], log: bool
                 ) -> tuple[float, float]:
    """The y range of a curve figure from its interval ends: the data's spread with a margin,
    never narrower than `MIN_LOG_SPAN` (log) or `MIN_REL_SPAN` of the values' size (linear)."""
    ends = np.array([*lows, *highs], dtype=float)
    ends = ends[np.isfinite(ends) & ((ends > 0) if log else True)]
    if len(ends) == 0:
        return (0.1, 1.0) if log else (0.0, 1.0)
    lo, hi = float(ends.min()), float(ends.max())
    if log:
        centre = np.sqrt(lo * hi)
        ratio = max(hi / lo * 1.5, MIN_LOG_SPAN)
        return centre / np.sqrt(ratio), centre * np.sqrt(ratio)
    size = max(abs(lo), abs(hi))
    span = max(hi - lo, MIN_REL_SPAN * size) or 1.0
    mid = (lo + hi) / 2.0
    return mid - 0.6 * span, mid + 0.6 * span


@dataclass(frozen=True)
class Curve:
    """One series' medians and intervals against the knob's values."""

    label: str
    method_base: str
    x: np.ndarray
    median: np.ndarray
    low: np.ndarray
    high: np.ndarray


def cell_curves(cell_rows: Sequence[Cell], metric: Column) -> list[Curve]:
    """Per series of one (knob, graph): medians and intervals at each numeric knob value."""
    out = []
    for cell in cell_rows:
        data = cell.rows.assign(_x=pd.to_numeric(cell.rows[cell.knob], errors="coerce"))
        data = data[data["_x"].notna()]
        xs, med, lo, hi = [], [], [], []
        for xv, g in data.groupby("_x", sort=True):
            iv = median_interval(pd.to_numeric(g[metric.key], errors="coerce"))
            if np.isfinite(iv.statistic):
                xs.append(float(xv))
                med.append(iv.statistic)
                lo.append(iv.low if iv.n >= MIN_PAIRS else iv.statistic)
                hi.append(iv.high if iv.n >= MIN_PAIRS else iv.statistic)
        if len(xs) >= 2:
            out.append(Curve(cell.series, cell.method_base, np.array(xs), np.array(med),
                             np.array(lo), np.array(hi)))
    return out


@dataclass(frozen=True)
class CurveFigure:
    """A written figure and what it shows."""

    paths: list[Path]
    knob: str
    graph: str
    inert: bool
    caption: str


def curve_figures(rows: pd.DataFrame, metric: Column, folder: Path, stem: str,
                  knobs: Sequence[str] | None = None) -> list[CurveFigure]:
    """One figure per (numeric knob, cell): a curve per series with its bootstrap interval
    over seeds, dashed lines for the methods of the cell that do not take the knob, the y range
    set by the data, and a note on the plot when every series is inert."""
    import matplotlib.pyplot as plt

    from reports import figures
    from reports.data import safe_name
    from reports.style import method_style

    all_cells = [c for c in cells(rows) if c.knob != METHOD and _numeric(c.rows[c.knob])]
    out = []
    for knob in dict.fromkeys(c.knob for c in all_cells):
        if knobs is not None and knob not in knobs:
            continue
        for graph in dict.fromkeys(c.graph for c in all_cells if c.knob == knob):
            group = [c for c in all_cells if c.knob == knob and c.graph == graph]
            curves = cell_curves(group, metric)
            if not curves:
                continue
            summaries = [summarize_cell(c, metric) for c in group]
            inert = all(s is not None and s.inert for s in summaries)
            fig, ax = plt.subplots(figsize=(6.4, 4.2))
            lows = [v for c in curves for v in c.low]
            highs = [v for c in curves for v in c.high]
            positive = all(v > 0 for v in lows)
            log = positive and max(highs) / min(lows) > LOG_RATIO
            seen: dict[str, int] = {}
            for c in curves:
                st = method_style(c.method_base)
                k = seen.get(c.method_base, 0)
                seen[c.method_base] = k + 1
                line = st.linestyle if k == 0 else (":", "-.", "--")[(k - 1) % 3]
                ax.errorbar(c.x, c.median, yerr=[c.median - c.low, c.high - c.median],
                            label=c.label, color=st.color, marker=st.marker, linestyle=line,
                            capsize=3, markersize=5)
            refs = _references(rows, group[0], knob, metric)
            for label, base, value in refs:
                ax.axhline(value, color=method_style(base).color, linestyle="--", linewidth=1,
                           label=f"{label} (not swept)")
                lows.append(value)
                highs.append(value)
            xs = np.concatenate([c.x for c in curves])
            if (xs > 0).all() and xs.max() / xs.min() >= 30:
                ax.set_xscale("log")
            elif (xs >= 0).all() and xs.max() >= 30 * max(xs[xs > 0].min(), 1e-300):
                ax.set_xscale("symlog", linthresh=float(xs[xs > 0].min()))
            if log:
                ax.set_yscale("log")
            else:
                ax.ticklabel_format(axis="y", useOffset=False, style="plain")
            ax.set_ylim(*value_limits(lows, highs, log))
            ax.set_xlabel(knob_label(knob))
            ax.set_ylabel(metric.title)
            ax.set_title(graph + ("\ninert: every value within the seed noise" if inert else ""),
                         fontsize=10)
            ax.grid(True, which="major", alpha=0.3)
            ax.legend(fontsize=7, loc="best", ncol=1 if len(curves) + len(refs) <= 6 else 2)
            paths = figures.save(fig, folder, safe_name(f"{stem}-{knob_key(knob)}-{graph}"))
            note = KNOB_NOTES.get(knob_key(knob))
            caption = (f"{metric.title} against {knob_label(knob)} on {graph}: median over "
                       f"seeds, bars its {CONFIDENCE:.0%} bootstrap interval (none with one "
                       "seed)" + ("; dashed: methods without the knob, their median" if refs
                                  else "")
                       + ("; **inert**: every value within the seed noise" if inert else "")
                       + (f"; {note}" if note else ""))
            out.append(CurveFigure(paths, knob, graph, inert, caption))
    return out


def _references(rows: pd.DataFrame, cell: Cell, knob: str, metric: Column
                ) -> list[tuple[str, str, float]]:
    """Methods on the cell's graph that take none of the part's knobs (`set.*` knobs only):
    label, base name, median of the metric."""
    if not knob.startswith("set.") or knob not in rows or metric.key not in rows:
        return []
    first = cell.rows.iloc[0]
    same = rows["graph_base"] == first["graph_base"]
    for col in condition_columns(rows):
        same &= rows[col].astype(str) == str(first[col])
    bare = rows[knob_columns(rows)].isna().all(axis=1)  # no knob at all: not a sibling ablation
    out = []
    for label, g in rows[same & bare].groupby("method", sort=False):
        value = float(pd.to_numeric(g[metric.key], errors="coerce").median())
        if np.isfinite(value):
            out.append((str(label), str(g["method_base"].iloc[0]), value))
    return out
