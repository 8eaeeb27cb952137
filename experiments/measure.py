"""Measuring, in one place: a graph by name or file, a method's time and memory in a fresh
process, and the memory readers behind both.

- `load_graph(name)`: a registered real data set (`intel`, read from the data directory), a
  generator spec `KIND-N` (`manhattan-3500`, `intel-2000`: N poses, seed 0, the generator's
  defaults) or a graph file (a bare `intel.g2o` in the data directory, any other path as
  given); anything else is an `InputError`. The experiment trial and the benchmarks load
  through it.
- `fresh_solve(request)`: one load and one solve of a registered method in a spawned child
  process (nothing of the caller's state, caches or heap), BLAS pinned (threadpoolctl); its
  wall time, phases, the cost and, with a truth, the ATE, and the peak RSS above the pre-solve
  level. A child that raises, dies or outlives its timeout is a result with `status` "failed"
  or "timeout" and an `error` line, never a traceback in the caller.
- `measure_memory(fn)`: the one memory reader: the RSS before `fn` and its peak during it.
  Where Linux lets the high-water mark be reset (`/proc/self/clear_refs`), the peak is `fn`'s
  own; elsewhere (or with `reset=False`) both are the process's `ru_maxrss` so far.

The environment a measurement ran in is `experiments.environment`'s.
"""

from __future__ import annotations

import gc
import multiprocessing
import os
import re
import resource
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from linslam.errors import InputError
from linslam.graph import PoseGraph

T = TypeVar("T")

_GENERATED = re.compile(r"^(?P<kind>[A-Za-z_:]+)-(?P<n>[0-9]+)$")


# -- graphs -------------------------------------------------------------------------------


def resolve_file(name: str) -> Path:
    """A real graph file: a bare name (no folder, "intel.g2o") in the data directory only, so a
    file of that name in the current folder never shadows the data set; any other path
    ("./intel.g2o", "maps/intel.g2o", absolute) as given."""
    # the text, not the Path: Path("./intel.g2o") forgets the "./" that makes it explicit
    if "/" in name or os.sep in name:
        return Path(name).expanduser()
    from datasets.registry import data_dir

    return Path(data_dir()) / name


def read_graph_file(path: Path) -> PoseGraph:
    """The graph in `path`; an `InputError` naming it when it does not exist."""
    from linslam.io import read_graph

    if not path.exists():
        raise InputError("data set file not found (run `linslam datasets fetch`)",
                         source=str(path))
    return read_graph(path)


def generated_graph(kind: str, seed: int = 0, **options: object) -> PoseGraph:
    """A generated graph of `kind` (`datasets.generate`'s kinds and options)."""
    from datasets.generate import config_from_cli, generate

    return generate(config_from_cli(kind=kind, seed=seed, **options))


def load_graph(name: str | Path, data: str | Path | None = None) -> PoseGraph:
    """A registered data set's graph (read from `data`, default the data directory), a
    generated `KIND-N` graph (seed 0) or a graph file; an `InputError` for anything else."""
    from datasets import registry

    if isinstance(name, Path):
        return read_graph_file(name)
    if name in registry.DATASETS:
        from linslam.io import read_graph

        return read_graph(registry.path(name, data))
    match = _GENERATED.match(name)
    if match:
        from datasets.generate import KINDS

        if match["kind"] in KINDS:
            return generated_graph(match["kind"], n=int(match["n"]))
    if "/" in name or os.sep in name or Path(name).suffix in (".g2o", ".graph"):
        if data is not None and "/" not in name and os.sep not in name:
            return read_graph_file(Path(data) / name)
        return read_graph_file(resolve_file(name))
    from datasets.generate import KINDS

    raise InputError(f"unknown graph {name!r}: expected a data set ({', '.join(registry.DATASETS)}"
                     f"), a generated KIND-N ({', '.join(KINDS)}) or a graph file")


# -- memory -------------------------------------------------------------------------------


def peak_rss_mb() -> float:
    """Peak resident set size of this process so far (`ru_maxrss`), MB."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0


def proc_status_mb(key: str) -> float | None:
    """A `/proc/self/status` memory field (VmRSS, VmHWM) in MB; None where there is none."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def reset_peak_rss() -> bool:
    """Reset the process's peak-RSS mark (Linux >= 4.0: "5" to /proc/self/clear_refs), so that
    a later VmHWM is the peak of what ran since; False where that is not possible."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        return False
    return True


def measure_memory(fn: Callable[[], T], reset: bool = True) -> tuple[T, float, float]:
    """(fn's result, RSS before it, peak RSS during it), MB.

    With `reset` and where the kernel allows it, the peak mark is reset first, so the peak is
    `fn`'s own (a transient peak of earlier imports or loading would otherwise hide a small
    solve); elsewhere both figures are the process's `ru_maxrss` before and after."""
    resettable = reset and reset_peak_rss()
    before = proc_status_mb("VmRSS") if resettable else None
    if before is None:
        before = peak_rss_mb()
    result = fn()
    peak = proc_status_mb("VmHWM") if resettable else None
    if peak is None:
        peak = peak_rss_mb()
    return result, before, peak


# -- time ---------------------------------------------------------------------------------


def timed(fn: Callable[[], T]) -> tuple[float, T]:
    """(seconds, result) of one call, the garbage collector run before and held off during it,
    as `timeit` does (no collection of earlier calls' garbage mid-timing)."""
    gc.collect()
    gc.disable()
    try:
        t = time.perf_counter()
        result = fn()
        elapsed = time.perf_counter() - t
    finally:
        gc.enable()
    return elapsed, result


# -- fresh processes ----------------------------------------------------------------------


@dataclass(frozen=True)
class SolveRequest:
    """One load and solve for `fresh_solve`."""

    graph: str
    """The graph, as `load_graph` reads it (data set name, `KIND-N` or file)."""
    method: str
    """The registered method."""
    overrides: Mapping[str, str] = field(default_factory=dict)
    """`--set` style overrides of the method's config."""
    data: str | None = None
    """The data directory for data set names (None: `LINSLAM_DATA` or the cache folder)."""
    blas_threads: int = 1
    """BLAS/OpenMP threads of the solve (threadpoolctl)."""
    reset_peak: bool = True
    """Reset the peak-RSS mark before the solve where possible (see `measure_memory`)."""


def solve_once(request: SolveRequest) -> dict[str, Any]:
    """`request` in this process: the figures `fresh_solve` returns (status "ok")."""
    from threadpoolctl import threadpool_limits

    from linslam.cost import graph_cost
    from linslam.methods import get_method
    from linslam.metrics import trajectory_error

    t = time.perf_counter()
    graph = load_graph(request.graph, request.data)
    load_s = time.perf_counter() - t
    method = get_method(request.method)
    config = method.config(dict(request.overrides))

    def solve() -> tuple[float, Any]:
        t = time.perf_counter()
        est = method.solve(graph, config)
        return time.perf_counter() - t, est

    with threadpool_limits(request.blas_threads):
        (total, est), before, peak = measure_memory(solve, reset=request.reset_peak)
    return {
        "status": "ok", "poses": graph.n_poses, "edges": graph.n_edges, "load_s": load_s,
        "total_s": total, "setup_s": est.setup_s, "solve_s": est.solve_s,
        "phases": dict(est.phases or {}), "before_mb": before, "peak_mb": peak,
        "cost": graph_cost(graph, est.poses),
        "ate_truth_m": (trajectory_error(est.poses, graph.truth).ate_rmse
                        if graph.truth is not None else None),
    }


def _one_line(err: BaseException) -> str:
    return f"{type(err).__name__}: {' '.join(str(err).split())}"


def _child(task: Callable[..., dict[str, Any]], args: tuple[Any, ...], conn: Any) -> None:
    """The spawned child: the task's dict, or a failed result, sent on `conn`."""
    try:
        out = task(*args)
    except BaseException as err:  # noqa: BLE001 - the parent gets one line, not a traceback
        out = {"status": "failed", "error": _one_line(err)}
    conn.send(out)
    conn.close()


def run_fresh(task: Callable[..., dict[str, Any]], *args: Any,
              timeout: float | None = None) -> dict[str, Any]:
    """`task(*args)` in a fresh (spawned) process: its dict, or {"status": "failed" or
    "timeout", "error": one line} when it raises, dies (out of memory, a signal) or runs past
    `timeout` seconds (then it is killed). `task` must be a module-level function."""
    ctx = multiprocessing.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(task, args, child), daemon=True)
    proc.start()
    child.close()
    try:
        if not parent.poll(timeout):
            proc.kill()
            return {"status": "timeout", "error": f"> {timeout:g} s"}
        return dict(parent.recv())
    except (EOFError, OSError):  # the child died before it could answer
        proc.join()
        return {"status": "failed", "error": f"exit {proc.exitcode}: killed or crashed"}
    finally:
        parent.close()
        proc.join()


def fresh_solve(request: SolveRequest, timeout: float | None = None) -> dict[str, Any]:
    """`request` in a fresh process (`solve_once`'s figures, or a failed or timeout result)."""
    return run_fresh(solve_once, request, timeout=timeout)
