"""The best-known optimum of a pose graph: GTSAM LM from several starts, lowest cost wins.

"The optimum" every accuracy figure on real data is measured against is not one LM run from one
guess: on some graphs LM from the spanning tree stops in a poor local minimum. Here GTSAM
Levenberg-Marquardt (the registered `gtsam-lm`, tight tolerances) runs from every start of
`OptimumConfig.starts` - constructions (`spanning-tree`, `odometry`, `bfs-tree`) and the
estimates of registered back-ends (`lago`, `fastsync`, `shonan` up to its size limit,
`linear-best`, `linear-paper`, ...) -
and the lowest final edge cost (`linslam.cost.graph_cost`) is f*. Every start's final cost,
its ATE against the winner (SE(2)-aligned) and any error are recorded; a start that fails is
recorded, not fatal, and only when every start fails is it a `SolverError`.

What the optimum depends on is the objective and what the starts are built from: pose count,
vertex ids, edges, measurements, information, edge kinds (the spanning tree and the odometry
start follow them) and the anchor. It does not depend on the file's vertex poses, its GPS fixes
or a truth: those are removed before any start runs (the vertex poses are not a start), so a
graph read from OUT.g2o with an estimate as its vertices has the same optimum as its source.
The poses are returned in one gauge: the anchor pose at the origin.

Results are cached on disk, keyed by that content hash, the GTSAM version, the version of the
code that computes the optimum (`code_version`: a hash of its source files, so an entry written
by other code is never read) and the config: in `cache_dir` if given, else
`$LINSLAM_CACHE/optima`, else `$XDG_CACHE_HOME/linslam/optima`, else `~/.cache/linslam/optima`.
An entry is a JSON file (the record) and a g2o file (the poses as vertices), both written
atomically, no pickle. An entry is trusted only when its keys match and the cost of its poses
recomputed on the graph equals its f*; anything else is recomputed (with a warning).

A self-consistent entry can still be wrong (written by hand, or by a start that stopped early):
`best_known_optimum(..., estimate=poses)` checks the estimate being measured against it, and an
estimate whose cost is below f* beyond round-off (`BELOW_OPTIMUM_TOLERANCE`) is flagged (a
warning) and the optimum recomputed with LM from that estimate as one more start, named in the
record, which replaces the entry.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import json
import math
import os
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order

from linslam import se2
from linslam.config import to_dict
from linslam.cost import graph_cost
from linslam.errors import InputError, SolverError
from linslam.estimate import Estimate
from linslam.graph import EdgeKind, PoseGraph, require_connected
from linslam.metrics import map_extent, trajectory_error
from linslam.spanning import spanning_tree_guess
from linslam.types import FloatArray

#: the registered method that refines every start
LM_METHOD = "gtsam-lm"
#: starts that are constructions from the measurements, not registered back-ends
CONSTRUCTED_STARTS = ("spanning-tree", "odometry", "bfs-tree")
#: the version of the cache entry layout; bump it when the JSON record changes meaning
CACHE_FORMAT = 2
#: modules whose source decides the optimum (objective, starts, LM): `code_version` hashes them
OPTIMUM_MODULES = ("linslam.optimum", "linslam.cost", "linslam.spanning",
                   "baselines.gtsam_graph", "baselines.gtsam_optim", "baselines.shonan")
#: an estimate whose cost is below f* by more than this fraction of f* is not round-off:
#: the cached f* is not the best-known optimum
BELOW_OPTIMUM_TOLERANCE = 1e-9

Warn = Callable[[str], None]
"""warn(message): how a caveat about the cache or the optimum reaches the user."""


class OptimumCacheWarning(UserWarning):
    """An unusable or unwritable cache entry, or an estimate below the cached f*."""


def python_warning(message: str) -> None:
    """The default `Warn`: an `OptimumCacheWarning` through Python's `warnings`."""
    warnings.warn(message, OptimumCacheWarning, stacklevel=4)  # best_known_optimum's caller


@dataclass(frozen=True)
class OptimumConfig:
    """How the best-known optimum is searched for and when it is called flat."""

    starts: tuple[str, ...] = (
        "spanning-tree",
        "odometry",
        "bfs-tree",
        "lago",
        "fastsync",
        "shonan",
        "linear-best",
        "linear-paper",
    )
    """Starts of LM, in order (ties in final cost go to the earlier start). `spanning-tree` is
    the MST guess preferring odometry (what `gtsam-lm` starts from), `odometry` the
    composition of the odometry edges alone (fails when the odometry chain breaks), `bfs-tree`
    the composition along a breadth-first tree from the anchor (fewest edges to every pose, so
    loop closures shortcut the drift of long chains; beyond the issue, added because it reaches
    the best minimum on generated graphs where the spanning tree does not); `shonan` is
    certifiable rotation averaging (the field's answer to bad starts), which refuses graphs above
    its `max_poses` (a time budget): there it is a failed start, recorded in `start_errors`;
    any other name is a registered method (default config) whose estimate is the start."""
    relative_error_tol: float = 1e-10
    """LM stops when the cost decreases by less than this fraction."""
    absolute_error_tol: float = 1e-10
    """LM stops when the cost decreases by less than this amount."""
    max_iterations: int = 1000
    """Most LM iterations per start."""
    lambda_upper_bound: float = 1e10
    """LM gives up when its damping would exceed this (GTSAM's default is 1e5; a higher bound
    lets a run keep trying smaller steps before it stops)."""
    tie_tolerance: float = 1e-9
    """Final costs within this fraction of the lowest are one minimum reached by round-off
    apart; the earliest such start is the winner (so `start` says which start is enough)."""
    flat_cost_tolerance: float = 1e-3
    """Minima whose cost is within this fraction of f* count as agreeing in cost (0.1 %)."""
    flat_ate_fraction: float = 0.01
    """The optimum is flat when such a minimum lies further than this fraction of the map's
    extent from the best one in ATE (1 %)."""

    def __post_init__(self) -> None:
        if not self.starts:
            raise InputError("OptimumConfig.starts is empty")
        if len(set(self.starts)) != len(self.starts):
            raise InputError(f"OptimumConfig.starts repeats a name: {self.starts}")
        if self.max_iterations < 1:
            raise InputError(f"OptimumConfig.max_iterations must be >= 1: {self.max_iterations}")
        for name in ("relative_error_tol", "absolute_error_tol", "tie_tolerance",
                     "flat_cost_tolerance", "flat_ate_fraction"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise InputError(f"OptimumConfig.{name} must be finite and >= 0: {v!r}")
        if not (math.isfinite(self.lambda_upper_bound) and self.lambda_upper_bound > 0):
            raise InputError(f"OptimumConfig.lambda_upper_bound must be > 0: "
                             f"{self.lambda_upper_bound!r}")

    def lm_overrides(self) -> dict[str, str]:
        """The `--set` overrides of `gtsam-lm` that make its runs tight."""
        return {
            "relative_error_tol": repr(self.relative_error_tol),
            "absolute_error_tol": repr(self.absolute_error_tol),
            "max_iterations": str(self.max_iterations),
            "lambda_upper_bound": repr(self.lambda_upper_bound),
            "use_gps": "false",
        }


@dataclass(frozen=True, eq=False)
class BestKnownOptimum:
    """The lowest-cost LM minimum over the starts, with what every start reached."""

    poses: FloatArray
    """The best minimum (n, 3), anchor pose at the origin."""
    f_star: float
    """Its edge cost (`linslam.cost.graph_cost`): the best-known f* (the lowest final cost,
    or one within `tie_tolerance` of it reached by an earlier start)."""
    start: str
    """Name of the start whose LM run reached f*."""
    start_costs: dict[str, float]
    """Final edge cost of LM from each start that ran."""
    start_ate: dict[str, float]
    """ATE RMSE (SE(2)-aligned, metres) of each start's minimum against the best one."""
    flat: bool
    """True when a minimum within `flat_cost_tolerance` of f* lies more than
    `flat_ate_fraction` of the extent away in ATE: ATE against this optimum is unreliable."""
    extent: float
    """The map's extent (`linslam.metrics.map_extent` of the best minimum), metres."""
    graph_hash: str
    """Content hash of the graph (see the module docstring)."""
    gtsam_version: str
    """Version of the installed GTSAM that computed it."""
    code_version: str = ""
    """`code_version()` of the code that computed it."""
    start_errors: dict[str, str] = field(default_factory=dict)
    """Starts that failed (their back-end or LM raised or gave non-finite poses): the message."""
    start_status: dict[str, str] = field(default_factory=dict)
    """LM's status from each start (converged, max_iterations, failed = gave up at its
    largest damping, which still leaves a usable minimum when its cost is finite)."""
    start_iterations: dict[str, int] = field(default_factory=dict)
    """LM iterations from each start."""
    start_initial_costs: dict[str, float] = field(default_factory=dict)
    """Edge cost of each start before LM."""
    start_seconds: dict[str, float] = field(default_factory=dict)
    """Wall time of each start (its back-end plus LM), seconds, in the run that computed it."""
    config: dict[str, Any] = field(default_factory=dict)
    """The `OptimumConfig` it was computed with."""
    from_cache: bool = False
    """True when read from the disk cache."""


# ----- the graph's identity -------------------------------------------------------------------


def objective_graph(graph: PoseGraph) -> PoseGraph:
    """The graph without what the optimum does not depend on (vertex poses, GPS, truth)."""
    return graph.replace(initial=None, gps=None, truth=None)


def graph_hash(graph: PoseGraph) -> str:
    """SHA-256 over pose count, ids, edges, measurements, information, edge kinds, anchor."""
    h = hashlib.sha256(b"linslam-optimum-graph-v1")
    h.update(np.array([graph.n_poses, graph.n_edges, graph.anchor], dtype=np.int64).tobytes())
    for arr in (graph.ids, graph.i, graph.j, graph.measurement, graph.information, graph.kinds()):
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


def gtsam_version() -> str:
    """The installed GTSAM's version ("none" when it is not installed)."""
    try:
        return version("gtsam")
    except PackageNotFoundError:
        return "none"


@functools.cache
def code_version() -> str:
    """SHA-256 (first 16 hex digits) of the source of `OPTIMUM_MODULES`: changes whenever the
    code that computes the optimum does (the package version does not)."""
    h = hashlib.sha256(b"linslam-optimum-code-v1")
    for name in OPTIMUM_MODULES:
        spec = importlib.util.find_spec(name)
        origin = spec.origin if spec is not None else None
        h.update(name.encode() + b"\0")
        h.update(Path(origin).read_bytes() if origin and os.path.isfile(origin) else b"missing")
    return h.hexdigest()[:16]


def default_cache_dir() -> Path:
    """`$LINSLAM_CACHE/optima`, else `$XDG_CACHE_HOME/linslam/optima`, else ~/.cache/..."""
    root = os.environ.get("LINSLAM_CACHE")
    if root:
        return Path(root) / "optima"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "linslam" / "optima"


def _config_hash(config: OptimumConfig) -> str:
    text = json.dumps(to_dict(config), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def cache_paths(
    graph: PoseGraph, config: OptimumConfig, cache_dir: str | os.PathLike[str]
) -> tuple[Path, Path]:
    """(JSON record, g2o poses) of the graph's cache entry."""
    key = graph_hash(objective_graph(graph))[:32]
    stem = f"{key}-{_config_hash(config)}-gtsam{gtsam_version()}-code{code_version()}"
    folder = Path(cache_dir)
    return folder / f"{stem}.json", folder / f"{stem}.g2o"


# ----- the starts -----------------------------------------------------------------------------


def odometry_guess(graph: PoseGraph) -> FloatArray:
    """Poses composed along the odometry edges alone; `SolverError` when they do not connect."""
    odometry = graph.with_edges(graph.kinds() == EdgeKind.ODOMETRY)
    count, _ = odometry.components()
    if count > 1:
        raise SolverError(f"the odometry edges leave {count} components (the chain breaks)")
    return spanning_tree_guess(odometry.replace(initial=None))


def bfs_tree_guess(graph: PoseGraph) -> FloatArray:
    """Poses composed along a breadth-first tree of the graph rooted at the anchor."""
    n = graph.n_poses
    adjacency = coo_matrix((np.ones(graph.n_edges), (graph.i, graph.j)), shape=(n, n)).tocsr()
    _, parent = breadth_first_order(adjacency, graph.anchor, directed=False)
    child = np.flatnonzero(parent >= 0)
    tree_keys = np.minimum(child, parent[child]) * n + np.maximum(child, parent[child])
    edge_keys = np.minimum(graph.i, graph.j) * n + np.maximum(graph.i, graph.j)
    # the spanning tree prefers odometry edges: with exactly the BFS tree's edges labelled
    # odometry, the tree they form already spans the graph, so it is the one composed along
    in_tree = np.isin(edge_keys, tree_keys)
    kinds = np.where(in_tree, EdgeKind.ODOMETRY, EdgeKind.LOOP).astype(np.int8)
    return spanning_tree_guess(graph.replace(kind=kinds))


def start_poses(graph: PoseGraph, name: str) -> FloatArray:
    """The start `name`: a construction, or the estimate of the registered method `name`."""
    if name == "spanning-tree":
        return spanning_tree_guess(graph)
    if name == "odometry":
        return odometry_guess(graph)
    if name == "bfs-tree":
        return bfs_tree_guess(graph)
    from linslam.methods import get_method

    method = get_method(name)
    with warnings.catch_warnings():
        # a start's own caveats (LAGO diagonalising the noise, ...) say nothing about the optimum
        warnings.simplefilter("ignore")
        est = method.solve(graph, method.config())
    if est.status == "failed":
        raise SolverError(f"{name} failed: {est.message}")
    return est.poses


def _lm(graph: PoseGraph, config: OptimumConfig) -> Callable[[FloatArray], Estimate]:
    """LM of the registry's `gtsam-lm` from given poses (its `initial=` argument)."""
    from linslam.methods import get_method

    method = get_method(LM_METHOD)
    lm_config = method.config(config.lm_overrides())
    return lambda poses: method.solve(graph, lm_config, poses)


def is_flat(
    f_star: float,
    start_costs: dict[str, float],
    start_ate: dict[str, float],
    extent: float,
    cost_tolerance: float = 1e-3,
    ate_fraction: float = 0.01,
) -> bool:
    """Whether minima agree in cost (within `cost_tolerance` of f*) but not in ATE (by more
    than `ate_fraction` of `extent`)."""
    limit = f_star + cost_tolerance * abs(f_star)
    return any(
        cost <= limit and start_ate.get(name, 0.0) > ate_fraction * extent
        for name, cost in start_costs.items()
    )


def _gauge(poses: FloatArray, anchor: int) -> FloatArray:
    return se2.compose(se2.inverse(poses[anchor]), poses)


@dataclass
class _Runs:
    """What every start reached, filled in start order."""

    poses: dict[str, FloatArray] = field(default_factory=dict)
    costs: dict[str, float] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)
    status: dict[str, str] = field(default_factory=dict)
    iterations: dict[str, int] = field(default_factory=dict)
    initial_costs: dict[str, float] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)


def _run_starts(
    graph: PoseGraph, config: OptimumConfig, given: Mapping[str, FloatArray]
) -> _Runs:
    """LM from every start of `config.starts`, then from each of the `given` poses."""
    from linslam.methods import get_method

    for name in config.starts:
        if name not in CONSTRUCTED_STARTS:
            get_method(name)  # an unknown name is a config error, not a failed start
    lm = _lm(graph, config)
    runs = _Runs()
    seen: list[tuple[FloatArray, str]] = []  # identical starts share one LM run
    for name in (*config.starts, *given):
        t0 = time.perf_counter()
        try:
            poses0 = np.asarray(given[name] if name in given else start_poses(graph, name),
                                dtype=np.float64)
            if poses0.shape != (graph.n_poses, 3) or not np.all(np.isfinite(poses0)):
                raise SolverError(f"{name} gave poses of shape {poses0.shape} or non-finite ones")
            twin = next((other for p, other in seen if np.array_equal(p, poses0)), None)
            if twin is None:
                seen.append((poses0, name))
                est = lm(poses0)
                poses, cost = np.asarray(est.poses, dtype=np.float64), graph_cost(graph, est.poses)
                if est.cost is None or not (math.isfinite(est.cost) and math.isfinite(cost)):
                    raise SolverError(f"LM from {name}: {est.message}")
                status, iterations = est.status, int(est.iterations)
            elif twin in runs.costs:
                poses, cost = runs.poses[twin], runs.costs[twin]
                status, iterations = runs.status[twin], runs.iterations[twin]
            else:
                raise SolverError(runs.errors[twin])
        except (InputError, SolverError, RuntimeError, ValueError, np.linalg.LinAlgError,
                MemoryError) as err:
            runs.errors[name] = " ".join(f"{type(err).__name__}: {err}".split())
            continue
        runs.poses[name] = poses
        runs.costs[name] = cost
        runs.status[name] = status
        runs.iterations[name] = iterations
        runs.initial_costs[name] = graph_cost(graph, poses0)
        runs.seconds[name] = time.perf_counter() - t0
    return runs


def compute_optimum(
    graph: PoseGraph,
    config: OptimumConfig | None = None,
    extra_starts: Mapping[str, FloatArray] | None = None,
) -> BestKnownOptimum:
    """The best-known optimum, computed now (no cache).

    `extra_starts` are more starts (name: poses), run after `config.starts` (so ties go to
    the configured ones); their names must differ from those.
    """
    config = config or OptimumConfig()
    given = dict(extra_starts or {})
    clash = sorted(set(given) & set(config.starts))
    if clash:
        raise InputError(f"extra start {clash[0]!r} is also a configured start")
    graph = objective_graph(graph)
    require_connected(graph, "best-known optimum")
    runs = _run_starts(graph, config, given)
    if not runs.costs:
        detail = "; ".join(f"{k}: {v}" for k, v in runs.errors.items())
        raise SolverError(f"best-known optimum of {graph.name or 'the graph'}: every start "
                          f"failed ({detail})")
    lowest = min(runs.costs.values())
    tied = lowest + config.tie_tolerance * abs(lowest)
    best = next(k for k, c in runs.costs.items() if c <= tied)  # runs.costs is in start order
    poses = _gauge(runs.poses[best], graph.anchor)
    start_ate = {k: trajectory_error(p, poses).ate_rmse for k, p in runs.poses.items()}
    start_ate[best] = 0.0
    extent = map_extent(poses)
    f_star = graph_cost(graph, poses)
    return BestKnownOptimum(
        poses=poses,
        f_star=f_star,
        start=best,
        start_costs=runs.costs,
        start_ate=start_ate,
        flat=is_flat(f_star, runs.costs, start_ate, extent, config.flat_cost_tolerance,
                     config.flat_ate_fraction),
        extent=extent,
        graph_hash=graph_hash(graph),
        gtsam_version=gtsam_version(),
        code_version=code_version(),
        start_errors=runs.errors,
        start_status=runs.status,
        start_iterations=runs.iterations,
        start_initial_costs=runs.initial_costs,
        start_seconds=runs.seconds,
        config=to_dict(config),
    )


# ----- the disk cache -------------------------------------------------------------------------


def _finite(v: float) -> float | None:
    return v if math.isfinite(v) else None


def _record(opt: BestKnownOptimum, poses_file: str, poses_sha256: str) -> dict[str, Any]:
    return {
        "format": CACHE_FORMAT,
        "graph_hash": opt.graph_hash,
        "gtsam_version": opt.gtsam_version,
        "code_version": opt.code_version,
        "config": opt.config,
        "n_poses": int(opt.poses.shape[0]),
        "poses_file": poses_file,
        "poses_sha256": poses_sha256,
        "f_star": opt.f_star,
        "start": opt.start,
        "start_costs": opt.start_costs,
        "start_ate": opt.start_ate,
        "flat": opt.flat,
        "extent": opt.extent,
        "start_errors": opt.start_errors,
        "start_status": opt.start_status,
        "start_iterations": opt.start_iterations,
        "start_initial_costs": opt.start_initial_costs,
        "start_seconds": {k: _finite(v) for k, v in opt.start_seconds.items()},
    }


def write_cache(
    opt: BestKnownOptimum, graph: PoseGraph, json_path: Path, g2o_path: Path
) -> None:
    """Write the entry: the poses as g2o vertices first, then the JSON record naming them."""
    from linslam.io import atomic_write, write_g2o

    vertices = PoseGraph(
        n_poses=graph.n_poses,
        i=np.zeros(0, np.int64),
        j=np.zeros(0, np.int64),
        measurement=np.zeros((0, 3)),
        information=np.zeros((0, 3, 3)),
        vertex_ids=graph.vertex_ids,
    )
    write_g2o(g2o_path, vertices, opt.poses)
    digest = hashlib.sha256(g2o_path.read_bytes()).hexdigest()
    record = _record(opt, g2o_path.name, digest)
    with atomic_write(json_path) as fh:
        json.dump(record, fh, indent=1, sort_keys=True, allow_nan=False)
        fh.write("\n")


def read_cache(
    graph: PoseGraph, config: OptimumConfig, json_path: Path, g2o_path: Path
) -> BestKnownOptimum:
    """The cached entry; `ValueError` (or an `InputError` from the reader) when it is not
    the entry of this graph and config, or its poses do not give its f*."""
    from linslam.io import read_g2o

    try:
        record = json.loads(json_path.read_text(encoding="utf-8"))
    except RecursionError:
        raise ValueError("the record is nested too deeply to be one") from None
    if not isinstance(record, dict):
        raise ValueError("the record is not a JSON object")
    expected = {
        "format": CACHE_FORMAT,
        "graph_hash": graph_hash(graph),
        "gtsam_version": gtsam_version(),
        "code_version": code_version(),
        "config": to_dict(config),
        "n_poses": graph.n_poses,
        "poses_file": g2o_path.name,
    }
    for key, want in expected.items():
        if record.get(key) != want:
            raise ValueError(f"{key} is {record.get(key)!r}, expected {want!r}")
    if hashlib.sha256(g2o_path.read_bytes()).hexdigest() != record["poses_sha256"]:
        raise ValueError("the poses file does not match its checksum")
    stored = read_g2o(g2o_path)
    if stored.initial is None or not np.array_equal(stored.ids, graph.ids):
        raise ValueError("the poses file does not hold the graph's vertices")
    poses = stored.initial
    f_star = float(record["f_star"])
    if not math.isclose(graph_cost(graph, poses), f_star, rel_tol=1e-9, abs_tol=1e-12):
        raise ValueError("the cost of the cached poses is not the recorded f*")
    start = str(record["start"])
    start_costs = {str(k): float(v) for k, v in record["start_costs"].items()}
    if start not in start_costs:
        raise ValueError(f"the winning start {start!r} has no recorded cost")
    return BestKnownOptimum(
        poses=poses,
        f_star=f_star,
        start=start,
        start_costs=start_costs,
        start_ate={str(k): float(v) for k, v in record["start_ate"].items()},
        flat=bool(record["flat"]),
        extent=float(record["extent"]),
        graph_hash=str(record["graph_hash"]),
        gtsam_version=str(record["gtsam_version"]),
        code_version=str(record["code_version"]),
        start_errors={str(k): str(v) for k, v in record["start_errors"].items()},
        start_status={str(k): str(v) for k, v in record["start_status"].items()},
        start_iterations={str(k): int(v) for k, v in record["start_iterations"].items()},
        start_initial_costs={
            str(k): float(v) for k, v in record["start_initial_costs"].items()
        },
        start_seconds={
            str(k): math.nan if v is None else float(v)
            for k, v in record["start_seconds"].items()
        },
        config=dict(record["config"]),
        from_cache=True,
    )


def best_known_optimum(
    graph: PoseGraph,
    config: OptimumConfig | None = None,
    cache_dir: str | os.PathLike[str] | None | bool = None,
    estimate: FloatArray | None = None,
    estimate_name: str = "estimate",
    warn: Warn = python_warning,
) -> BestKnownOptimum:
    """The best-known optimum of `graph`, from the disk cache when it holds it.

    `cache_dir=None` uses the user's cache folder (`default_cache_dir()`), a path that folder,
    `False` disables the cache. A missing or corrupt entry is computed and (re)written; an
    unwritable cache folder only costs the caching. `estimate` (n, 3), the poses about to be
    measured against the optimum: when its cost is below f* beyond round-off, the optimum is
    recomputed with LM from it as one more start (`estimate_name`) and the entry replaced.
    Each caveat is one message to `warn` (default: an `OptimumCacheWarning`).
    """
    config = config or OptimumConfig()
    objective = objective_graph(graph)
    if cache_dir is False:
        fresh = compute_optimum(objective, config)
        return _beaten_by(objective, config, fresh, estimate, estimate_name, None, warn) or fresh
    folder = default_cache_dir() if cache_dir is None or cache_dir is True else Path(cache_dir)
    json_path, g2o_path = cache_paths(objective, config, folder)
    opt = _cached(objective, config, json_path, g2o_path, warn)
    if opt is None:
        opt = compute_optimum(objective, config)
        _store(opt, objective, json_path, g2o_path, warn)
    better = _beaten_by(objective, config, opt, estimate, estimate_name, json_path, warn)
    if better is None:
        return opt
    _store(better, objective, json_path, g2o_path, warn)
    return better


def _cached(
    graph: PoseGraph, config: OptimumConfig, json_path: Path, g2o_path: Path, warn: Warn
) -> BestKnownOptimum | None:
    """The cache entry, or None when there is none or it is unusable (a warning)."""
    if not json_path.exists():
        return None
    try:
        return read_cache(graph, config, json_path, g2o_path)
    except (OSError, ValueError, KeyError, TypeError, AttributeError, InputError) as err:
        warn(f"recomputing the best-known optimum: cache entry {json_path} is unusable "
             f"({' '.join(str(err).split())})")
        return None


def _store(
    opt: BestKnownOptimum, graph: PoseGraph, json_path: Path, g2o_path: Path, warn: Warn
) -> None:
    """Write the entry; a folder that refuses only costs the caching (a warning)."""
    try:
        write_cache(opt, graph, json_path, g2o_path)
    except (OSError, InputError) as err:  # atomic_write reports OS errors as InputError
        warn(f"could not cache the best-known optimum in {json_path.parent}: "
             f"{' '.join(str(err).split())}")


def _beaten_by(
    graph: PoseGraph,
    config: OptimumConfig,
    opt: BestKnownOptimum,
    estimate: FloatArray | None,
    estimate_name: str,
    json_path: Path | None,
    warn: Warn,
) -> BestKnownOptimum | None:
    """The optimum recomputed with LM from `estimate` as one more start, when the estimate's
    cost is below f* beyond round-off (a warning); None otherwise."""
    if estimate is None:
        return None
    poses = np.asarray(estimate, dtype=np.float64)
    if poses.shape != (graph.n_poses, 3) or not np.all(np.isfinite(poses)):
        return None  # not a point of this graph: the caller's metrics say so
    f = graph_cost(graph, poses)
    if not f < opt.f_star - BELOW_OPTIMUM_TOLERANCE * abs(opt.f_star):
        return None
    name = estimate_name if estimate_name not in config.starts else f"estimate {estimate_name}"
    where = f"cache entry {json_path}" if opt.from_cache and json_path else "LM from every start"
    warn(f"{name} has cost {f:.10g}, below the best-known optimum f* = {opt.f_star:.10g} "
         f"({where}): recomputing it with LM from {name} as one more start")
    return compute_optimum(graph, config, {name: poses})
