"""`linslam eval EST.g2o (--truth TRUTH.csv | --reference REF.g2o)`: ATE and rotation error."""

from __future__ import annotations

import argparse

import numpy as np

from linslam.cli._common import index_of_ids, load_graph, print_json
from linslam.errors import InputError
from linslam.metrics import trajectory_error


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="compare an estimate with ground truth or a reference")
    p.add_argument("estimate", help="g2o file whose vertices are the estimate")
    ref = p.add_mutually_exclusive_group(required=True)
    ref.add_argument("--truth", help="truth CSV id,x,y,theta")
    ref.add_argument("--reference", help="g2o file whose vertices are the reference")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from linslam.io import read_trajectory_csv

    est_graph = load_graph(args.estimate)
    if est_graph.initial is None:
        raise InputError("has no vertices to evaluate", source=args.estimate)
    if args.truth:
        ids, ref = read_trajectory_csv(args.truth)
        source = args.truth
    else:
        ref_graph = load_graph(args.reference)
        if ref_graph.initial is None:
            raise InputError("has no vertices to compare with", source=args.reference)
        ids, ref = ref_graph.ids, ref_graph.initial
        source = args.reference
    idx = index_of_ids(est_graph, np.asarray(ids, dtype=np.int64), source)
    if len(idx) != est_graph.n_poses:
        raise InputError(
            f"has {len(idx)} poses, the estimate {est_graph.n_poses}", source=source
        )
    poses = est_graph.initial[idx]
    se2_err = trajectory_error(poses, ref, with_scale=False)
    sim2_err = trajectory_error(poses, ref, with_scale=True)
    out = {
        "estimate": args.estimate,
        "reference": source,
        "poses": int(len(idx)),
        "ate_rmse": se2_err.ate_rmse,
        "ate_max": se2_err.ate_max,
        "rot_rmse": se2_err.rot_rmse,
        "ate_rmse_sim2": sim2_err.ate_rmse,
        "scale": sim2_err.scale,
        "scale_error": abs(sim2_err.scale - 1.0),
    }
    if args.json:
        print_json(out)
    else:
        print(f"ATE (SE(2)-aligned) RMSE {out['ate_rmse']:.6g} m, max {out['ate_max']:.6g} m; "
              f"rotation RMSE {out['rot_rmse']:.6g} rad; Sim(2) ATE {out['ate_rmse_sim2']:.6g} m "
              f"at scale {out['scale']:.6g}")
    return 0
