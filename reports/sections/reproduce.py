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
    timed_trials,
    timing_note,
)
from reports.sections.common import (
    ATE,
    ATE_SIM2,
    F_TRUTH,
    PRECISION,
    RECALL,
    REJECTED,
    ROT,
    RPE_1,
    RPE_10,
    RSS,
    SCALE,
    Context,
    Section,
    add_figure,
    distribution_figure,
    failures_block,
    graph_title,
    main_table,
    precision_recall_figure,
    time_and_memory_against_poses,
    time_column,
    time_columns,
    time_table,
    trajectory_figure,
    with_time_split,
)
from reports.tables import Column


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


def _time_label(rows: pd.DataFrame) -> str:
    """What the time of `rows` is, for an axis: the first call, or one in-process call."""
    return ("time of the first call" if len(rows) and timed_trials(rows).all()
            else "time of one in-process call")


def _c1(ctx: Context, sec: Section, rows: pd.DataFrame) -> None:
    rows = with_time_split(rows)
    note = timing_note(rows)
    main_table(ctx, sec, rows, "c1", f"C1: accuracy against the truth, and the time of the call "
               f"that gave it (setup + solve; {note}).",
               columns=(ATE, ATE_SIM2, RPE_1, ROT, F_TRUTH, time_column(rows)))
    time_table(ctx, sec, rows, "c1-time", f"C1: time per graph and method, setup and solve "
               f"apart ({note}).")
    ok = ok_rows(rows)
    what = _time_label(ok)
    time_ms = Column("time_s", f"{what} [ms]", scale=1000.0)
    for graph, g in ok.groupby("graph", sort=False):
        where = graph_title(g)
        distribution_figure(ctx, sec, g, time_ms, f"c1-time-{graph}",
                            f"{what.capitalize()} per method, {where}",
                            f"{what.capitalize()} (setup + solve) per method on {graph} "
                            f"({note})", panels=None)
        distribution_figure(ctx, sec, g, Column("ate_rmse", "ATE against the truth [m]"),
                            f"c1-ate-{graph}", f"ATE against the truth per method, {where}",
                            f"ATE against the truth per method on {graph}", panels=None)
    trajectory_figure(ctx, sec, rows, "c1")


def _c2(ctx: Context, sec: Section, rows: pd.DataFrame) -> None:
    rows = with_time_split(rows)
    main_table(ctx, sec, rows, "c2", f"C2: time ({timing_note(rows)}), setup and solve apart, "
               "and memory (peak resident memory of the first call above the process's level "
               "just before it; timed trials only) against poses.",
               keys=("poses", "method"), columns=(*time_columns(rows), RSS, ATE))
    ok = ok_rows(rows)
    bases = ", ".join(dict.fromkeys(map(str, ok["graph_base"])))
    time_and_memory_against_poses(ctx, sec, ok, "c2-", f"{bases}: ",
                                  f"Median {_time_label(ok)} against poses (log-log), "
                                  "least-squares slope per method in the legend")
    s = slopes(ok, "time_s")
    sec.blocks.append("Time slopes: " + ", ".join(f"{k} {v:.2f}" for k, v in s.items()
                                                   if np.isfinite(v)) + ".")


def _c3(ctx: Context, sec: Section, rows: pd.DataFrame) -> None:
    rows = with_time_split(rows)
    main_table(ctx, sec, rows, "c3", "C3: accuracy against the truth with and without GPS.",
               columns=(ATE, ATE_SIM2, RPE_1, RPE_10, ROT))
    time_table(ctx, sec, rows, "c3-time", f"C3: time per graph and method, setup and solve "
               f"apart ({timing_note(rows)}).")
    ok = ok_rows(rows)
    distribution_figure(ctx, sec, ok, Column("ate_rmse", "ATE against the truth [m]"),
                        "c3-ate-seeds", f"ATE against the truth per method, "
                        f"{graph_title(ok)}", "ATE against the truth per method and graph")
    if "poses" in ok and ok["poses"].nunique() > 1:
        paths = figures.metric_vs_parameter(ok, "poses", "ate_rmse", "method",
                                            "map size n [poses]", "ATE against the truth [m]",
                                            ctx.figures, ctx.name("c3-ate"),
                                            title="ATE against map size per method",
                                            logx=True, logy=True)
        add_figure(sec, paths, "ATE against map size, median and inter-quartile range over "
                   "seeds")
    trajectory_figure(ctx, sec, rows, "c3")


def _c4(ctx: Context, sec: Section, rows: pd.DataFrame) -> None:
    rows = with_time_split(rows)
    main_table(ctx, sec, rows, "c4", "C4: ATE and rejections with and without outlier removal.",
               columns=(ATE, ATE_SIM2, REJECTED, PRECISION, RECALL))
    time_table(ctx, sec, rows, "c4-time", f"C4: time per graph and method, setup and solve "
               f"apart ({timing_note(rows)}).")
    ok = ok_rows(rows)
    # one figure per outlier graph (one outlier policy each): curves are never pooled over them
    for graph, group in ok.groupby(_graph_base(ok), sort=False):
        if "graph.outliers" not in group:
            continue
        data = group.assign(ratio=pd.to_numeric(group["graph.outliers"], errors="coerce"))
        single = data["ratio"].nunique() == 1
        policy = _policy(group)
        where = f"{graph}" + (f" (outlier policy {policy})" if policy else "")
        paths = figures.metric_vs_parameter(
            data, "ratio", "ate_rmse", "method", "outlier ratio [-]",
            "ATE against the truth [m]", ctx.figures, ctx.name(f"c4-ate-{graph}"),
            title=f"ATE against the truth per method, {where}" if single else
            f"ATE against the outlier ratio per method, {where}",
            logy=True)
        add_figure(sec, paths, f"ATE against the truth per method on {where} at the one outlier "
                   "ratio run (each point a trial, box: median and inter-quartile range)"
                   if single else f"ATE against the outlier ratio on {where}, median and "
                   "inter-quartile range over seeds")
        precision_recall_figure(ctx, sec, group, f"c4-pr-{graph}",
                                f"Precision and recall of the rejected edges, {where}")


def _graph_base(rows: pd.DataFrame) -> pd.Series:
    """The graph's label without its sweep suffix ("manhattan-random/outliers=0.1" ->
    "manhattan-random")."""
    if "graph_base" in rows:
        return rows["graph_base"].astype(str)
    return rows["graph"].astype(str).str.split("/", n=1).str[0]


def _policy(rows: pd.DataFrame) -> str:
    """The one outlier policy of these rows, or "" when none or several."""
    if "graph.outlier_policy" not in rows:
        return ""
    values = rows["graph.outlier_policy"].dropna().astype(str).unique()
    return str(values[0]) if len(values) == 1 else ""


def _c5(ctx: Context, sec: Section, rows: pd.DataFrame) -> None:
    main_table(ctx, sec, rows, "c5", "C5: Sim(2) scale error |s - 1| of the estimate.",
               columns=(SCALE, ATE, ATE_SIM2))
    ok = ok_rows(rows)
    distribution_figure(ctx, sec, ok, Column("scale_error", "Sim(2) scale error |s - 1| [-]"),
                        "c5-scale", "Sim(2) scale error per method and graph",
                        "Sim(2) scale error |s - 1| per method, one panel per graph")
    bands = scale_by_distance(ctx, rows)
    if bands:
        seeds = ok["seed"].nunique()
        paths = figures.banded_panels(
            bands, "graph distance from the anchor [edges]",
            "|d_est / d_truth - 1| [-]", ctx.figures, ctx.name("c5-scale-distance"),
            title="Local scale error against graph distance from the anchor, per graph",
            spread=f"inter-quartile range over {seeds} seed{'s' if seeds != 1 else ''}")
        add_figure(sec, paths, "Scale error against graph distance (hops) from the anchor, one "
                   "panel per graph: per pose |(distance to the anchor in the estimate) / (in "
                   "the truth) - 1|; per trial its median in each bin of hops (bins: quantiles "
                   "of the hops of all trials on the graph, drawn at the bin's median hop), the "
                   f"line the median over seeds and the band their inter-quartile range "
                   f"({seeds} seed{'s' if seeds != 1 else ''}: with one seed the band is a "
                   "line)")


def scale_by_distance(ctx: Context, rows: pd.DataFrame,
                      bins: int = 12) -> dict[str, dict[str, figures.Band]]:
    """Per graph and method: the local scale error against hops from the anchor, binned by
    the quantiles of the graph's hops (all its trials pooled), as the median over seeds of
    each trial's per-bin median with the seeds' inter-quartile range."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import shortest_path

    per_trial: list[pd.DataFrame] = []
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
        per_trial.append(pd.DataFrame({
            "graph": str(r["graph"]), "method": str(r["method"]), "seed": r["seed"],
            "hops": hops[keep], "error": np.abs(d_est[keep] / d_true[keep] - 1.0)}))
        base_of[str(r["method"])] = str(r["method_base"])
    if not per_trial:
        return {}
    poses = pd.concat(per_trial, ignore_index=True)
    out: dict[str, dict[str, figures.Band]] = {}
    for graph, g in poses.groupby("graph", sort=False):
        if len(g) < bins:
            continue
        edges = np.unique(np.quantile(g["hops"], np.linspace(0, 1, bins + 1)))
        if len(edges) < 2:
            continue
        g = g.assign(bin=np.clip(np.searchsorted(edges, g["hops"], side="right") - 1, 0,
                                 len(edges) - 2))
        centres = g.groupby("bin")["hops"].median()
        per_seed = g.groupby(["method", "seed", "bin"], sort=False)["error"].median()
        curves: dict[str, figures.Band] = {}
        for method, m in per_seed.groupby(level="method", sort=False):
            by_bin = m.groupby(level="bin")
            q = pd.DataFrame({"low": by_bin.quantile(0.25), "centre": by_bin.median(),
                              "high": by_bin.quantile(0.75)}).sort_index()
            x = centres.loc[q.index].to_numpy(dtype=float)
            curves[str(method)] = figures.Band(base_of[str(method)], x,
                                               q["centre"].to_numpy(dtype=float),
                                               q["low"].to_numpy(dtype=float),
                                               q["high"].to_numpy(dtype=float))
        out[str(graph)] = curves
    return out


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
