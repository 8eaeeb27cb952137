"""`linslam solve GRAPH --method NAME ...`: run one back-end, write OUT.g2o and a summary."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from linslam.cli._common import (
    apply_duplicate_policy,
    attach_gps,
    estimate_summary,
    load_graph,
    print_json,
)
from linslam.cli._georef import print_gps_warnings, write_latlon
from linslam.config import parse_set_args
from linslam.cost import graph_cost
from linslam.errors import InputError
from linslam.io.atomic import atomic_write
from linslam.methods import available_methods, get_method


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("solve", help="solve a pose graph with one back-end")
    p.add_argument("graph", help="a .g2o or .graph file")
    p.add_argument("--method", required=True, help="back-end name (see `linslam solve --list`)")
    p.add_argument("--gps", help="GPS CSV node,lat,lon,sigma_m")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", dest="overrides",
                   help="set a field of the back-end's config (repeatable)")
    p.add_argument("-o", "--output", help="write the estimate as g2o (poses + input edges)")
    p.add_argument("--latlon", action="store_true",
                   help="with --gps: -o OUT.csv gets id,lat,lon,heading (degrees clockwise "
                        "from true north) per pose instead of g2o")
    p.add_argument("--duplicates", choices=("error", "drop", "keep"), default="error",
                   help="exact repeats of an edge: refuse (default), drop the repeats, keep them")
    p.add_argument("--json", action="store_true", help="print one JSON summary object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.method == "list":
        for name, m in available_methods().items():
            print(f"{name:18s} {m.description}")
        return 0
    method = get_method(args.method)
    config = method.config(parse_set_args(args.overrides))
    graph = load_graph(args.graph)
    graph = apply_duplicate_policy(graph, args.duplicates, args.graph)
    if args.gps:
        graph = attach_gps(graph, args.gps)
    if args.latlon and not (args.gps and args.output):
        raise InputError("--latlon needs --gps FIXES.csv and -o OUT.csv")
    est = method.solve(graph, config)
    print_gps_warnings(est)
    cost = graph_cost(graph, est.poses)
    summary = estimate_summary(graph, est, cost)
    if args.output:
        from linslam.io import write_graph

        out = Path(args.output)
        if args.latlon:
            write_latlon(out, graph, est)
        else:
            write_graph(out, graph, poses=est.poses)
        with atomic_write(out.with_suffix(".json")) as fh:
            json.dump({k: v for k, v in summary.items()}, fh, indent=2, default=str)
            fh.write("\n")
    if args.json:
        print_json(summary)
    else:
        print(f"{est.method}: {graph.n_poses} poses, {graph.n_edges} edges, status {est.status}, "
              f"cost {cost:.6g}, setup {est.setup_s:.3f} s, solve {est.solve_s:.3f} s, "
              f"iterations {est.iterations}")
        if est.message:
            print(f"  {est.message}")
    return 0
