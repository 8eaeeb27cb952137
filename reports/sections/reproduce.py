"""The `reproduce` section: one subsection per claim C1-C5, each with its table, figure and
verdict (rules in `reports.claims`).

`PARTS` is the one place that names the parts (c1 ... c5) a reproduce config's [[parts]] use:
each name with its builder and its judge. Any other part gets a plain table and no verdict.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from reports import figures
from reports.claims import (
    Claim,
    claim_block,
    judge_c1,
    judge_c2,
    judge_c3,
    judge_c4,
    judge_c5,
    slopes,
)
from reports.data import (
    estimate_graph,
    ok_rows,
    one_line,
    reference_poses,
    timing_note,
    with_shown_figures,
)
from reports.sections.common import (
    ATE,
    F_TRUTH,
    MEDIAN_MS,
    PRECISION,
    RECALL,
    ROT,
    RSS,
    SCALE,
    TOTAL_MS,
    Context,
    Section,
    add_figure,
    failures_block,
    main_table,
    time_and_memory_against_poses,
    time_column,
    trajectory_figure,
)


def build(ctx: Context, title: str) -> Section:
    rows = ctx.results.rows
    sec = Section(title)
    for part, prows in rows.groupby("part", sort=False):
        part = str(part)
        sub = Section(f"{part.upper()}")
        desc = ctx.results.part_description(part)
        if desc:
            sub.blocks.append(desc)
        first_figure = len(sub.blocks)
        known = PARTS.get(part)
        if known is not None:
            known.build(ctx, sub, prows)
        else:
            main_table(ctx, sub, prows, part, f"Part {part}.")
        fails = failures_block(prows)
        if fails:
            sub.blocks.append(fails)
        if known is not None:
            claim = known.judge(prows)
            figs = [b.split("](", 1)[1].split(")", 1)[0] for b in sub.blocks[first_figure:]
                    if b.startswith("![")]
            claim = replace(claim, figures=figs,
                            variant=one_line(ctx.results.spec.get("variant", "full")))
            sub.blocks.insert(0, claim_block(claim))
            sec.claims.append(claim)
        sec.blocks.append(f"### {sub.title}\n\n" + "\n\n".join(sub.blocks))
        sec.figures += sub.figures
        sec.tables += sub.tables
    return sec


def _c1(ctx: Context, sec: Section, rows: pd.DataFrame) -> None:
    rows = with_shown_figures(rows)
    note = timing_note(rows)
    main_table(ctx, sec, rows, "c1", f"C1: accuracy against the truth and time (setup + solve; "
               f"{note}).", columns=(ATE, ROT, F_TRUTH, time_column(rows), MEDIAN_MS))
    ok = ok_rows(rows)
    graphs = list(dict.fromkeys(ok["graph"]))
    methods = list(dict.fromkeys(ok["method"]))
    for col, label, stem, caption in (
            ("time_s", f"{time_column(rows).title.replace('[ms]', '[s]')} (median)", "c1-time",
             f" ({note})"),
            ("ate_rmse", "ATE against truth [m] (median)", "c1-ate", "")):
        table = ok.pivot_table(index="graph", columns="method", values=col, aggfunc="median")
        paths = figures.grouped_bars(table, graphs, methods, label, ctx.figures, ctx.name(stem),
                                     title="C1")
        add_figure(sec, paths, f"C1: {label} per graph and method{caption}")
    trajectory_figure(ctx, sec, rows, "c1")


def _c2(ctx: Context, sec: Section, rows: pd.DataFrame) -> None:
    rows = with_shown_figures(rows)
    main_table(ctx, sec, rows, "c2", f"C2: time ({timing_note(rows)}) and memory (peak resident "
               "memory of the first call above the process's level just before it; timed "
               "trials only) against poses.",
               keys=("poses", "method"), columns=(time_column(rows), MEDIAN_MS, RSS, ATE))
    ok = ok_rows(rows)
    time_and_memory_against_poses(ctx, sec, ok, "c2-", "C2: ", "C2: median time against "
                                  "poses (log-log), least-squares slope per method in the legend")
    s = slopes(ok, "time_s")
    sec.blocks.append("Time slopes: " + ", ".join(f"{k} {v:.2f}" for k, v in s.items()
                                                   if np.isfinite(v)) + ".")


def _c3(ctx: Context, sec: Section, rows: pd.DataFrame) -> None:
    main_table(ctx, sec, rows, "c3", "C3: ATE against the truth with and without GPS.",
               columns=(ATE, ROT, TOTAL_MS))
    ok = ok_rows(rows)
    if "poses" in ok and ok["poses"].nunique() > 1:
        paths = figures.metric_vs_parameter(ok, "poses", "ate_rmse", "method", "poses n",
                                            "ATE [m]", ctx.figures, ctx.name("c3-ate"),
                                            title="C3", logx=True, logy=True)
        add_figure(sec, paths, "C3: ATE against map size, median and IQR over seeds")
    trajectory_figure(ctx, sec, rows, "c3")


def _c4(ctx: Context, sec: Section, rows: pd.DataFrame) -> None:
    main_table(ctx, sec, rows, "c4", "C4: ATE and rejections with and without outlier removal.",
               columns=(ATE, PRECISION, RECALL, TOTAL_MS))
    ok = ok_rows(rows)
    if "graph.outliers" in ok:
        data = ok.assign(ratio=pd.to_numeric(ok["graph.outliers"], errors="coerce"))
        paths = figures.metric_vs_parameter(data, "ratio", "ate_rmse", "method",
                                            "outlier ratio [-]", "ATE [m]", ctx.figures,
                                            ctx.name("c4-ate"), title="C4", logy=True)
        add_figure(sec, paths, "C4: ATE against the outlier ratio, median and IQR over seeds")
    if {"precision", "recall"} <= set(ok.columns) and ok["recall"].notna().any():
        paths = figures.precision_recall(ok, ctx.figures, ctx.name("c4-pr"), title="C4")
        add_figure(sec, paths, "C4: precision and recall of each trial's rejected edges")


def _c5(ctx: Context, sec: Section, rows: pd.DataFrame) -> None:
    main_table(ctx, sec, rows, "c5", "C5: Sim(2) scale error |s - 1| of the estimate.",
               columns=(SCALE, ATE))
    curves = scale_by_distance(ctx, rows)
    if curves:
        paths = figures.binned_curves(curves, "graph distance from the anchor [edges]",
                                      "median |d_est / d_truth - 1| [-]", ctx.figures,
                                      ctx.name("c5-scale-distance"), title="C5", logy=True)
        add_figure(sec, paths, "C5: scale error against graph distance (hops) from the anchor: "
                   "per pose |(distance to the anchor in the estimate) / (in the truth) - 1|, "
                   "median per distance bin over all graphs and seeds")



@dataclass(frozen=True)
class Part:
    """A part of the reproduce config the section knows."""

    build: Callable[[Context, Section, pd.DataFrame], None]
    """Its tables and figures, from the part's rows."""
    judge: Callable[[pd.DataFrame], Claim]
    """Its claim's verdict, from the same rows (`reports.claims`)."""


PARTS: dict[str, Part] = {
    "c1": Part(_c1, judge_c1),
    "c2": Part(_c2, judge_c2),
    "c3": Part(_c3, judge_c3),
    "c4": Part(_c4, judge_c4),
    "c5": Part(_c5, judge_c5),
}
"""Part name -> its builder and judge."""

def scale_by_distance(ctx: Context, rows: pd.DataFrame,
                      bins: int = 12) -> dict[str, tuple[str, np.ndarray, np.ndarray]]:
    """Per method: bin centres (hops from the anchor) and the median local scale error."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import shortest_path

    per_method: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    base_of: dict[str, str] = {}
    for _, r in ok_rows(rows).iterrows():
        est = estimate_graph(ctx.results, r)
        truth = reference_poses(ctx.results, r)
        if est is None or est.initial is None or truth is None or len(truth) != est.n_poses:
            continue
        a = est.anchor
        adj = sp.coo_matrix((np.ones(est.n_edges), (est.i, est.j)), shape=(est.n_poses,) * 2)
        hops = shortest_path(adj, directed=False, unweighted=True, indices=a)
        d_est = np.hypot(*(est.initial[:, :2] - est.initial[a, :2]).T)
        d_true = np.hypot(*(truth[:, :2] - truth[a, :2]).T)
        keep = (d_true > 1.0) & np.isfinite(hops)
        per_method.setdefault(str(r["method"]), []).append(
            (hops[keep], np.abs(d_est[keep] / d_true[keep] - 1.0)))
        base_of[str(r["method"])] = str(r["method_base"])
    curves = {}
    for method, parts in per_method.items():
        h = np.concatenate([p[0] for p in parts])
        e = np.concatenate([p[1] for p in parts])
        if len(h) < bins:
            continue
        edges = np.unique(np.quantile(h, np.linspace(0, 1, bins + 1)))
        idx = np.clip(np.searchsorted(edges, h, side="right") - 1, 0, len(edges) - 2)
        centres, med = [], []
        for k in range(len(edges) - 1):
            sel = idx == k
            if sel.any():
                centres.append(float(np.median(h[sel])))
                med.append(float(np.median(e[sel])))
        curves[method] = (base_of[method], np.array(centres), np.array(med))
    return curves

