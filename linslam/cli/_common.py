"""Helpers shared by the sub-commands: reading inputs, JSON output, summaries."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Literal

import numpy as np

from linslam.errors import InputError
from linslam.estimate import Estimate
from linslam.graph import PoseGraph
from linslam.io.jsonsafe import dump_json


def load_graph(path: str) -> PoseGraph:
    """Read a g2o/TORO graph, with a one-line error for a missing file."""
    from linslam.io import read_graph

    if not Path(path).exists():
        raise InputError("no such file", source=path)
    return read_graph(path)


def attach_gps(graph: PoseGraph, path: str) -> PoseGraph:
    """Attach the GPS CSV's fixes, projected to the planar frame at the first fix (rules and
    warnings: `linslam.io.gps.gps_fixes_from_csv`; warnings go to stderr, one line each)."""
    from linslam.io.gps import gps_fixes_from_csv

    gps, warnings = gps_fixes_from_csv(graph, path)
    for w in warnings:
        print(f"linslam: warning: {w}", file=sys.stderr)
    return graph.replace(gps=gps)


DuplicatePolicy = Literal["keep", "drop", "error"]


def describe_duplicates(graph: PoseGraph) -> str:
    """"N exact duplicate edge(s) (first: line 57 repeats line 12)"; edges named by their ids
    when the graph does not come from a file."""
    dup, first = graph.duplicates()
    e, f = int(dup[0]), int(first[0])
    lines = graph.edge_lines()
    if lines is not None:
        where = f"line {lines[e]} repeats line {lines[f]}"
    else:
        ids = graph.ids
        where = f"edge {ids[graph.i[e]]}-{ids[graph.j[e]]} repeats an earlier edge"
    return f"{len(dup)} exact duplicate edge(s) (first: {where})"


def apply_duplicate_policy(
    graph: PoseGraph, policy: DuplicatePolicy | None, source: str
) -> PoseGraph:
    """Exact repeats of an edge (same ends, measurement and information).

    None (the default) keeps them, each one more measurement as g2o, GTSAM's readG2o and SE-Sync
    read them, and prints one warning line on stderr; "keep" keeps them silently; "drop"
    keeps the first of each; "error" refuses the graph naming the lines.
    """
    if policy == "keep":
        return graph
    repeats = graph.duplicate_edges()
    if len(repeats) == 0:
        return graph
    if policy == "drop":
        keep = np.ones(graph.n_edges, dtype=bool)
        keep[repeats] = False
        return graph.with_edges(keep)
    what = describe_duplicates(graph)
    if policy == "error":
        raise InputError(f"{what}; use --duplicates keep or --duplicates drop", source=source)
    warn(f"{source}: {what} kept, each as one more measurement; "
         "--duplicates drop or --duplicates error to change that")
    return graph


def warn(message: str) -> None:
    """One warning line on stderr (stdout flushed first, so the two stay in order)."""
    sys.stdout.flush()
    print("linslam: warning: " + " ".join(message.split()), file=sys.stderr, flush=True)


def print_json(obj: dict[str, Any]) -> None:
    """`obj` as one line of strict JSON on stdout (non-finite numbers as null)."""
    dump_json(obj, sys.stdout)


def output_path(text: str) -> str:
    """argparse type: a non-blank `-o` path (an empty one would write into the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("the output path is empty")
    return text


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (`--jobs`)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def estimate_summary(graph: PoseGraph, est: Estimate, cost: float) -> dict[str, Any]:
    """The JSON object of `solve --json` (DESIGN.md's contract)."""
    scalar_diag = {
        k: v for k, v in est.diagnostics.items()
        if isinstance(v, (int, float, str, bool)) or v is None or k == "rejected_edges"
    }
    return {
        "method": est.method,
        "graph": graph.name,
        "poses": graph.n_poses,
        "edges": graph.n_edges,
        "setup_s": est.setup_s,
        "solve_s": est.solve_s,
        "total_s": est.total_s,
        "cost": cost,
        "backend_cost": est.cost,
        "iterations": est.iterations,
        "status": est.status,
        "message": est.message,
        "phases": est.phases,
        "config": est.config,
        "diagnostics": scalar_diag,
    }
