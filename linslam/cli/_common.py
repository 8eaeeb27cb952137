"""Helpers shared by the sub-commands: reading inputs, JSON output, summaries."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from linslam.errors import InputError
from linslam.estimate import Estimate
from linslam.graph import PoseGraph


def load_graph(path: str) -> PoseGraph:
    """Read a g2o/TORO graph, with a one-line error for a missing file."""
    from linslam.io import read_graph

    if not Path(path).exists():
        raise InputError("no such file", source=path)
    return read_graph(path)


def index_of_ids(graph: PoseGraph, ids: np.ndarray, source: str) -> np.ndarray:
    """Pose indices of original vertex ids; an `InputError` names an unknown id."""
    known = graph.ids
    order = np.argsort(known)
    pos = np.searchsorted(known[order], ids)
    pos = np.clip(pos, 0, len(known) - 1)
    found = known[order][pos] == ids
    if not found.all():
        bad = int(ids[np.flatnonzero(~found)[0]])
        raise InputError(f"node {bad} is not a pose of the graph", source=source)
    return order[pos]


def attach_gps(graph: PoseGraph, path: str) -> PoseGraph:
    """Attach the GPS CSV's fixes, projected to the planar frame at the first fix (rules and
    warnings: `linslam.io.gps.gps_fixes_from_csv`; warnings go to stderr, one line each)."""
    from linslam.io.gps import gps_fixes_from_csv

    gps, warnings = gps_fixes_from_csv(graph, path)
    for w in warnings:
        print(f"linslam: warning: {w}", file=sys.stderr)
    return graph.replace(gps=gps)


def apply_duplicate_policy(graph: PoseGraph, policy: str, source: str) -> PoseGraph:
    """Exact repeats of an edge: refuse (default), drop the repeats, or keep them."""
    dup = graph.duplicate_edges()
    if len(dup) == 0 or policy == "keep":
        return graph
    if policy == "drop":
        keep = np.ones(graph.n_edges, dtype=bool)
        keep[dup] = False
        return graph.with_edges(keep)
    e = int(dup[0])
    ids = graph.ids
    raise InputError(
        f"{len(dup)} duplicate edge(s): edge {ids[graph.i[e]]}-{ids[graph.j[e]]} (edge #{e + 1}) "
        "repeats an earlier edge exactly; use --duplicates drop or --duplicates keep",
        source=source,
    )


def _clean(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, np.generic):
        return _clean(v.item())
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def print_json(obj: dict[str, Any]) -> None:
    json.dump(_clean(obj), sys.stdout, sort_keys=False)
    sys.stdout.write("\n")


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
