"""Sections for the sweeps: noise, outliers, scaling, initialization, real, the ablations, and
a generic one for any other config. An ablation part (`ablation_part`, also the generic
section's) is an interval table per knob, its curves per cell and conclusions computed from
that table (`reports.ablation`); the studies draw the same per-cell curves without a
conclusion."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from reports import ablation, figures
from reports.data import ok_rows, timing_note, with_shown_figures
from reports.sections.common import (
    ATE,
    F_RATIO,
    MEDIAN_MS,
    PRECISION,
    RECALL,
    REJECTED,
    ROT,
    RSS,
    SOLVE_MS,
    TOTAL_MS,
    Context,
    Section,
    accuracy_metric,
    add_figure,
    add_table,
    failures_block,
    main_table,
    part_blocks,
    time_and_memory_against_poses,
    time_column,
    trajectory_figure,
)
from reports.tables import Column, aggregate, md_cell


def ablation_part(ctx: Context, sec: Section, rows: pd.DataFrame, metric: Column,
                  columns: Sequence[Column], caption: str) -> None:
    """An ablation part: the interval table of every knob, its curves per cell (never pooled
    across graphs or conditions) and the conclusions computed from that table
    (`reports.ablation`)."""
    ok = with_shown_figures(ok_rows(rows))
    cols = [c for c in columns
            if c.key in ok and pd.to_numeric(ok[c.key], errors="coerce").notna().any()]
    if metric not in cols and metric.key in ok:
        cols.insert(0, metric)
    if ok.empty or not cols:
        return
    add_table(ctx, sec, ablation.interval_table(ok, cols, ctx.name("table"), caption))
    for fig in ablation.curve_figures(ok, metric, ctx.figures, ctx.name("curve")):
        add_figure(sec, fig.paths, fig.caption)
    sec.blocks.append(ablation.conclusions_block(ablation.conclusions(ok, metric), metric))


def generic(ctx: Context, title: str) -> Section:
    """Per part: every knob's interval table, its curves per cell and the conclusions."""
    sec = Section(title)

    def per_part(c: Context, s: Section, rows: pd.DataFrame) -> None:
        ablation_part(c, s, rows, accuracy_metric(rows),
                      (ATE, ROT, F_RATIO, TOTAL_MS, PRECISION, RECALL),
                      "Accuracy and time per graph, variant and knob value.")

    return part_blocks(ctx, sec, per_part)


def gps_triangles(ctx: Context, title: str) -> Section:
    """As `generic` (the ATE against delta_req figure among the curves)."""
    sec = generic(ctx, title)
    if "set.delta_req" not in ctx.results.rows:
        sec.blocks.append("(no delta_req sweep in these results)")
    return sec


def seed_curves(ctx: Context, sec: Section, rows: pd.DataFrame, metric: Column,
                knobs: Sequence[str] | None = None) -> None:
    """The metric against each knob per cell, with its interval over seeds (no conclusion:
    for a study's conditions, such as the noise level, "best" means nothing)."""
    for fig in ablation.curve_figures(ok_rows(rows), metric, ctx.figures, ctx.name("curve"),
                                      knobs):
        add_figure(sec, fig.paths, fig.caption)


def noise(ctx: Context, title: str) -> Section:
    sec = Section(title)

    def per_part(c: Context, s: Section, rows: pd.DataFrame) -> None:
        main_table(c, s, rows, "table", "ATE against the truth per noise level and method.",
                   columns=(ATE, ROT, TOTAL_MS))
        seed_curves(c, s, rows, ATE)
        trajectory_figure(c, s, rows, "noise")

    return part_blocks(ctx, sec, per_part)


def outliers(ctx: Context, title: str) -> Section:
    sec = Section(title)

    def per_part(c: Context, s: Section, rows: pd.DataFrame) -> None:
        ok = ok_rows(rows)
        keys = [k for k in ("graph.outlier_policy", "graph.outliers") if k in ok]
        main_table(c, s, rows, "table", "ATE and rejections per policy, ratio and method.",
                   keys=(*keys, "method"),
                   columns=(ATE, REJECTED, PRECISION, RECALL, TOTAL_MS))
        seed_curves(c, s, rows, ATE, ["graph.outliers"])
        if {"precision", "recall"} <= set(ok.columns) and ok["recall"].notna().any():
            paths = figures.precision_recall(ok, c.figures, c.name("pr"))
            add_figure(s, paths, "Precision and recall of each trial's rejected edges against "
                       "the injected-outlier labels, per method")

    return part_blocks(ctx, sec, per_part)


def scaling(ctx: Context, title: str) -> Section:
    sec = Section(title)

    def per_part(c: Context, s: Section, rows: pd.DataFrame) -> None:
        ok = ok_rows(rows)
        main_table(c, s, rows, "table", f"Time ({timing_note(rows)}; the solve column is the "
                   "same call's solve phase) and memory (peak resident memory of the first call "
                   "above the process's level just before it) against poses.",
                   keys=("poses", "method"),
                   columns=(time_column(rows), MEDIAN_MS, SOLVE_MS, RSS, ATE))
        sl, ml = time_and_memory_against_poses(
            c, s, ok, "", "", "Median time against poses (log-log); least-squares slope "
            "of log time on log poses per method in the legend")
        lines = ["| method | time slope | memory slope | largest n solved |", "|---|---|---|---|"]
        for m in sl:
            largest = ok[ok["method"] == m]["poses"].max()
            lines.append(f"| {md_cell(m)} | {sl[m]:.2f} | {ml.get(m, float('nan')):.2f} | "
                         f"{md_cell(largest)} |")
        s.blocks.append("Fitted log-log slopes (over the per-size medians):\n\n" + "\n".join(lines))

    # one figure over every part: the parts of `scaling` are ranges of the same sweep
    parts = ctx.results.rows["part"].unique()
    if len(parts) > 1:
        sec.blocks.append("Parts: " + ", ".join(
            f"{p} ({ctx.results.part_description(str(p)) or 'no description'})" for p in parts)
            + ". The table and figures below pool them.")
    per_part(ctx, sec, ctx.results.rows)
    fails = failures_block(ctx.results.rows)
    if fails:
        sec.blocks.append(fails)
    return sec


#: a trial reached the best-known minimum when f/f* <= 1 + REACHED_TOL ...
REACHED_TOL = 1e-4
#: ... and its ATE against that minimum's poses is at most this (metres): distinct minima can
#: lie within 0.02 % in cost and tens of metres apart
REACHED_ATE = 0.05


def initialization(ctx: Context, title: str) -> Section:
    sec = Section(title)

    def per_part(c: Context, s: Section, rows: pd.DataFrame) -> None:
        ok = ok_rows(rows).copy()
        noise_col = next((k for k in ("graph.noise_r", "graph.noise_t") if k in ok), None)
        ratio = pd.to_numeric(ok["f_ratio"], errors="coerce")
        opt_ate = pd.to_numeric(ok.get("opt_ate_rmse", pd.Series(np.nan, index=ok.index)),
                                errors="coerce")
        ok["reached"] = (ratio <= 1 + REACHED_TOL) & ~(opt_ate > REACHED_ATE)
        keys = ([noise_col] if noise_col else []) + ["method"]
        table = aggregate(
            ok.assign(reached=ok["reached"].astype(float)), keys,
            (Column("reached", "reached f* [share]", better="higher"), F_RATIO,
             Column("opt_ate_rmse", "ATE vs optimum [m]"), ATE, TOTAL_MS),
            c.name("table"),
            f"LM from each start: share of trials that reached the best-known minimum (f/f* at "
            f"most 1 + {REACHED_TOL:g} and ATE against its poses at most {REACHED_ATE:g} m), "
            "f/f*, ATE against the truth, and total time including the initializer.", "mean",
            bold_within=keys[:-1])
        add_table(c, s, table)
        if noise_col:
            data = ok.assign(reached=ok["reached"].astype(float),
                             x=pd.to_numeric(ok[noise_col], errors="coerce"))
            fig = figures.metric_vs_parameter(data, "x", "reached", "method",
                                              "rotation noise sigma [rad]" if "noise_r" in
                                              noise_col else "translation noise sigma [m]",
                                              "reached f* [share of seeds]", c.figures,
                                              c.name("reached"), title="LM from each start",
                                              statistic="mean")
            add_figure(s, fig, "Share of seeds where LM reaches the best-known minimum, per "
                       "start, against noise (bars: standard error of the share)")
            fig = figures.metric_vs_parameter(data, "x", "total_s", "method", "noise",
                                              "total time [s]", c.figures, c.name("time"),
                                              title="time", logy=True)
            add_figure(s, fig, "Total time (initializer + LM) against noise, per start")

    return part_blocks(ctx, sec, per_part)
