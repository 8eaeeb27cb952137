"""`linslam solve GRAPH --method NAME ...`: run one back-end, write OUT.g2o and a summary.

`-o OUT.g2o` writes the estimate and OUT.json (the summary of `--json`) together, atomically:
both or neither. A back-end that fails (status "failed", non-finite poses or cost) writes no
files, still prints its summary, and exits 1 with one line naming the failure.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from linslam.cli._common import (
    apply_duplicate_policy,
    attach_gps,
    estimate_summary,
    load_graph,
    print_json,
)
from linslam.cli._georef import print_gps_warnings, require_determined_fit, write_latlon
from linslam.config import parse_set_args
from linslam.cost import graph_cost
from linslam.errors import InputError, SolverError
from linslam.estimate import Estimate
from linslam.graph import PoseGraph
from linslam.io.atomic import atomic_group, check_writable, resolve_target
from linslam.io.jsonsafe import write_json
from linslam.methods import Method, available_methods, get_method


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("solve", help="solve a pose graph with one back-end")
    p.add_argument("graph", nargs="?", help="a .g2o or .graph file")
    p.add_argument("--method", required=True,
                   help="back-end name (`linslam solve --method list` lists them)")
    p.add_argument("--gps", help="GPS CSV node,lat,lon,sigma_m")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", dest="overrides",
                   help="set a field of the back-end's config (repeatable)")
    p.add_argument("-o", "--output",
                   help="write the estimate as g2o (poses + input edges; TORO for .graph) and "
                        "its summary beside it as .json")
    p.add_argument("--duplicates", choices=("keep", "drop", "error"), default=None,
                   help="exact repeats of an edge: keep each as a measurement (the default, "
                        "with a warning), drop the repeats, or refuse the graph")
    p.add_argument("--latlon", action="store_true",
                   help="with --gps: -o OUT.csv gets id,lat,lon,heading (degrees clockwise "
                        "from true north) per pose instead of g2o")
    p.add_argument("--json", action="store_true", help="print one JSON summary object")
    p.set_defaults(func=run)


@dataclass(frozen=True)
class OutputPaths:
    """Where `-o` writes: the estimate and its JSON summary."""

    estimate: Path
    """The estimate (g2o, or TORO for .graph)."""
    summary: Path
    """The summary JSON: the estimate's path with the suffix .json."""


def output_paths(output: str | None) -> OutputPaths | None:
    """The files of `-o`, checked before the solve: writable, and not one and the same file."""
    if output is None:
        return None
    if not output.strip():
        raise InputError("-o: the output path is empty")
    try:
        paths = OutputPaths(Path(output), Path(output).with_suffix(".json"))
    except ValueError:  # ".", "/", "..": no file name to put a suffix on
        raise InputError(f"-o {output}: not a file name") from None
    if resolve_target(paths.estimate).absolute() == resolve_target(paths.summary).absolute():
        raise InputError(
            f"-o {output}: the estimate and its summary ({paths.summary.name}) would be the same "
            "file; name the estimate .g2o (or .graph for TORO)"
        )
    check_writable(paths.estimate)
    check_writable(paths.summary)
    return paths


def list_methods() -> int:
    for name, m in available_methods().items():
        print(f"{name:18s} {m.description}")
    return 0


def read_inputs(args: argparse.Namespace) -> PoseGraph:
    """The graph with the duplicate policy applied and the GPS fixes attached."""
    graph = load_graph(args.graph)
    graph = apply_duplicate_policy(graph, args.duplicates, args.graph)
    if args.gps:
        graph = attach_gps(graph, args.gps)
    return graph


def solve_quietly(method: Method, graph: PoseGraph, config: Any) -> Estimate:
    """The back-end's estimate with numpy's floating-point warnings kept off the terminal (an
    overflow shows as a failed status or non-finite result, which `failure_of` reports) and
    a `LinAlgError` reported as the back-end's numerical failure."""
    try:
        with np.errstate(all="ignore"):
            return method.solve(graph, config)
    except np.linalg.LinAlgError as err:
        raise SolverError(f"{method.name} failed: {err}") from None


def failure_of(est: Estimate, cost: float) -> str | None:
    """Why the estimate is a failure (one line), or None for a usable estimate."""
    if est.status == "failed":
        return f"{est.method} failed: {est.message or 'no detail given'}"
    if not np.all(np.isfinite(est.poses)):
        return f"{est.method} returned non-finite poses"
    if not math.isfinite(cost) or (est.cost is not None and not math.isfinite(est.cost)):
        return f"{est.method}: the estimate's cost is not finite ({cost}, back-end {est.cost})"
    return None


def write_outputs(
    paths: OutputPaths, graph: PoseGraph, est: Estimate, summary: dict[str, Any],
    latlon: bool = False,
) -> None:
    """The estimate (g2o, or id,lat,lon,heading CSV with `latlon`) and its summary, both or
    neither."""
    from linslam.io import write_graph

    with atomic_group():
        if latlon:
            write_latlon(paths.estimate, graph, est)
        else:
            write_graph(paths.estimate, graph, poses=est.poses)
        write_json(paths.summary, summary)


def print_summary(args: argparse.Namespace, graph: PoseGraph, est: Estimate, cost: float,
                  summary: dict[str, Any]) -> None:
    if args.json:
        print_json(summary)
        return
    print(f"{est.method}: {graph.n_poses} poses, {graph.n_edges} edges, status {est.status}, "
          f"cost {cost:.6g}, setup {est.setup_s:.3f} s, solve {est.solve_s:.3f} s, "
          f"iterations {est.iterations}")
    if est.message:
        print(f"  {est.message}")


def run(args: argparse.Namespace) -> int:
    if args.method == "list":
        return list_methods()
    if args.graph is None:
        raise InputError("solve: the graph file is missing (`linslam solve --method list` "
                         "lists the methods)")
    method = get_method(args.method)
    config = method.config(parse_set_args(args.overrides))
    if args.latlon and not (args.gps and args.output):
        raise InputError("--latlon needs --gps FIXES.csv and -o OUT.csv")
    paths = output_paths(args.output)
    graph = read_inputs(args)
    if args.latlon:  # before the solve: the fixes alone say whether they can georeference it
        require_determined_fit(graph, args.gps)
    est = solve_quietly(method, graph, config)
    print_gps_warnings(est)
    with np.errstate(all="ignore"):  # a failed estimate's cost may overflow: reported below
        cost = graph_cost(graph, est.poses)
    summary = estimate_summary(graph, est, cost)
    failure = failure_of(est, cost)
    if paths is not None and failure is None:
        write_outputs(paths, graph, est, summary, args.latlon)
    print_summary(args, graph, est, cost, summary)
    if failure is not None:
        raise SolverError(failure)
    return 0
