"""What every report section is made of: a context, Markdown blocks, tables and figures.

A section builder gets a `Context` (the results, the folder to write into, a name prefix so
sections never overwrite each other's files) and returns a `Section`: a title, Markdown blocks
in order, and any claims it judged. Tables and figures are written by the helpers here, which
return the Markdown that embeds them (relative links, so the report folder can be moved).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from reports import figures
from reports.claims import Claim
from reports.data import (
    Results,
    ok_rows,
    safe_name,
    timed_trials,
    timing_note,
    with_shown_figures,
)
from reports.tables import Column, Statistic, Table, aggregate

ATE = Column("ate_rmse", "ATE [m]")
ROT = Column("rot_rmse", "rot. RMSE [rad]")
F_RATIO = Column("f_ratio", "f/f* [-]")
F_TRUTH = Column("f_ratio_truth", "f/f_truth [-]")
TOTAL_MS = Column("total_s", "total [ms]", scale=1000.0)
"""The call whose estimate the row scores (in a timed trial: the first call, = time.first_s)."""
TIME_MS = Column("time_s", "first call [ms]", scale=1000.0)
"""`reports.data.with_shown_figures`'s time: time.first_s, or total_s for untimed trials (the
tables that show it name the figure through `time_column` and `timing_note`)."""
MEDIAN_MS = Column("time.median_s", "repeat median [ms]", scale=1000.0)
"""The median of a timed trial's repeats after its first call."""
SOLVE_MS = Column("solve_s", "solve [ms]", scale=1000.0)
SETUP_MS = Column("time_setup_s", "first call: setup [ms]", scale=1000.0)
"""`with_time_split`'s setup time of the call TIME_MS shows (header as `time_columns` names it)."""
SPLIT_SOLVE_MS = Column("time_solve_s", "first call: solve [ms]", scale=1000.0)
"""`with_time_split`'s solve time of the call TIME_MS shows."""
MEDIAN_SETUP_MS = Column("time.median_setup_s", "repeat median: setup [ms]", scale=1000.0)
MEDIAN_SOLVE_MS = Column("time.median_solve_s", "repeat median: solve [ms]", scale=1000.0)
ATE_SIM2 = Column("ate_rmse_sim2", "Sim(2) ATE [m]")
"""ATE after a similarity alignment (the scale left free)."""
RPE_1 = Column("rpe_1", "RPE over 1 step [m]")
"""RMSE of the translation error of relative motions between consecutive poses."""
RPE_LONG_STEPS = 10
"""The longer step of the relative pose error (`linslam.metrics.trajectory_metrics`: rpe_10)."""
RPE_10 = Column("rpe_10", f"RPE over {RPE_LONG_STEPS} steps [m]")
SCALE = Column("scale_error", "scale error [-]")
RSS = Column("memory_mb", "memory [MB]")
"""Peak resident memory of the first call above the process's level just before it
(`solve_rss_mb`; for results before the timing protocol, above the level after imports)."""


def time_column(rows: pd.DataFrame) -> Column:
    """TIME_MS, its header naming the figure: the first call when every row ran the timing
    protocol, the in-process call when none did, "time" when they mix (`time_columns`)."""
    return time_columns(rows)[0]


def with_time_split(rows: pd.DataFrame) -> pd.DataFrame:
    """`with_shown_figures(rows)` with the setup and solve parts of the time it shows
    (`time_setup_s`, `time_solve_s`): the first call's (`time.first_setup_s`,
    `time.first_solve_s`) in timed trials, else the in-process call's (`setup_s`, `solve_s`)."""
    out = with_shown_figures(rows)

    def numeric(col: str) -> pd.Series:
        if col not in out:
            return pd.Series(np.nan, index=out.index, dtype="float64")
        return pd.to_numeric(out[col], errors="coerce").astype("float64")

    for part in ("setup", "solve"):
        out[f"time_{part}_s"] = numeric(f"time.first_{part}_s").fillna(numeric(f"{part}_s"))
    return out


def time_columns(rows: pd.DataFrame) -> list[Column]:
    """The time columns, setup and solve apart, each header naming its figure: the first call
    and the median of the repeats when every row ran the timing protocol; otherwise the
    in-process call (or "time" when timed and untimed trials mix)."""
    if len(rows) and timed_trials(rows).all():
        return [TIME_MS, SETUP_MS, SPLIT_SOLVE_MS, MEDIAN_MS, MEDIAN_SETUP_MS, MEDIAN_SOLVE_MS]
    what = "time" if len(rows) and timed_trials(rows).any() else "in-process call"
    return [Column("time_s", f"{what} [ms]", scale=1000.0),
            Column("time_setup_s", f"{what}: setup [ms]", scale=1000.0),
            Column("time_solve_s", f"{what}: solve [ms]", scale=1000.0)]


def time_table(ctx: Context, sec: Section, rows: pd.DataFrame, stem: str, caption: str,
               keys: Sequence[str] = ("graph", "method"), memory: bool = False) -> str:
    """The time table: total, setup and solve of the call shown (and of the repeats' median
    in timed trials), and with `memory` the memory rise; columns without data left out."""
    rows = with_time_split(rows)
    columns = [*time_columns(rows), *([RSS] if memory else [])]
    return main_table(ctx, sec, rows, stem, caption, keys, columns)


PRECISION = Column("precision", "precision [-]", better="higher")
RECALL = Column("recall", "recall [-]", better="higher")
REJECTED = Column("n_rejected", "rejected [edges]", better="none")

#: axis labels (with units) of the parameters a config may sweep
PARAMETER_LABELS = {
    "n": "map size n [poses]", "noise_t": "translation noise sigma [m]",
    "noise_r": "rotation noise sigma [rad]", "outliers": "outlier ratio [-]",
    "axis_length": "axis length L [m]", "eps_thres": "eps_thres [m]",
    "delta_req": "delta_req [triangles]", "f_max": "f_max [draws]", "p_thres": "p_thres [-]",
    "gps_every": "poses per GPS fix [poses]", "gps_sigma": "GPS sigma [m]",
    "outlier_iqr_k": "IQR fence k [-]", "outlier_sigma_thres1": "sigma_thres1 [m, rad]",
    "outlier_sigma_thres2": "sigma_thres2 [m, rad]", "noise_spread": "noise spread s [-]",
    "gps_bias_sigma": "GPS bias sigma [m]", "gps_tau": "GPS bias time constant [s]",
}


def parameter_label(column: str) -> str:
    key = column.split(".", 1)[-1]
    return PARAMETER_LABELS.get(key, key)


@dataclass
class Context:
    """Where a section reads from and writes to."""

    results: Results
    """The results folder."""
    out: Path
    """The report folder."""
    prefix: str
    """File-name prefix of this section's tables and figures."""
    statistic: Statistic = "median"
    """Centre and spread of the tables."""

    def name(self, stem: str) -> str:
        return safe_name(f"{self.prefix}-{stem}")

    @property
    def figures(self) -> Path:
        return self.out / "figures"

    @property
    def tables(self) -> Path:
        return self.out / "tables"


@dataclass
class Section:
    """A finished section."""

    title: str
    """Heading."""
    blocks: list[str] = field(default_factory=list)
    """Markdown blocks, in order."""
    claims: list[Claim] = field(default_factory=list)
    """Claims judged here (reproduce only)."""
    figures: int = 0
    """How many figures it drew."""
    tables: int = 0
    """How many tables it wrote."""


def add_table(ctx: Context, sec: Section, table: Table) -> str:
    """Write the table (md, csv, tex), append it to the section; returns its file stem."""
    table.write(ctx.tables)
    sec.tables += 1
    sec.blocks.append(
        f"{table.caption} ([CSV](tables/{table.name}.csv), [LaTeX](tables/{table.name}.tex))"
        f"\n\n{table.markdown()}"
    )
    return f"tables/{table.name}.md"


def add_figure(sec: Section, paths: Sequence[Path], caption: str) -> str:
    """Embed a figure written by `reports.figures`; returns its relative PNG path."""
    png = next(p for p in paths if p.suffix == ".png")
    pdf = next((p for p in paths if p.suffix == ".pdf"), None)
    rel = f"figures/{png.name}"
    link = f" ([PDF](figures/{pdf.name}))" if pdf is not None else ""
    alt = caption.replace("[", "(").replace("]", ")")  # brackets would end the alt text
    sec.blocks.append(f"![{alt}]({rel})\n\n*Figure: {caption}*{link}")
    sec.figures += 1
    return rel


def failures_block(rows: pd.DataFrame) -> str | None:
    """A line listing failed trials per method (None when none failed)."""
    if "status" not in rows:
        return None
    bad = rows[rows["status"] == "failed"]
    if bad.empty:
        return None
    parts = []
    for method, group in bad.groupby("method", sort=False):
        err = str(group["error"].dropna().iloc[0]) if group["error"].notna().any() else ""
        parts.append(f"{method} ({len(group)}: {err[:120]})")
    return "Failed trials (not in the statistics): " + "; ".join(parts) + "."


def main_table(ctx: Context, sec: Section, rows: pd.DataFrame, stem: str, caption: str,
               keys: Sequence[str] = ("graph", "method"),
               columns: Sequence[Column] | None = None) -> str:
    """The usual accuracy and time table; columns without data are left out."""
    rows = with_shown_figures(rows)
    cols = [c for c in (columns or (ATE, F_RATIO, F_TRUTH, TOTAL_MS))
            if c.key in rows and pd.to_numeric(rows[c.key], errors="coerce").notna().any()]
    table = aggregate(rows, list(keys), cols, ctx.name(stem), caption, ctx.statistic,
                      bold_within=[k for k in keys if k != "method"][:1])
    return add_table(ctx, sec, table)


def accuracy_metric(rows: pd.DataFrame) -> Column:
    """ATE when there is any, else f/f*."""
    ate = pd.to_numeric(rows.get("ate_rmse"), errors="coerce")
    return ATE if ate is not None and ate.notna().any() else F_RATIO


def parameter_figures(ctx: Context, sec: Section, rows: pd.DataFrame, swept: Sequence[str],
                      metric: Column, stem: str) -> None:
    """Metric against each swept parameter, one figure per graph base; error bars IQR."""
    ok = ok_rows(rows)
    for col in swept:
        numeric = pd.to_numeric(ok[col], errors="coerce")
        if numeric.isna().all():
            continue
        data = ok.assign(**{col: numeric})
        series = "method_base" if col.startswith("set.") else "method"
        for gbase, g in data.groupby("graph_base", sort=False):
            swept_rows = g[g[col].notna()]
            if swept_rows[col].nunique() < 2:
                continue
            refs = g[g[col].isna()] if col.startswith("set.") else None
            values = swept_rows[col]
            positive = values[values > 0]
            spread = float(values.max() / positive.min()) if len(positive) else 1.0
            key = col.split(".", 1)[1]
            paths = figures.metric_vs_parameter(
                swept_rows, col, metric.key, series, parameter_label(col), metric.title,
                ctx.figures, ctx.name(f"{stem}-{gbase}-{key}"), title=f"{gbase}",
                logx=bool((values > 0).all()) and spread >= 30,
                logy=metric.key in ("ate_rmse", "f_ratio", "opt_ate_rmse"),
                references=refs if refs is not None and len(refs) else None,
                symlogx=bool((values == 0).any()) and spread >= 30)
            add_figure(sec, paths, f"{metric.title} against {parameter_label(col)} on {gbase} "
                       f"(median and inter-quartile range over seeds; dashed: methods without "
                       f"the parameter, their median)")


def trajectory_figure(ctx: Context, sec: Section, rows: pd.DataFrame, stem: str,
                      methods: Sequence[str] | None = None, max_methods: int = 6) -> None:
    """Truth and each method's aligned estimate on the first graph and seed that has both."""
    from linslam.metrics import align
    from reports.data import estimate_graph, reference_poses

    ok = ok_rows(rows)
    if ok.empty or "trial_id" not in ok:
        return
    for (graph, seed), g in ok.groupby(["graph", "seed"], sort=False):
        truth = reference_poses(ctx.results, g.iloc[0])
        if truth is None:
            continue
        estimates: dict[str, tuple[str, np.ndarray]] = {}
        for _, r in g.iterrows():
            if methods is not None and r["method"] not in methods:
                continue
            est = estimate_graph(ctx.results, r)
            if est is None or est.initial is None or len(est.initial) != len(truth):
                continue
            estimates[str(r["method"])] = (str(r["method_base"]),
                                          align(est.initial, truth).apply(est.initial))
            if len(estimates) >= max_methods:
                break
        if not estimates:
            continue
        what = "truth" if pd.notna(g.iloc[0].get("truth_file")) else "best-known optimum"
        paths = figures.trajectories(
            truth, estimates, ctx.figures, ctx.name(f"{stem}-traj"),
            title=f"Estimates against the {what} per method, {graph_title(g)}, seed {seed}",
            reference_label=what)
        add_figure(sec, paths, f"Trajectories on {graph} (seed {seed}), one panel per method: "
                   f"the {what} in grey and the method's estimate after SE(2) alignment to it, "
                   "coloured by each pose's position error (one colour scale for all panels, "
                   "up to the 99th percentile of all errors: linear from 0, or logarithmic "
                   "from the 1st percentile where the errors span two decades)")
        return


def graph_title(rows: pd.DataFrame) -> str:
    """The graph of `rows` for a title: its label and size ("intel, 1,728 poses"); several
    graphs are counted."""
    graphs = list(dict.fromkeys(map(str, rows["graph"]))) if "graph" in rows else []
    if len(graphs) != 1:
        return f"{len(graphs)} graphs"
    poses = pd.to_numeric(rows.get("poses"), errors="coerce")
    sizes = sorted({int(v) for v in poses.dropna()}) if poses is not None else []
    return f"{graphs[0]}, {sizes[0]:,} poses" if len(sizes) == 1 else graphs[0]


def distribution_figure(ctx: Context, sec: Section, rows: pd.DataFrame, column: Column,
                        stem: str, title: str, caption: str, panels: str | None = "graph"
                        ) -> None:
    """Each trial's value of `column` (in the column's unit) per method, a box and a point per
    trial, one panel per graph (`figures.distributions`); nothing without data."""
    values = pd.to_numeric(rows.get(column.key), errors="coerce")
    if values is None or not values.notna().any():
        return
    shown = rows.assign(**{column.key: values * column.scale})
    paths = figures.distributions(shown, column.key, column.title, ctx.figures, ctx.name(stem),
                                  title=title, panels=panels)
    n = int(values.notna().sum())
    add_figure(sec, paths, f"{caption}: each point one trial ({n} in all), the box its "
               "median and inter-quartile range, whiskers to the furthest trial within 1.5 "
               "IQR; log axis only where the values span two decades")


def precision_recall_figure(ctx: Context, sec: Section, rows: pd.DataFrame, stem: str,
                            title: str) -> None:
    """Each trial's (recall, precision) of its rejected edges, when the trials' points differ;
    when they all coincide a line saying where (the table holds the values)."""
    ok = ok_rows(rows)
    if not {"precision", "recall"} <= set(ok.columns) or not ok["recall"].notna().any():
        return
    if figures.distinct_points(ok, ("recall", "precision")) >= 2:
        paths = figures.precision_recall(ok, ctx.figures, ctx.name(stem), title=title)
        add_figure(sec, paths, "Precision and recall of each trial's rejected edges against "
                   "the injected outliers, one marker per trial")
        return
    point = ok[["recall", "precision"]].apply(pd.to_numeric, errors="coerce").dropna().iloc[0]
    methods = ", ".join(dict.fromkeys(map(str, ok.loc[ok["recall"].notna(), "method"])))
    sec.blocks.append(f"Precision and recall of the rejected edges: every trial that removes "
                      f"edges ({methods}) has recall {point['recall']:.3g} and precision "
                      f"{point['precision']:.3g} (the table's columns; no figure of one point).")


MEMORY_CAPTION = ("peak resident memory of each trial's first call above the process's level "
                  "just before it, against poses (log-log), slope per method; a rise below the "
                  "reading's resolution is shown as that resolution, not 0")


def time_and_memory_against_poses(
    ctx: Context, sec: Section, ok: pd.DataFrame, stem: str, title: str, time_caption: str
) -> tuple[dict[str, float], dict[str, float]]:
    """The median time (`time_s`: the first call, or total_s untimed) against poses (log-log,
    slopes) and, where the rows have it, the memory rise against poses; returns the time and
    memory slopes per method. The time caption gets what was timed (`timing_note`)."""
    ok = with_shown_figures(ok)
    what = ("time of the first call" if len(ok) and timed_trials(ok).all()
            else "time of one in-process call")
    paths, time_slopes = figures.time_vs_poses(ok, "time_s", f"median {what} [s]", ctx.figures,
                                               ctx.name(f"{stem}time"),
                                               title=f"{title}median {what} against map size")
    add_figure(sec, paths, f"{time_caption} ({timing_note(ok)})")
    memory = pd.to_numeric(ok.get("memory_mb"), errors="coerce")
    if memory is None or not memory.notna().any():
        return time_slopes, {}
    paths, memory_slopes = figures.time_vs_poses(ok, "memory_mb",
                                                 "median memory above pre-solve [MB]",
                                                 ctx.figures, ctx.name(f"{stem}memory"),
                                                 title=f"{title}median memory rise of the "
                                                       "first call against map size")
    caption = f"{title}median {MEMORY_CAPTION}" if title else f"Median {MEMORY_CAPTION}"
    add_figure(sec, paths, caption)
    return time_slopes, memory_slopes


PartBuilder = Callable[[Context, Section, pd.DataFrame], None]
"""Draws one part's rows into a section."""


def part_blocks(ctx: Context, sec: Section, per_part: PartBuilder) -> Section:
    """Each part of the results through `per_part` (a heading per part when there are several,
    its description, its failures; a note for a part with no rows)."""
    rows = ctx.results.rows
    many = rows["part"].nunique() > 1
    for part, prows in rows.groupby("part", sort=False):
        blocks_before = len(sec.blocks)
        desc = ctx.results.part_description(str(part))
        if many:
            sec.blocks.append(f"### Part {part}" + (f"\n\n{desc}" if desc else ""))
        elif desc:
            sec.blocks.append(desc)
        per_part(Context(ctx.results, ctx.out, f"{ctx.prefix}-{part}", ctx.statistic), sec, prows)
        fails = failures_block(prows)
        if fails:
            sec.blocks.append(fails)
        if len(sec.blocks) == blocks_before:
            sec.blocks.append(f"(part {part}: no rows)")
    return sec
