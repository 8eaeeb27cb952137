"""`linslam eval EST.g2o [--graph GRAPH] (--truth TRUTH.csv | --reference REF.g2o|best)`.

Measures an estimate (the vertices of EST.g2o) against
- `--reference best`: the best-known optimum of GRAPH (`linslam.optimum`, from the user's cache
  folder when it holds it): f, f*, f/f* (the headline on real graphs), ATE and rotation RMSE
  after SE(2) alignment, RPE over 1 and 10 steps, and `flat_optimum` (ATE unreliable there);
- `--truth TRUTH.csv`: ATE / rotation RMSE, RPE, Sim(2) ATE and scale error against the truth;
  with `--graph` also f, f_truth, f/f_truth and, against the best-known optimum, f* and f/f*;
- `--reference REF.g2o`: the same trajectory errors against REF's vertices; with `--graph` also
  f, f of the reference and their ratio.
f values are GTSAM's `graph.error` of GRAPH's edges (`linslam.cost.graph_cost`), so `--graph` is
needed for them and for `best`. `--json` prints one JSON object, non-finite values as null.
An estimate whose cost is below the cached f* (beyond round-off) means the cache entry is not
the optimum: one `linslam: warning:` line, and the optimum is recomputed with LM from the
estimate as one more start (named `estimate EST.g2o`); cache caveats are warning lines too.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from linslam.cli._common import load_graph, print_json, warn
from linslam.errors import InputError
from linslam.graph import PoseGraph
from linslam.metrics import (
    accuracy_against_optimum,
    accuracy_against_truth,
    trajectory_error,
    trajectory_metrics,
)
from linslam.types import FloatArray


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "eval",
        help="compare an estimate with ground truth, a reference or the best-known optimum",
        description="Measure the vertices of EST.g2o against ground truth (--truth), another "
        "estimate (--reference REF.g2o) or the best-known optimum of GRAPH (--reference best: "
        "GTSAM LM from several starts, lowest cost wins, cached in $LINSLAM_CACHE/optima or "
        "~/.cache/linslam/optima).",
    )
    p.add_argument("estimate", help="g2o file whose vertices are the estimate")
    ref = p.add_mutually_exclusive_group(required=True)
    ref.add_argument("--truth", help="truth CSV id,x,y,theta")
    ref.add_argument(
        "--reference", metavar="REF.g2o|best",
        help="g2o file whose vertices are the reference, or `best` for GRAPH's best-known "
        "optimum",
    )
    p.add_argument("--graph", help="the pose graph (g2o/TORO) the estimate solves: gives f "
                   "values; needed for --reference best")
    p.add_argument("--no-cache", action="store_true",
                   help="compute the best-known optimum without reading or writing the cache")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _lookup(known: np.ndarray, wanted: np.ndarray, source: str, of: str) -> np.ndarray:
    """Index into `known` (the ids of `source`) of each of `wanted` (the ids of `of`)."""
    known = np.asarray(known, dtype=np.int64)
    wanted = np.asarray(wanted, dtype=np.int64)
    if len(known) != len(wanted):
        raise InputError(f"has {len(known)} poses, {of} has {len(wanted)}", source=source)
    order = np.argsort(known)
    pos = np.clip(np.searchsorted(known[order], wanted), 0, len(known) - 1)
    found = known[order][pos] == wanted
    if not found.all():
        from linslam.io import line_of_id

        bad = int(wanted[np.flatnonzero(~found)[0]])
        raise InputError(f"names pose {bad}, which {source} does not have", source=of,
                         line=line_of_id(of, bad))
    return order[pos]


def _trajectory(poses: FloatArray, ref: FloatArray) -> dict[str, float]:
    sim2_err = trajectory_error(poses, ref, with_scale=True)
    return trajectory_metrics(poses, ref) | {
        "ate_rmse_sim2": sim2_err.ate_rmse,
        "scale": sim2_err.scale,
        "scale_error": abs(sim2_err.scale - 1.0),
    }


def _optimum_fields(graph: PoseGraph, poses: FloatArray, no_cache: bool, source: str
                    ) -> dict[str, Any]:
    """The fields against GRAPH's best-known optimum of `poses`, the estimate read from
    `source` (which names it as a start when it beats the cached optimum)."""
    from linslam.optimum import best_known_optimum

    opt = best_known_optimum(graph, cache_dir=False if no_cache else None, estimate=poses,
                             estimate_name=f"estimate {source}", warn=warn)
    acc = accuracy_against_optimum(poses, graph, opt)
    return {
        **acc,
        "optimum_costs": opt.start_costs,
        "optimum_ate": opt.start_ate,
        "optimum_errors": opt.start_errors,
        "optimum_from_cache": opt.from_cache,
        "gtsam_version": opt.gtsam_version,
        "graph_hash": opt.graph_hash,
    }


def evaluate(args: argparse.Namespace) -> dict[str, Any]:
    """The JSON object of `eval` (see the module docstring)."""
    from linslam.io import read_trajectory_csv

    est_graph = load_graph(args.estimate)
    if est_graph.initial is None:
        raise InputError("has no vertices to evaluate", source=args.estimate)
    best = args.reference == "best"
    if best and not args.graph:
        raise InputError("eval: --reference best needs --graph GRAPH (the graph whose "
                         "best-known optimum to measure against)")
    graph = load_graph(args.graph) if args.graph else None
    out: dict[str, Any] = {"estimate": args.estimate, "graph": args.graph}
    if graph is not None:
        poses = est_graph.initial[_lookup(est_graph.ids, graph.ids, args.estimate, args.graph)]
        out["poses"] = graph.n_poses
    if best:
        assert graph is not None
        out["reference"] = "best"
        out.update(_optimum_fields(graph, poses, args.no_cache, args.estimate))
        return out
    if args.truth:
        ids, ref = read_trajectory_csv(args.truth)
        source = args.truth
    else:
        ref_graph = load_graph(args.reference)
        if ref_graph.initial is None:
            raise InputError("has no vertices to compare with", source=args.reference)
        ids, ref = ref_graph.ids, ref_graph.initial
        source = args.reference
    out["reference"] = source
    if graph is None:
        poses = est_graph.initial[_lookup(est_graph.ids, ids, args.estimate, source)]
        out["poses"] = len(ids)
    else:
        ref = ref[_lookup(ids, graph.ids, source, args.graph)]  # in the graph's pose order
    out.update(_trajectory(poses, ref))
    if graph is not None:
        if args.truth:
            truth = accuracy_against_truth(poses, graph.replace(truth=ref))
            out.update(f=truth["f"], f_truth=truth["f_truth"],
                       f_ratio_truth=truth["f_ratio_truth"])
            opt = _optimum_fields(graph, poses, args.no_cache, args.estimate)
            out.update({k: opt[k] for k in ("f_star", "f_ratio", "optimum_start",
                                            "flat_optimum")})
            out["ate_rmse_vs_optimum"] = opt["ate_rmse"]
        else:
            from linslam.cost import graph_cost

            f, f_ref = graph_cost(graph, poses), graph_cost(graph, ref)
            out.update(f=f, f_reference=f_ref,
                       f_ratio_reference=f / f_ref if f_ref > 0 else float("nan"))
    return out


def _text(out: dict[str, Any]) -> str:
    parts = []
    if "f_star" in out:
        flat = " (flat optimum: ATE unreliable)" if out["flat_optimum"] else ""
        parts.append(f"f {out['f']:.6g}, f* {out['f_star']:.6g} (LM from "
                     f"{out['optimum_start']}), f/f* {out['f_ratio']:.6g}{flat}")
    if "f_truth" in out:
        parts.append(f"f/f_truth {out['f_ratio_truth']:.6g}")
    if "f_reference" in out:
        parts.append(f"f {out['f']:.6g}, f/f_reference {out['f_ratio_reference']:.6g}")
    parts.append(f"ATE (SE(2)-aligned) RMSE {out['ate_rmse']:.6g} m, max {out['ate_max']:.6g} m; "
                 f"rotation RMSE {out['rot_rmse']:.6g} rad; RPE(1) {out['rpe_1']:.6g} m, "
                 f"RPE(10) {out['rpe_10']:.6g} m")
    if "ate_rmse_sim2" in out:
        parts.append(f"Sim(2) ATE {out['ate_rmse_sim2']:.6g} m at scale {out['scale']:.6g}")
    return "; ".join(parts)


def run(args: argparse.Namespace) -> int:
    out = evaluate(args)
    if args.json:
        print_json(out)
    else:
        print(_text(out))
    return 0
