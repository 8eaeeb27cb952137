"""The `knobs` section: the linear back-end's knobs one at a time, how the preset was chosen,
and what the axis length L does on manhattan.g2o (where a short axis can fail).

Every part is an ablation part (`reports.sections.studies.ablation_part`: interval table,
per-cell curves, computed conclusions). The axis analysis compares SHORT_AXIS with LONG_AXIS
and reads, for every trial that swept `axis_length`: the accuracy against the best-known
optimum (`opt_ate_rmse`, else the ATE), the Gauss-Newton step length the back-end accepted
(`gn_step` in the trial's diagnostics: 1 = the full step, 0.125 = halved three times), the
rotation error, and from the saved estimates the position error against graph distance from
the anchor (which part of the map is wrong). It also counts, in the input graph, the loop
closures whose two poses nearly coincide (|t| < NEAR_T) and whose translation information is
strongly anisotropic (eigenvalue ratio > ANISOTROPY): the edges that make manhattan.g2o
special.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from linslam.linear.config import best_preset
from reports import figures
from reports.ablation import curve_figures
from reports.data import diagnostic, estimate_graph, ok_rows, optimum_poses, reference_poses
from reports.sections.common import (
    ATE,
    F_RATIO,
    ROT,
    TOTAL_MS,
    Column,
    Context,
    Section,
    add_figure,
    failures_block,
)
from reports.sections.studies import ablation_part

OPT_ATE = Column("opt_ate_rmse", "ATE vs optimum [m]")
#: a loop closure is near-coincident below this translation length (metres) ...
NEAR_T = 0.1
#: ... and anisotropic above this ratio of its translation-information eigenvalues
ANISOTROPY = 100.0


SHORT_AXIS = 30.0
"""The axis length of the old linear-best (a setting, not a result) ..."""
LONG_AXIS = 100.0
"""... and the longer one it is compared with."""


def how_chosen() -> str:
    """How linear-best was chosen: the procedure and where its records are (no figures: those
    live in the records and in this run's tables)."""
    best = best_preset()
    return (
        "**How linear-best was chosen.** First by a sweep over generated Manhattan-like and "
        "Intel-like graphs only (record `experiments/evidence/sweep_linear.csv.gz`, read with "
        "pandas as its README shows): the geometric mean of ATE / ATE(LM optimum), both against "
        "the truth, then the smallest worst case near the best. That gave a short axis "
        f"(L = {SHORT_AXIS:g}) with the paper's scalar variance and could not see its failure "
        "on manhattan.g2o: the generated graphs share one information matrix per edge kind, and "
        "the truth hides a gap that the best-known optimum shows. It was re-chosen (issue 11; "
        "the evidence: `experiments/evidence/linear_best_evidence.md`, "
        "`experiments/evidence/choose_linear_best.json`) by f/f* against the best-known optimum "
        "on generated and real graphs within a time budget: "
        f"L = {best.axis_length:g} with the {best.edge_variance} variance, "
        f"{best.refine.gauss_newton_steps} Gauss-Newton step and a final exact position solve "
        "at its rotations. The `presets` part below scores the old and new presets against both "
        "yardsticks.")


MECHANISM = (
    "**Why a short axis can fail on manhattan.g2o (the mechanism the `axis` part tests).** "
    "Many of its loop closures join poses that nearly coincide (revisits) and carry translation "
    "information that is nearly singular (one direction known far better than the other) and "
    "a rotation uncertainty above odometry's. The best-known optimum pins those revisits to a "
    "line. The linear stage weighs each edge's two equations by one scalar variance "
    "(\"paper\": the mean of the covariance diagonal), which cannot express that, so its "
    "least-squares map differs from the optimum, first in rotation (the rotation-error "
    "figure), with a position error that grows with graph distance from the anchor (the "
    "where-figure). A single Gauss-Newton step is then shortened (the step-length figure), so "
    "what remains is set by how far off the linear stage was; a longer axis weighs the "
    "rotations more, where the scalar weight is less wrong, and the propagated variance, which "
    "carries each edge's full covariance, removes the failure. The finding after the figures "
    "states this run's numbers (how many such closures the graph has, and accuracy, step and "
    "rotation error at the two axis lengths); on a graph without such closures the mechanism "
    "does not apply. A slow test checks it on the file "
    "(`tests/linslam/linear/test_axis_length_mechanism.py`): giving those edges odometry "
    "information makes the short axis accurate with a full step, giving them odometry's "
    "rotation information alone does not, and further Gauss-Newton steps from the failing "
    "estimate reach the optimum (same basin: one step is the limit). The generated family "
    "that reproduces it is `resimulate:manhattan` (manhattan.g2o's topology and information, "
    "fresh noise); the Manhattan-like generator's graphs, whose edges share one information "
    "matrix, do not.")

ACCURACY = Column("accuracy", "ATE vs best-known optimum [m]")
"""`opt_ate_rmse`, else the ATE of a trial whose reference is the optimum (a data-set file)."""
COLUMNS = (ATE, ACCURACY, F_RATIO, ROT, TOTAL_MS)


def with_accuracy(rows: pd.DataFrame) -> pd.DataFrame:
    """The rows with ACCURACY's column."""
    opt = pd.to_numeric(rows.get("opt_ate_rmse", pd.Series(np.nan, index=rows.index)),
                        errors="coerce")
    ate = pd.to_numeric(rows.get("ate_rmse", pd.Series(np.nan, index=rows.index)),
                        errors="coerce")
    vs_optimum = rows.get("reference", pd.Series("", index=rows.index)).astype(str) == "optimum"
    return rows.assign(accuracy=opt.fillna(ate.where(vs_optimum)))
GN_STEP = Column("gn_step", "accepted Gauss-Newton step length [-]", better="higher")


def build(ctx: Context, title: str) -> Section:
    sec = Section(title)
    sec.blocks += [how_chosen(), MECHANISM]
    rows = ctx.results.rows
    for part, prows in rows.groupby("part", sort=False):
        c = Context(ctx.results, ctx.out, f"{ctx.prefix}-{part}", ctx.statistic)
        desc = ctx.results.part_description(str(part))
        sec.blocks.append(f"### Part {part}" + (f"\n\n{desc}" if desc else ""))
        prows = with_accuracy(prows)
        metric = ACCURACY if _has(prows, "accuracy") else ATE
        ablation_part(c, sec, prows, metric, COLUMNS,
                      "Accuracy (against the truth; against the best-known optimum where "
                      "computed) and time per graph, variant and knob value.")
        if "set.axis_length" in prows and (  # a variant swept over L, not presets with one L each
                prows.groupby("method_base")["set.axis_length"].nunique().max() > 1):
            axis_analysis(c, sec, prows)
        fails = failures_block(prows)
        if fails:
            sec.blocks.append(fails)
    return sec


def _has(rows: pd.DataFrame, col: str) -> bool:
    return col in rows and pd.to_numeric(rows[col], errors="coerce").notna().any()


def axis_analysis(ctx: Context, sec: Section, rows: pd.DataFrame) -> None:
    """Accuracy, GN step and rotation error against L; error against distance from the anchor."""
    ok = ok_rows(rows).copy()
    ok["L"] = pd.to_numeric(ok["set.axis_length"], errors="coerce")
    ok["gn_step"] = [diagnostic(ctx.results, str(t), "gn_step") for t in ok["trial_id"]]
    ok["gn_step"] = pd.to_numeric(ok["gn_step"], errors="coerce")
    ok["acc"] = pd.to_numeric(ok["opt_ate_rmse"] if "opt_ate_rmse" in ok else ok["ate_rmse"],
                              errors="coerce").fillna(pd.to_numeric(ok["ate_rmse"],
                                                                    errors="coerce"))
    for fig in curve_figures(ok, GN_STEP, ctx.figures, ctx.name("axis-gn"),
                             ["set.axis_length"]):
        add_figure(sec, fig.paths, fig.caption)
    for fig in curve_figures(ok, ROT, ctx.figures, ctx.name("axis-rot"), ["set.axis_length"]):
        add_figure(sec, fig.paths, fig.caption)
    for gbase, g in ok.groupby("graph_base", sort=False):
        curves = error_by_distance(ctx, g, (SHORT_AXIS, LONG_AXIS))
        if curves:
            variants = {label: 0 if label.endswith(f"L = {SHORT_AXIS:g}") else 1
                        for label in curves}
            paths = figures.binned_curves(curves, "graph distance from the anchor [edges]",
                                          "position error after SE(2) alignment [m]",
                                          ctx.figures, ctx.name(f"axis-where-{gbase}"),
                                          title=f"{gbase}: where the map is wrong", logy=True,
                                          variants=variants)
            add_figure(sec, paths, f"Which part of the map is wrong on {gbase}: median position "
                       "error (against the optimum where computed, else the truth) per band of "
                       f"graph distance from the anchor, for L = {SHORT_AXIS:g} and "
                       f"L = {LONG_AXIS:g}")
        sec.blocks.append(finding(ctx, g, str(gbase), curves))


def error_by_distance(ctx: Context, rows: pd.DataFrame, lengths: tuple[float, ...],
                      bins: int = 10) -> dict[str, tuple[str, np.ndarray, np.ndarray]]:
    """Per (variant, L): median aligned position error per band of hops from the anchor."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import shortest_path

    from linslam.metrics import align

    curves: dict[str, tuple[str, np.ndarray, np.ndarray]] = {}
    for (base, L), g in rows[rows["L"].isin(lengths)].groupby(["method_base", "L"], sort=False):
        r = g.iloc[0]  # the first seed
        est = estimate_graph(ctx.results, r)
        ref = optimum_poses(ctx.results, r)
        ref = reference_poses(ctx.results, r) if ref is None else ref
        if est is None or est.initial is None or ref is None or len(ref) != est.n_poses:
            continue
        adj = sp.coo_matrix((np.ones(est.n_edges), (est.i, est.j)), shape=(est.n_poses,) * 2)
        hops = shortest_path(adj, directed=False, unweighted=True, indices=est.anchor)
        aligned = align(est.initial, ref).apply(est.initial)
        err = np.hypot(*(aligned[:, :2] - ref[:, :2]).T)
        edges = np.unique(np.quantile(hops[np.isfinite(hops)], np.linspace(0, 1, bins + 1)))
        idx = np.clip(np.searchsorted(edges, hops, side="right") - 1, 0, len(edges) - 2)
        xs = np.array([np.median(hops[idx == k]) for k in range(len(edges) - 1) if
                       np.any(idx == k)])
        ys = np.array([np.median(err[idx == k]) for k in range(len(edges) - 1) if
                       np.any(idx == k)])
        curves[f"{base}, L = {L:g}"] = (str(base), xs, np.maximum(ys, 1e-9))
    return curves


def near_coincident_loops(ctx: Context, row: pd.Series) -> tuple[int, int]:
    """(near-coincident anisotropic loop closures, all loop closures) of the trial's graph."""
    est = estimate_graph(ctx.results, row)
    if est is None:
        return 0, 0
    loop = np.abs(est.j - est.i) != 1
    t = np.hypot(est.measurement[:, 0], est.measurement[:, 1])
    ev = np.linalg.eigvalsh(est.information[:, :2, :2])
    aniso = ev[:, 1] > ANISOTROPY * np.maximum(ev[:, 0], 1e-300)
    return int(np.count_nonzero(loop & (t < NEAR_T) & aniso)), int(np.count_nonzero(loop))


def finding(ctx: Context, rows: pd.DataFrame, graph: str,
            curves: dict[str, tuple[str, np.ndarray, np.ndarray]] | None = None) -> str:
    """The short against the long axis on one graph, in numbers from these trials."""
    short, long = f"L = {SHORT_AXIS:g}", f"L = {LONG_AXIS:g}"
    lines = [f"**{short} against {long} on {graph}.**"]
    for label, (_, xs, ys) in (curves or {}).items():
        if label.endswith(short) and len(xs) >= 2:
            half = xs <= np.median(xs)
            lines.append(f"Where ({label}): median position error {np.median(ys[half]):.3g} m "
                         f"up to {np.median(xs):.0f} edges from the anchor, "
                         f"{np.median(ys[~half]):.3g} m beyond.")
    for base, g in rows.groupby("method_base", sort=False):
        med = g.groupby("L")[["acc", "gn_step", "rot_rmse"]].median()
        if SHORT_AXIS in med.index and LONG_AXIS in med.index:
            a, b = med.loc[SHORT_AXIS], med.loc[LONG_AXIS]
            lines.append(f"{base}: ATE {a['acc']:.3g} m at {short} against {b['acc']:.3g} m at "
                         f"{long} ({a['acc'] / b['acc']:.3g}x); accepted Gauss-Newton step "
                         f"{a['gn_step']:.3g} against {b['gn_step']:.3g}; rotation RMSE "
                         f"{a['rot_rmse']:.3g} against {b['rot_rmse']:.3g} rad.")
    near, loops = near_coincident_loops(ctx, rows.iloc[0])
    if loops:
        lines.append(f"Input graph: {near} of {loops} loop closures ({near / loops:.0%}) join "
                     f"poses less than {NEAR_T:g} m apart with translation information whose "
                     f"eigenvalues differ by more than {ANISOTROPY:g}x"
                     + ("; the mechanism above does not apply to this graph." if near == 0
                        else "."))
    return " ".join(lines)
