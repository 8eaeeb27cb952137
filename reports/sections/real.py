"""The `real` section: real (and optimum-scored) graphs against their best-known optimum.

Per part: the benchmark table in the field's form (`reports.benchmark`: data set, poses, edges,
loop closures, f*, and per method the time of the first call and the repeat median, each as
setup + solve, f/f*, ATE against the optimum, RPE(1), RPE(10)), evo's error statistics of each
trial's APE and RPE(1) against the optimum, the per-pose error along the trajectory per graph,
f/f* - 1 and time per graph and method as bars, and the trajectories of one graph.

After the parts (`reports.baselines`): per baseline knob swept (one method's settings within a
part), its registry default beside the setting a stated rule picks, and whether `shonan+lm`
reached the best-known optimum on each graph.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from reports import figures
from reports.baselines import (
    OPTIMUM_METHOD,
    OPTIMUM_RTOL,
    PICK_RULE,
    knob_sentence,
    knob_table,
    knobs,
    optimum_lines,
)
from reports.benchmark import (
    TrialErrors,
    benchmark_table,
    benchmark_values,
    loop_closures,
    statistics_table,
    statistics_values,
    trial_errors,
)
from reports.data import estimate_graph, ok_rows, optimum_poses, timed_trials, timing_note
from reports.sections.common import (
    Context,
    Section,
    add_figure,
    part_blocks,
    trajectory_figure,
)
from reports.tables import TextTable

ERROR_FLOOR = 1e-9
"""Per-pose errors below this (m) are drawn at it (the error axis is logarithmic)."""


def build(ctx: Context, title: str) -> Section:
    """The section: one block per part of the results (a heading each when there are several)."""
    sec = part_blocks(ctx, Section(title), _part)
    rows = ctx.results.rows
    _best_settings(ctx, sec, rows)
    return sec


def _best_settings(ctx: Context, sec: Section, rows: pd.DataFrame) -> None:
    """Each knob's default beside the rule's pick, a sentence per knob, and whether
    `OPTIMUM_METHOD` reached the best-known optimum per graph (nothing when neither has rows)."""
    found = knobs(rows)
    reached = optimum_lines(rows)
    if not found and not reached:
        return
    sec.blocks.append("### Each baseline's best setting beside its default")
    if found:
        ok = ok_rows(rows)
        timed = len(ok) > 0 and bool(timed_trials(ok).all())
        time_what = "first call" if timed else "in-process time (untimed)"
        table = knob_table(
            found, ctx.name("best-settings"),
            "Each baseline knob swept (one method's settings within a part): its default (the "
            "setting that leaves the method's registry default config unchanged) and the "
            f"setting the rule picks: {PICK_RULE}. Cells: medians over the setting's solved "
            "trials (a generated graph has one graph per seed) of f/f* and of the ATE against "
            "the optimum's poses after SE(2) alignment; of the time over the (graph, seed) "
            "pairs every setting that solved them all solved (the pairs the rule compares; "
            f"{timing_note(ok)}); graphs solved: graphs on which every seed was solved, of "
            "those the knob was run on.",
            "first call [ms]" if timed else "in-process time [ms] (untimed)")
        _add(ctx, sec, table)
        sec.blocks.append("\n".join(f"- {knob_sentence(k, time_what)}" for k in found))
    if reached:
        sec.blocks.append(
            f"Whether {OPTIMUM_METHOD} reached the best-known optimum f* on each graph "
            f"(f/f* <= 1 + {OPTIMUM_RTOL:g} on every trial):\n\n" + "\n".join(reached))


def _labelled(rows: pd.DataFrame) -> pd.DataFrame:
    """`rows` with " (flat optimum)" after the graph label of graphs whose optimum is flat
    (their ATE against it is unreliable)."""
    data = rows.copy()
    if "flat_optimum" in data:
        flat = data["flat_optimum"].astype(str).str.lower() == "true"
        data["graph"] = np.where(flat, data["graph"].astype(str) + " (flat optimum)",
                                 data["graph"].astype(str))
    return data


def _errors(ctx: Context, ok: pd.DataFrame) -> tuple[list[TrialErrors], dict[str, int]]:
    """Each trial's per-pose errors against its graph's optimum (trials without a readable
    estimate or optimum are left out), and each trial's loop closures (by trial id)."""
    errors: list[TrialErrors] = []
    loops: dict[str, int] = {}
    for _, r in ok.iterrows():
        est = estimate_graph(ctx.results, r)
        if est is None:
            continue
        graph = str(r["graph"])
        loops[str(r["trial_id"])] = loop_closures(est)
        ref = optimum_poses(ctx.results, r)
        if est.initial is None or ref is None or ref.shape != est.initial.shape:
            continue
        errors.append(trial_errors(graph, str(r["method"]), int(r["seed"]), est.initial, ref,
                                   str(r.get("method_base") or r["method"])))
    return errors, loops


def _part(ctx: Context, sec: Section, rows: pd.DataFrame) -> None:
    ok = _labelled(ok_rows(rows))
    if ok.empty:
        return
    errors, loops = _errors(ctx, ok)
    timed = len(ok) > 0 and bool(timed_trials(ok).all())
    bench = benchmark_table(
        benchmark_values(ok, loops), ctx.name("benchmark"),
        "Benchmark against the best-known optimum f* (GTSAM's cost 0.5 sum e^T I e at the "
        "lowest minimum LM reached from several starts): per data set its poses, edges, loop "
        "closures (edges that are not odometry) and f*; per method the time "
        f"({timing_note(ok)}), each time split into setup + solve, f/f*, ATE against the "
        "optimum's poses after SE(2) alignment, and RPE(1) and RPE(10) (relative pose errors over "
        "steps of that many poses) against them "
        "(translation, every overlapping pair). Cells: median over trials (n per row; a "
        "generated graph has one graph per seed); the lowest time, f/f*, ATE and RPEs of each "
        "data set in bold. A data set "
        "marked \"flat optimum\" has a cost surface so flat that ATE against its optimum is "
        "unreliable; f/f* is the figure to read there.",
        "first call [ms]" if timed else "time [ms]")
    _add(ctx, sec, bench)
    if errors:
        stats = statistics_table(
            statistics_values(errors), ctx.name("evo-statistics"),
            "Error statistics in evo's form against the best-known optimum: APE (translation "
            "part, after SE(2) alignment of the estimate onto the optimum; what `evo_ape "
            "--align` gives) over every pose, and RPE (translation part, delta 1 pose, "
            "`evo_rpe --all_pairs --delta 1 --delta_unit f`) over every pair; std is the "
            "population standard deviation, as evo's. A trial's rmse is its ATE and RPE(1) "
            "against the optimum (the benchmark table's cells are their medians over trials).")
        _add(ctx, sec, stats)
        for graph in dict.fromkeys(e.graph for e in errors):
            seed = next(e.seed for e in errors if e.graph == graph)
            paths = _ate_over_trajectory(
                [e for e in errors if e.graph == graph and e.seed == seed], ctx.figures,
                ctx.name(f"ate-pose-{graph}"), f"{graph}, seed {seed}")
            add_figure(sec, paths, f"APE of each pose against the best-known optimum on {graph} "
                       f"(seed {seed}; after SE(2) alignment; log scale, errors below "
                       f"{ERROR_FLOOR:g} m drawn at it), per method, against the pose index")
    graphs = list(dict.fromkeys(ok["graph"]))
    methods = list(dict.fromkeys(ok["method"]))
    ok = ok.assign(excess=np.maximum(pd.to_numeric(ok["f_ratio"], errors="coerce") - 1.0,
                                     1e-12))
    for col, label, stem in (("excess", "f/f* - 1 [-] (median; floor 1e-12)", "fratio"),
                             ("total_s", "total time [s] (median)", "time")):
        table = ok.pivot_table(index="graph", columns="method", values=col, aggfunc="median")
        paths = figures.grouped_bars(table, graphs, methods, label, ctx.figures, ctx.name(stem))
        add_figure(sec, paths, f"{label} per real graph and method")
    trajectory_figure(ctx, sec, rows, "real")


def _add(ctx: Context, sec: Section, table: TextTable) -> None:
    """Write the table (md, csv, tex) and append it, with links to its CSV and LaTeX."""
    table.write(ctx.tables)
    sec.tables += 1
    sec.blocks.append(f"{table.caption} ([CSV](tables/{table.name}.csv), "
                      f"[LaTeX](tables/{table.name}.tex))\n\n{table.markdown()}")


def _ate_over_trajectory(errors: list[TrialErrors], folder: Path, name: str,
                         title: str) -> list[Path]:
    """`figures.ate_over_trajectory` of the trials' per-pose APE, floored at ERROR_FLOOR on a
    logarithmic axis (an estimate at the optimum has errors of exactly 0)."""
    n = max(len(e.ape) for e in errors)
    series = {e.method: (e.base or e.method, np.maximum(e.ape, ERROR_FLOOR)) for e in errors
              if len(e.ape) == n}
    return figures.ate_over_trajectory(np.arange(n, dtype=float), series, folder, name,
                                       title=title, log=True)
