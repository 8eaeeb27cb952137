"""`linslam demo`: the main job on its embedded synthetic default.

Generates a Manhattan-like graph with known truth (fixed seed), solves it with the linear
back-end (paper and best presets) and the reference back-ends, and prints a summary table of
accuracy against truth, cost under the graph's information and time. Optionally writes the
graph and every estimate to a folder.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from linslam.cost import graph_cost
from linslam.errors import InputError
from linslam.methods import available_methods
from linslam.metrics import trajectory_error

DEMO_METHODS = ("linear-paper", "linear-best", "linear+lm", "lago", "fastsync", "gtsam-lm", "ekf")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the main job on the embedded synthetic default")
    p.add_argument("--n", type=int, default=500, help="poses of the demo graph (default 500)")
    p.add_argument("--seed", type=int, default=0, help="seed of the demo graph (default 0)")
    p.add_argument("-o", "--output", help="also write the graph and each estimate here")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from datasets.generate import config_from_cli, generate, write_outputs

    if args.n < 10:
        raise InputError(f"--n {args.n}: the demo needs at least 10 poses")
    graph = generate(config_from_cli(kind="manhattan", n=args.n, seed=args.seed))
    assert graph.truth is not None
    methods = available_methods()
    out = Path(args.output) if args.output else None
    if out is not None:
        write_outputs(out / "graph", graph)
    print(f"demo graph: Manhattan-like, {graph.n_poses} poses, {graph.n_edges} edges, "
          f"seed {args.seed}")
    header = f"{'method':14s} {'ATE [m]':>10s} {'rot [rad]':>10s} {'cost':>12s} " \
             f"{'setup [s]':>9s} {'solve [s]':>9s}  status"
    print(header)
    print("-" * len(header))
    for name in DEMO_METHODS:
        if name not in methods:
            continue
        method = methods[name]
        est = method.solve(graph, method.config())
        err = trajectory_error(est.poses, graph.truth)
        cost = graph_cost(graph, est.poses)
        print(f"{name:14s} {err.ate_rmse:10.4g} {err.rot_rmse:10.4g} {cost:12.6g} "
              f"{est.setup_s:9.4f} {est.solve_s:9.4f}  {est.status}")
        if out is not None:
            from linslam.io import write_graph

            write_graph(out / f"{name}.g2o", graph, poses=est.poses)
    return 0
