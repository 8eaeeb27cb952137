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
- `timing_protocol(solve, graph, warmup)`: "measure what a user gets", the protocol of timed
  trials and of the benchmark's fresh processes. In order: one solve of `warmup`, a small
  generated graph of another structure than the trial's (`warmup_graph`: intel-like for a
  manhattan-like graph and the other way round, never the trial's edge list, so no per-graph
  cache is warm but imports, JIT-like first-use costs and the method's code paths are); then
  the first call on the trial's graph (the headline `first`, setup and solve apart, its peak
  memory above the RSS just before it: `solve_rss_mb`); then `repeats` further calls
  (`median`, every value kept). The 1-minute load average is read before the warm-up and after
  the last repeat. A rise below the memory reading's resolution is reported as the resolution
  (`solve_rss_floor` says so), never as 0.

The environment a measurement ran in is `experiments.environment`'s.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import multiprocessing
import os
import re
import resource
import statistics
import sys
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from linslam.errors import InputError
from linslam.estimate import Estimate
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


def graph_path(name: str | Path, data: str | Path | None = None) -> Path | None:
    """The file `load_graph(name, data)` reads: a registered data set's in `data` (an
    `InputError` when it is missing), a bare `NAME.g2o` in `data` (or the data directory), any
    other path as given (`resolve_file`); None for a generated `KIND-N` graph or a name that
    is no file."""
    from datasets import registry

    if isinstance(name, Path):
        return name
    if name in registry.DATASETS:
        return registry.path(name, data)
    if _GENERATED.match(name):
        return None
    if "/" in name or os.sep in name or Path(name).suffix in (".g2o", ".graph"):
        if data is not None and "/" not in name and os.sep not in name:
            return Path(data) / name
        return resolve_file(name)
    return None


def load_graph(name: str | Path, data: str | Path | None = None) -> PoseGraph:
    """A registered data set's graph (read from `data`, default the data directory), a
    generated `KIND-N` graph (seed 0) or a graph file (`graph_path`); an `InputError` for
    anything else."""
    from datasets import registry
    from datasets.generate import KINDS

    path = graph_path(name, data)
    if path is not None:
        return read_graph_file(path)
    match = _GENERATED.match(str(name))
    if match and match["kind"] in KINDS:
        return generated_graph(match["kind"], n=int(match["n"]))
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


# -- the timing protocol ------------------------------------------------------------------

TIMING_REPEATS = 5
"""Repeats after the first call in a timed trial (the protocol asks for at least 5)."""

WARMUP_POSES = 200
"""Poses of the generated warm-up graph: small, so the warm-up costs little."""

MEMORY_RESOLUTION_MB = os.sysconf("SC_PAGE_SIZE") / 2**20 if hasattr(os, "sysconf") else 1 / 256
"""The smallest RSS rise a reading can show (one page); a smaller rise is reported as this."""


def warmup_kind(structure: str) -> str:
    """The generator kind of the warm-up for a graph described by `structure` (its generator
    kind, data set name or file): intel-like for anything not intel-like (manhattan, city10000,
    other files), manhattan-like for an intel-like graph."""
    return "manhattan" if "intel" in structure.lower() else "intel"


def same_edges(a: PoseGraph, b: PoseGraph) -> bool:
    """Whether two graphs have the same edge list (the key of the linear back-end's per-graph
    ordering and pattern caches)."""
    import numpy as np

    return (a.n_poses == b.n_poses and a.n_edges == b.n_edges
            and bool(np.array_equal(a.i, b.i)) and bool(np.array_equal(a.j, b.j)))


def warmup_graph(structure: str, trial_graph: PoseGraph | None = None,
                 poses: int = WARMUP_POSES) -> tuple[str, PoseGraph]:
    """(label, graph) of the warm-up for a trial graph described by `structure`: a generated
    graph of `poses` poses of the other kind (`warmup_kind`), seed 0, or the next seed should
    it share `trial_graph`'s edge list."""
    kind = warmup_kind(structure)
    for seed in range(3):
        graph = generated_graph(kind, seed, n=poses)
        if trial_graph is None or not same_edges(graph, trial_graph):
            return f"{kind}-{poses}" + (f" seed {seed}" if seed else ""), graph
    raise InputError(f"no warm-up graph of kind {kind!r} differs from the trial's")


@dataclass(frozen=True)
class CallTime:
    """The time of one call of a back-end."""

    wall_s: float
    """Wall time of the whole call (the caller's clock)."""
    setup_s: float
    """The back-end's own setup (`Estimate.setup_s`)."""
    solve_s: float
    """The back-end's own solve (`Estimate.solve_s`)."""

    @property
    def total_s(self) -> float:
        """setup_s + solve_s, as `Estimate.total_s` and `linslam solve --json`."""
        return self.setup_s + self.solve_s


def call_time(wall_s: float, est: Estimate) -> CallTime:
    return CallTime(wall_s, float(est.setup_s), float(est.solve_s))


def median_time(times: list[CallTime]) -> CallTime:
    """Each figure's median over `times` (taken apart: the medians need not add up)."""
    return CallTime(statistics.median(t.wall_s for t in times),
                    statistics.median(t.setup_s for t in times),
                    statistics.median(t.solve_s for t in times))


@dataclass(frozen=True)
class ProtocolResult:
    """What `timing_protocol` measured."""

    estimate: Estimate
    """The first call's estimate (the one a user gets)."""
    first: CallTime
    """The first call on the graph, after the warm-up."""
    repeats: tuple[CallTime, ...]
    """The calls after it, in order."""
    warmup: str
    """The warm-up graph's label, with " (failed: ...)" when the method refused it."""
    load_before: float | None
    """1-minute load average before the warm-up (None where the system has none)."""
    load_after: float | None
    """1-minute load average after the last call."""
    rss_before_mb: float
    """RSS just before the first call, MB."""
    rss_peak_mb: float
    """Peak RSS during the first call, MB."""
    solve_rss_floor: bool
    """True when the rise was below the reading's resolution (`solve_rss_mb` is then that)."""
    memory_reading: str
    """How the peak was read: "hwm-reset" (VmHWM after /proc/self/clear_refs), "sampled"
    (VmRSS every millisecond) or "maxrss" (the process's peak so far)."""

    @property
    def median(self) -> CallTime | None:
        """The repeats' medians (None without repeats)."""
        return median_time(list(self.repeats)) if self.repeats else None

    @property
    def solve_rss_mb(self) -> float:
        """The first call's peak RSS above the level just before it (at least the reading's
        resolution)."""
        return max(self.rss_peak_mb - self.rss_before_mb, MEMORY_RESOLUTION_MB)


def load_average() -> float | None:
    """The 1-minute load average, None where the system has none."""
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return None


def release_free_memory() -> None:
    """Collect garbage and hand freed heap pages back to the system (glibc `malloc_trim`), so
    that memory a solve reuses from an earlier call counts as a rise above the level before it."""
    gc.collect()
    libc = ctypes.util.find_library("c")
    if libc and sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(libc).malloc_trim(0)
        except (OSError, AttributeError):
            pass


class _RssSampler:
    """The largest VmRSS seen, read every millisecond in a thread (where the peak mark cannot
    be reset)."""

    def __init__(self) -> None:
        self.peak = proc_status_mb("VmRSS") or 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.wait(0.001):
            self.peak = max(self.peak, proc_status_mb("VmRSS") or 0.0)

    def __enter__(self) -> _RssSampler:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, proc_status_mb("VmRSS") or 0.0)


def measured_first_call(fn: Callable[[], T]) -> tuple[float, T, float, float, str]:
    """(wall seconds, result, RSS before, peak RSS during, how the peak was read) of one call:
    freed memory released first, the peak mark reset where Linux allows it, else VmRSS sampled,
    else the process's `ru_maxrss`."""
    release_free_memory()
    if reset_peak_rss():
        before = proc_status_mb("VmRSS")
        elapsed, result = timed(fn)
        peak = proc_status_mb("VmHWM")
        if before is not None and peak is not None:
            return elapsed, result, before, peak, "hwm-reset"
    if proc_status_mb("VmRSS") is not None:
        with _RssSampler() as sampler:
            before = sampler.peak
            elapsed, result = timed(fn)
        return elapsed, result, before, sampler.peak, "sampled"
    before = peak_rss_mb()
    elapsed, result = timed(fn)
    return elapsed, result, before, peak_rss_mb(), "maxrss"


def timing_protocol(solve: Callable[[PoseGraph], Estimate], graph: PoseGraph,
                    warmup: tuple[str, PoseGraph] | None, repeats: int = TIMING_REPEATS,
                    ) -> ProtocolResult:
    """The protocol (module docstring): `solve` on the warm-up graph, then the first call on
    `graph` (time and memory), then `repeats` timed calls on it. A warm-up the method refuses
    (a `LinslamError`: another graph kind may lack what it needs) is recorded, not raised."""
    from linslam.errors import LinslamError

    load_before = load_average()
    label = "none"
    if warmup is not None:
        label, warm = warmup
        try:
            solve(warm)
        except LinslamError as err:
            label += f" (failed: {type(err).__name__})"
    wall, est, before, peak, reading = measured_first_call(lambda: solve(graph))
    later = []
    for _ in range(repeats):
        elapsed, again = timed(lambda: solve(graph))
        later.append(call_time(elapsed, again))
    return ProtocolResult(est, call_time(wall, est), tuple(later), label, load_before,
                          load_average(), before, peak, peak - before < MEMORY_RESOLUTION_MB,
                          reading)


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
    """BLAS/OpenMP threads of the solve (threadpoolctl; the linear back-end's automatic choice
    stays within it, `linslam.linear.threads.blas_limit`)."""
    reset_peak: bool = True
    """Reset the peak-RSS mark before the solve where possible (`measured_first_call`)."""
    warmup: bool = False
    """Solve `warmup_graph`'s graph with the same method first (`timing_protocol`)."""


def solve_once(request: SolveRequest) -> dict[str, Any]:
    """`request` in this process: the figures `fresh_solve` returns (status "ok"). With
    `request.warmup`, the method first solves `warmup_graph`'s graph (`timing_protocol`), and
    `warmup` names it."""
    from threadpoolctl import threadpool_limits

    from linslam.cost import graph_cost
    from linslam.methods import get_method
    from linslam.metrics import trajectory_error

    t = time.perf_counter()
    graph = load_graph(request.graph, request.data)
    load_s = time.perf_counter() - t
    method = get_method(request.method)
    config = method.config(dict(request.overrides))
    warmup = warmup_graph(request.graph, graph) if request.warmup else None

    def solve(g: PoseGraph) -> Estimate:
        return method.solve(g, config)

    with threadpool_limits(request.blas_threads):
        if request.reset_peak:
            result = timing_protocol(solve, graph, warmup, repeats=0)
            total, before, peak = result.first.wall_s, result.rss_before_mb, result.rss_peak_mb
            est = result.estimate
        else:
            if warmup is not None:
                solve(warmup[1])
            (total, est), before, peak = measure_memory(lambda: timed(lambda: solve(graph)),
                                                        reset=False)
    return {
        "status": "ok", "poses": graph.n_poses, "edges": graph.n_edges, "load_s": load_s,
        "total_s": total, "setup_s": est.setup_s, "solve_s": est.solve_s,
        "phases": dict(est.phases or {}), "before_mb": before, "peak_mb": peak,
        "warmup": warmup[0] if warmup is not None else None,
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
