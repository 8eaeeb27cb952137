"""`linslam info GRAPH`: counts, components, loop closures, duplicates, coincident points."""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

from linslam.cli._common import load_graph, print_json
from linslam.errors import InputError
from linslam.graph import EdgeKind, PoseGraph


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="describe a pose graph (g2o or TORO)")
    p.add_argument("graph", help="a .g2o or .graph file")
    p.add_argument("--axis-length", type=float, default=1.0,
                   help="axis length L for the coincident virtual point count (default 1)")
    p.add_argument("--eps", type=float, default=1e-9,
                   help="distance below which virtual points count as coincident (default 1e-9)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def graph_info(graph: PoseGraph, axis_length: float = 1.0, eps: float = 1e-9) -> dict[str, Any]:
    """The facts `info` reports, as a dict."""
    from linslam.linear.equations import count_coincident

    count, _ = graph.components()
    kinds = graph.kinds()
    return {
        "graph": graph.name,
        "poses": graph.n_poses,
        "edges": graph.n_edges,
        "components": int(count),
        "component_sizes": [int(s) for s in graph.component_sizes()[:10]],
        "odometry_edges": int(np.sum(kinds == EdgeKind.ODOMETRY)),
        "loop_closures": int(np.sum(kinds != EdgeKind.ODOMETRY)),
        "duplicate_edges": int(len(graph.duplicate_edges())),
        "coincident_virtual_points": int(count_coincident(graph, axis_length=axis_length, eps=eps)),
        "has_vertices": graph.initial is not None,
        "fixed": [int(x) for x in graph.ids[graph.fixed]] if graph.fixed is not None else [],
    }


def run(args: argparse.Namespace) -> int:
    graph = load_graph(args.graph)
    if not (math.isfinite(args.axis_length) and args.axis_length > 0):
        raise InputError(f"--axis-length must be a finite number > 0, got {args.axis_length}")
    if not (math.isfinite(args.eps) and args.eps >= 0):
        raise InputError(f"--eps must be a finite number >= 0, got {args.eps}")
    facts = graph_info(graph, args.axis_length, args.eps)
    if args.json:
        print_json(facts)
        return 0
    sizes = facts["component_sizes"]
    print(f"graph:        {args.graph}")
    print(f"poses:        {facts['poses']}")
    print(f"edges:        {facts['edges']}")
    print(f"components:   {facts['components']}" + (f" (sizes {sizes})" if len(sizes) > 1 else ""))
    print(f"odometry:     {facts['odometry_edges']}")
    print(f"loop closures: {facts['loop_closures']}")
    print(f"duplicate edges: {facts['duplicate_edges']}")
    print(f"edges with coincident virtual points (L={args.axis_length:g}): "
          f"{facts['coincident_virtual_points']} (eps {args.eps:g})")
    print(f"vertices in file: {'yes' if facts['has_vertices'] else 'no'}")
    return 0
