"""The `knobs` section: the linear back-end's knobs one at a time, how the preset was chosen,
and why a short axis (L = 30) fails on manhattan.g2o while L >= 100 does not.

The L = 30 analysis reads, for every trial that swept `axis_length`: the accuracy against the
best-known optimum (`opt_ate_rmse`, else the ATE), the Gauss-Newton step length the back-end
accepted (`gn_step` in the trial's diagnostics: 1 = the full step, 0.125 = halved three times),
the rotation error, and from the saved estimates the position error against graph distance from
the anchor (which part of the map is wrong). It also counts, in the input graph, the loop
closures whose two poses nearly coincide (|t| < 0.1 m) and whose translation information is
strongly anisotropic (eigenvalue ratio > 100): the edges that make manhattan.g2o special.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from reports import figures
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
    main_table,
    parameter_figures,
)

OPT_ATE = Column("opt_ate_rmse", "ATE vs optimum [m]")
#: a loop closure is near-coincident below this translation length (metres) ...
NEAR_T = 0.1
#: ... and anisotropic above this ratio of its translation-information eigenvalues
ANISOTROPY = 100.0


HOW_CHOSEN = (
    "**How linear-best was chosen.** First by a sweep over generated graphs only (113 "
    "combinations on 36 Manhattan-like and Intel-like graphs; record "
    "`experiments/evidence/sweep_linear.csv.gz`, read with pandas as its README shows): the "
    "geometric mean of ATE / ATE(LM optimum), both against the truth, then the smallest worst "
    "case within 1 % of the best. That gave L = 30 with the paper's scalar variance and could "
    "not see its failure on manhattan.g2o: the generated graphs share one information matrix "
    "per edge kind, and the truth hides a 0.1-1 m gap that the best-known optimum shows. It "
    "was re-chosen (issue 11; the evidence: `experiments/evidence/linear_best_evidence.md`, "
    "`experiments/evidence/choose_linear_best.json`) by f/f* against the best-known optimum on "
    "generated and real graphs within a time budget: L = 300 with the propagated variance, "
    "one Gauss-Newton step and a final exact position solve at its rotations. "
    "The `presets` part below scores the old and new presets against both yardsticks.")

MECHANISM = (
    "**Why L = 30 fails on manhattan.g2o (mechanism).** About 44 % of its loop closures join "
    "poses less than 0.1 m apart (revisits) and carry translation information that is nearly "
    "singular: about 0.15 m of standard deviation in one direction and about 1 mm in the other "
    "(eigenvalues about 44 against 1e5-6e6), and a rotation standard deviation 2.5 times "
    "odometry's. The best-known optimum pins those revisits to a line. The linear stage weighs "
    "each edge's two equations by one scalar variance (\"paper\": the mean of the covariance "
    "diagonal), which cannot express that, so its least-squares map differs from the optimum, "
    "first in rotation (the rotation-error figure: about 0.075 rad RMSE at L = 30, 0.018 rad at "
    "L = 100); the position error grows with graph distance from the anchor (the "
    "where-figure). The single Gauss-Newton step of the old linear-best is then cut to 1/8 at "
    "either L "
    "(the step-length figure), so what remains is set by how far off the linear stage was; a "
    "longer axis weighs the rotations more, where the scalar weight is less wrong (0.22 m at "
    "L = 100), and the propagated variance, which carries each edge's full covariance, removes "
    "the failure from L = 100 on (0.005 m, full step). Checked on the file "
    "(`tests/linslam/linear/test_axis_length_mechanism.py`, "
    "slow): giving those 862 edges odometry information makes L = 30 accurate with a full "
    "step (giving them odometry's rotation information alone does not: 1.0 m), and twelve "
    "Gauss-Newton steps from the failing estimate reach the optimum (same "
    "basin: one step is the limit). The generated family that reproduces it is "
    "`resimulate:manhattan` (manhattan.g2o's topology and information, fresh noise); the "
    "Manhattan-like generator's graphs, whose edges share one information matrix, do not.")


def build(ctx: Context, title: str) -> Section:
    sec = Section(title)
    sec.blocks += [HOW_CHOSEN, MECHANISM]
    rows = ctx.results.rows
    for part, prows in rows.groupby("part", sort=False):
        c = Context(ctx.results, ctx.out, f"{ctx.prefix}-{part}", ctx.statistic)
        desc = ctx.results.part_description(str(part))
        sec.blocks.append(f"### Part {part}" + (f"\n\n{desc}" if desc else ""))
        cols = (ATE, OPT_ATE, F_RATIO, ROT, TOTAL_MS)
        main_table(c, sec, prows, "table", "Accuracy (against the truth; against the "
                   "best-known optimum where computed) and time per graph and variant.",
                   columns=cols)
        swept = [col for col in prows.columns if col.startswith("set.")
                 and prows[col].astype(str).nunique() > 1 and col != "set.axis_length"]
        metric = OPT_ATE if _has(prows, "opt_ate_rmse") else ATE
        parameter_figures(c, sec, prows, swept, metric, "param")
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
    for gbase, g in ok.groupby("graph_base", sort=False):
        for col, label, stem, logy in (
            ("acc", "ATE against the optimum (else truth) [m]", "axis-ate", True),
            ("gn_step", "accepted Gauss-Newton step length [-]", "axis-gn", True),
            ("rot_rmse", "rotation RMSE [rad]", "axis-rot", True),
        ):
            if pd.to_numeric(g[col], errors="coerce").notna().sum() < 2:
                continue
            paths = figures.metric_vs_parameter(g, "L", col, "method_base", "axis length L [m]",
                                                label, ctx.figures, ctx.name(f"{stem}-{gbase}"),
                                                title=str(gbase), logx=True, logy=logy)
            add_figure(sec, paths, f"{label} against the axis length L on {gbase} "
                       "(median and IQR over seeds)")
        curves = error_by_distance(ctx, g, (30.0, 100.0))
        if curves:
            variants = {label: 0 if label.endswith("L = 30") else 1 for label in curves}
            paths = figures.binned_curves(curves, "graph distance from the anchor [edges]",
                                          "position error after SE(2) alignment [m]",
                                          ctx.figures, ctx.name(f"axis-where-{gbase}"),
                                          title=f"{gbase}: where the map is wrong", logy=True,
                                          variants=variants)
            add_figure(sec, paths, f"Which part of the map is wrong on {gbase}: median position "
                       "error (against the optimum where computed, else the truth) per band of "
                       "graph distance from the anchor, for L = 30 and L = 100")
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
    """The L = 30 against L = 100 comparison on one graph, in numbers from these trials."""
    lines = [f"**L = 30 against L = 100 on {graph}.**"]
    for label, (_, xs, ys) in (curves or {}).items():
        if label.endswith("L = 30") and len(xs) >= 2:
            half = xs <= np.median(xs)
            lines.append(f"Where ({label}): median position error {np.median(ys[half]):.3g} m "
                         f"up to {np.median(xs):.0f} edges from the anchor, "
                         f"{np.median(ys[~half]):.3g} m beyond.")
    for base, g in rows.groupby("method_base", sort=False):
        med = g.groupby("L")[["acc", "gn_step", "rot_rmse"]].median()
        if 30.0 in med.index and 100.0 in med.index:
            a, b = med.loc[30.0], med.loc[100.0]
            lines.append(f"{base}: ATE {a['acc']:.3g} m at L = 30 against {b['acc']:.3g} m at "
                         f"L = 100 ({a['acc'] / b['acc']:.1f}x); accepted Gauss-Newton step "
                         f"{a['gn_step']:.3g} against {b['gn_step']:.3g}; rotation RMSE "
                         f"{a['rot_rmse']:.3g} against {b['rot_rmse']:.3g} rad.")
    near, loops = near_coincident_loops(ctx, rows.iloc[0])
    if loops:
        lines.append(f"Input graph: {near} of {loops} loop closures ({near / loops:.0%}) join "
                     f"poses less than {NEAR_T} m apart with translation information whose "
                     f"eigenvalues differ by more than {ANISOTROPY:g}x.")
    return " ".join(lines)
