"""Time to accuracy: how long each pipeline needs to reach f/f* <= 1.001 (issue 24 item 5).

A fast wrong answer is not a result, so the scaling question is asked of answers that are
right: for each Manhattan-like graph (`datasets.generate`, kind `manhattan`, N poses, a seed)
and each pipeline - a start, then GTSAM Levenberg-Marquardt from it -

- `linear+lm`: linear-best (whatever it is when this runs), then LM;
- `lago+lm`: LAGO, then LM;
- `shonan+lm`: Shonan, then LM (refused above Shonan's `max_poses`: a "refused" record);
- `lm-from-odometry`: the odometry chain composed, then LM (`gtsam-lm` with `initial=odometry`);

the run records a trace: the start's cost at the moment the start returned, then the edge
cost f (`linslam.cost.graph_cost`) after every LM iteration at the elapsed time so far (start,
factor-graph build and iterations; the cost evaluation of the trace itself is off the clock).
LM is stepped with `LevenbergMarquardtOptimizer.iterate()` and stops as `optimize()` would
(GTSAM's `checkConvergence` with the `LMConfig` tolerances, or its iteration cap), or when the
clock passes the per-run budget. One more run per graph, `truth+lm` (LM from the generator's
truth), is not a pipeline but helps fix f*.

f* (the best-known optimum of the graph) is the lowest f any run of that graph reached (the
pipelines' and truth+lm's traces); the summary names the run and iteration it came from. The
time to accuracy is the first trace time with f <= `accuracy` * f*; a run whose trace never
gets there is "not reached" (with the reason: converged above it, iteration cap, budget,
refused, failed, timeout).

Every run is one fresh spawned process (`experiments.measure.run_fresh`), BLAS pinned
(threadpoolctl) to `blas_threads`, after a warm-up of the same pipeline on a small graph of the
other kind (`experiments.measure.warmup_graph`), with the 1-minute load average before and
after and the peak RSS. Each run is one JSON record `runs/manhattan-N-sS-PIPELINE.json`
written atomically, so a stopped plan resumes: a record with the same settings is not run
again. `summary.json` (f*, the time to accuracy per run, the traces as f/f*) is rewritten from
the records after every run; `reports.time_to_accuracy` draws the figure and table from it.

    python -m experiments.time_to_accuracy --out results/time-to-accuracy \
        --sizes 10000 30000 --seeds 0 --budget 600
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from linslam.config import to_dict
from linslam.errors import InputError
from linslam.io.atomic import atomic_write
from linslam.types import FloatArray

#: pipeline -> its start (an `initial` of `baselines.gtsam_optim`, or "truth")
PIPELINES: dict[str, str] = {
    "linear+lm": "linear-best",
    "lago+lm": "lago",
    "shonan+lm": "shonan",
    "lm-from-odometry": "odometry",
}
#: the run from the generator's truth, which only helps fix f*
REFERENCE = "truth+lm"
SIZES = (10_000, 30_000, 100_000, 300_000, 1_000_000)
ACCURACY = 1.001
BUDGET_S = 600.0
RECORD_FORMAT = 1
#: record statuses that are no measurement: run again on resume
_RETRY = ("failed", "timeout")


@dataclass(frozen=True)
class TraceRequest:
    """One run: a generated graph, a start and LM stepped from it."""

    poses: int
    """Poses of the generated graph."""
    seed: int
    """The generator's seed."""
    pipeline: str
    """A key of `PIPELINES`, or `REFERENCE`."""
    kind: str = "manhattan"
    """The generator kind (`datasets.generate.KINDS`)."""
    budget_s: float = BUDGET_S
    """LM stops after the iteration at which the elapsed time (start included) passes this."""
    max_iterations: int = 100
    """LM's iteration cap (`LMConfig.max_iterations`; the registered pipelines' 100)."""
    blas_threads: int = 1
    """BLAS/OpenMP threads of the run (threadpoolctl)."""
    warmup: bool = True
    """Run the pipeline on `warmup_graph`'s small graph first (imports, first-use costs)."""


@dataclass(frozen=True)
class PlanConfig:
    """A plan: every (size, seed, pipeline), plus the truth run per graph."""

    sizes: tuple[int, ...] = SIZES
    """Poses of the generated graphs."""
    seeds: tuple[int, ...] = (0,)
    """Generator seeds per size."""
    pipelines: tuple[str, ...] = tuple(PIPELINES)
    """The pipelines run (keys of `PIPELINES`)."""
    kind: str = "manhattan"
    """The generator kind."""
    budget_s: float = BUDGET_S
    """Per-run budget of elapsed time, seconds (start included)."""
    max_iterations: int = 100
    """LM's iteration cap."""
    accuracy: float = ACCURACY
    """The time to accuracy is the first time f <= accuracy * f*."""
    blas_threads: int = 1
    """BLAS threads of every run."""
    reference: bool = True
    """Also run LM from the truth for f*."""
    timeout_slack_s: float = 900.0
    """A child still running this long past its budget is killed (a "timeout" record): the
    budget is checked between LM iterations, and generating a large graph takes time too."""

    def __post_init__(self) -> None:
        for n in self.sizes:
            if n < 2:
                raise InputError(f"--sizes: {n} poses; expected at least 2")
        unknown = [p for p in self.pipelines if p not in PIPELINES]
        if unknown:
            raise InputError(f"--pipelines: unknown pipeline {unknown[0]!r}; expected one of "
                             + ", ".join(PIPELINES))
        if not (self.budget_s > 0 and math.isfinite(self.budget_s)):
            raise InputError(f"--budget: {self.budget_s}; expected a positive number of seconds")
        if self.max_iterations < 1:
            raise InputError(f"--max-iterations: {self.max_iterations}; expected at least 1")
        if not self.accuracy >= 1.0:
            raise InputError(f"--accuracy: {self.accuracy}; expected a ratio of at least 1")
        if self.blas_threads < 1:
            raise InputError(f"--blas-threads: {self.blas_threads}; expected at least 1")


# ----- the trace -------------------------------------------------------------------------


@dataclass
class Trace:
    """Elapsed seconds and edge cost f: the start's at index 0, then one per LM iteration."""

    seconds: list[float] = field(default_factory=list)
    f: list[float] = field(default_factory=list)

    def add(self, seconds: float, f: float) -> None:
        self.seconds.append(float(seconds))
        self.f.append(float(f))


def time_to_accuracy(seconds: Sequence[float], f: Sequence[float], f_star: float,
                     accuracy: float = ACCURACY) -> tuple[float, int] | None:
    """(time, index) of the first trace point with f <= accuracy * f*; None: not reached."""
    limit = accuracy * f_star
    for k, (t, fk) in enumerate(zip(seconds, f, strict=True)):
        if fk <= limit:
            return float(t), k
    return None


def start_poses(graph: Any, start: str) -> FloatArray:
    """The start of a pipeline: the truth, or `baselines.gtsam_optim.initial_poses` (the code
    path of the registered `linear+lm`, `lago+lm`, `shonan+lm`, `gtsam-lm initial=odometry`)."""
    import numpy as np

    if start == "truth":
        if graph.truth is None:
            raise InputError("truth+lm: the graph has no truth")
        return np.asarray(graph.truth, dtype=np.float64)
    from baselines.gtsam_optim import initial_poses

    poses, _, _ = initial_poses(graph, start, None)  # type: ignore[arg-type]
    return np.asarray(poses, dtype=np.float64)


def lm_trace(graph: Any, poses0: FloatArray, start_s: float, config: Any,
             budget_s: float) -> tuple[Trace, str, float]:
    """(trace, stop reason, build seconds) of LM stepped from `poses0`, the clock starting at
    `start_s`. Stop reasons: "converged", "max_iterations", "budget", "failed"."""
    import gtsam

    from baselines.gtsam_graph import poses_from_values
    from baselines.gtsam_optim import build_problem, lm_params
    from linslam.cost import graph_cost

    trace = Trace()
    trace.add(start_s, graph_cost(graph, poses0))
    t = time.perf_counter()
    problem = build_problem(graph, config, poses0, "gtsam-lm")
    params = lm_params(config)
    optimizer = gtsam.LevenbergMarquardtOptimizer(problem.fg, problem.values, params)
    build_s = time.perf_counter() - t
    clock = start_s + build_s
    before = float(optimizer.error())
    if before <= config.error_tol:
        return trace, "converged", build_s
    while True:
        t = time.perf_counter()
        try:
            optimizer.iterate()
        except RuntimeError:
            return trace, "failed", build_s
        clock += time.perf_counter() - t
        after = float(optimizer.error())
        f = graph_cost(graph, poses_from_values(optimizer.values(), graph.n_poses))
        trace.add(clock, f)
        if not (math.isfinite(after) and math.isfinite(f)):
            return trace, "failed", build_s
        # the loop of GTSAM's NonlinearOptimizer::defaultOptimize
        if gtsam.checkConvergence(config.relative_error_tol, config.absolute_error_tol,
                                  config.error_tol, before, after):
            return trace, "converged", build_s
        if int(optimizer.iterations()) >= config.max_iterations:
            return trace, "max_iterations", build_s
        if clock > budget_s:
            return trace, "budget", build_s
        before = after


def _pipeline_on(graph: Any, request: TraceRequest, config: Any,
                 budget_s: float) -> tuple[Trace, str, float, float]:
    start = "truth" if request.pipeline == REFERENCE else PIPELINES[request.pipeline]
    t = time.perf_counter()
    poses0 = start_poses(graph, start)
    start_s = time.perf_counter() - t
    trace, stop, build_s = lm_trace(graph, poses0, start_s, config, budget_s)
    return trace, stop, start_s, build_s


def trace_run(request: TraceRequest) -> dict[str, Any]:
    """`request` in this process: the run's record fields (status "ok" or "refused")."""
    from threadpoolctl import threadpool_limits

    from baselines.gtsam_optim import LMConfig
    from experiments.measure import (
        generated_graph,
        load_average,
        proc_status_mb,
        release_free_memory,
        reset_peak_rss,
        warmup_graph,
    )
    from linslam.errors import SolverInputError

    config = LMConfig(max_iterations=request.max_iterations)
    t = time.perf_counter()
    graph = generated_graph(request.kind, request.seed, n=request.poses)
    generate_s = time.perf_counter() - t
    out: dict[str, Any] = {"edges": graph.n_edges, "generate_s": generate_s,
                           "lm_config": to_dict(config), "load_before": load_average()}
    with threadpool_limits(request.blas_threads):
        if request.warmup:
            label, warm = warmup_graph(request.kind, graph)
            out["warmup"] = label
            try:
                _pipeline_on(warm, request, config, request.budget_s)
            except SolverInputError:
                out["warmup"] = f"{label} (refused)"
        release_free_memory()
        reset = reset_peak_rss()
        out["rss_before_mb"] = proc_status_mb("VmRSS")
        try:
            trace, stop, start_s, build_s = _pipeline_on(graph, request, config,
                                                         request.budget_s)
        except SolverInputError as err:
            out.update(status="refused", error=" ".join(str(err).split()),
                       load_after=load_average())
            return out
        out["peak_rss_mb"] = proc_status_mb("VmHWM") if reset else None
    out.update(status="ok", stop=stop, start_s=start_s, build_s=build_s,
               iterations=len(trace.f) - 1, seconds=trace.seconds, f=trace.f,
               final_f=trace.f[-1], load_after=load_average())
    return out


# ----- records and the plan --------------------------------------------------------------


def record_name(kind: str, poses: int, seed: int, pipeline: str) -> str:
    return f"{kind}-{poses}-s{seed}-{pipeline}.json"


def _settings(request: TraceRequest) -> dict[str, Any]:
    """What a record must match to be reused on resume."""
    return {"format": RECORD_FORMAT, "kind": request.kind, "poses": request.poses,
            "seed": request.seed, "pipeline": request.pipeline, "budget_s": request.budget_s,
            "max_iterations": request.max_iterations, "blas_threads": request.blas_threads}


def finished_record(path: Path, request: TraceRequest) -> dict[str, Any] | None:
    """The record at `path` when it is a finished run of `request` (same settings, status
    neither failed nor timeout); None: run it (again)."""
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("status") in _RETRY:
        return None
    if any(record.get(k) != v for k, v in _settings(request).items()):
        return None
    return record


def run_one(request: TraceRequest, timeout_s: float) -> dict[str, Any]:
    """One run in a fresh process, as a record (the settings, then the run's fields)."""
    from experiments.environment import commit_label
    from experiments.measure import run_fresh

    record = _settings(request)
    record["commit"] = commit_label()  # a resumed plan may mix commits: each run names its own
    if request.pipeline == "shonan+lm":
        from baselines.shonan import ShonanConfig

        limit = ShonanConfig().max_poses
        if request.poses > limit:  # refused before a child generates the graph
            record.update(status="refused", error=f"shonan: the graph has {request.poses} "
                          f"poses, above max_poses={limit}")
            return record
    t = time.perf_counter()
    record.update(run_fresh(trace_run, request, timeout=timeout_s))
    record["wall_s"] = time.perf_counter() - t
    return record


def plan_requests(plan: PlanConfig) -> list[TraceRequest]:
    """Every run of `plan`, size by size (smallest first), the truth run last per graph."""
    names = [*plan.pipelines, *([REFERENCE] if plan.reference else [])]
    return [TraceRequest(n, seed, name, plan.kind, plan.budget_s, plan.max_iterations,
                         plan.blas_threads)
            for n in sorted(plan.sizes) for seed in plan.seeds for name in names]


def run_plan(plan: PlanConfig, out: Path, log: bool = True) -> dict[str, Any]:
    """Run every request of `plan` not already finished in `out/runs`, writing each record
    and then `out/summary.json`; the summary."""
    runs = out / "runs"
    for request in plan_requests(plan):
        path = runs / record_name(request.kind, request.poses, request.seed, request.pipeline)
        if finished_record(path, request) is not None:
            if log:
                print(f"skip {path.name} (finished)", file=sys.stderr, flush=True)
            continue
        record = run_one(request, plan.budget_s + plan.timeout_slack_s)
        with atomic_write(path) as fh:
            json.dump(record, fh, indent=1, allow_nan=False)
            fh.write("\n")
        if log:
            detail = (f"{record['stop']}, {record['iterations']} iterations, load "
                      f"{record['load_before']}" if record["status"] == "ok"
                      else record.get("error", ""))
            print(f"{path.name}: {record['status']} ({detail})", file=sys.stderr, flush=True)
        write_summary(plan, out)
    return write_summary(plan, out)


# ----- the summary -----------------------------------------------------------------------


def read_records(plan: PlanConfig, out: Path) -> list[dict[str, Any]]:
    """The finished records of `plan` in `out/runs` (plan order)."""
    found = []
    for request in plan_requests(plan):
        path = out / "runs" / record_name(request.kind, request.poses, request.seed,
                                          request.pipeline)
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):  # not run yet (a record is written whole or not at all)
            continue
        if isinstance(record, dict) and all(record.get(k) == v
                                            for k, v in _settings(request).items()):
            found.append(record)
    return found


def best_known(records: list[dict[str, Any]]) -> dict[str, Any] | None:
    """f* of one graph: the lowest f of any trace point of its records, with where it was
    reached; None when no record has a trace."""
    best: dict[str, Any] | None = None
    for r in records:
        for k, f in enumerate(r.get("f") or []):
            if math.isfinite(f) and (best is None or f < best["f_star"]):
                best = {"f_star": f, "run": r["pipeline"], "iteration": k}
    return best


def _not_reached_reason(record: dict[str, Any]) -> str:
    if record["status"] != "ok":
        return str(record["status"])
    return {"converged": "converged above", "max_iterations": "iteration cap",
            "budget": "budget", "failed": "LM failed"}.get(record["stop"], record["stop"])


def summarize(plan: PlanConfig, records: list[dict[str, Any]]) -> dict[str, Any]:
    """f* per graph and one row per record: time to accuracy (None: not reached, with why),
    final f/f*, iterations, the trace as f/f*."""
    graphs: list[dict[str, Any]] = []
    rows: list[dict[str, Any]] = []
    keys = dict.fromkeys((r["poses"], r["seed"]) for r in records)
    for poses, seed in keys:
        mine = [r for r in records if (r["poses"], r["seed"]) == (poses, seed)]
        best = best_known(mine)
        graphs.append({"poses": poses, "seed": seed, "edges": next(
            (r["edges"] for r in mine if "edges" in r), None), **(best or {"f_star": None}),
            "runs": sorted(r["pipeline"] for r in mine if r.get("f"))})
        for r in mine:
            row: dict[str, Any] = {
                "poses": poses, "seed": seed, "pipeline": r["pipeline"], "status": r["status"],
                "stop": r.get("stop"), "iterations": r.get("iterations"),
                "start_s": r.get("start_s"), "build_s": r.get("build_s"),
                "elapsed_s": r["seconds"][-1] if r.get("seconds") else None,
                "peak_rss_mb": r.get("peak_rss_mb"), "load_before": r.get("load_before"),
                "load_after": r.get("load_after"), "error": r.get("error"),
                "commit": r.get("commit"),
            }
            if best is not None and r.get("f"):
                f_star = best["f_star"]
                hit = time_to_accuracy(r["seconds"], r["f"], f_star, plan.accuracy)
                row.update(
                    reached=hit is not None,
                    time_to_accuracy_s=None if hit is None else hit[0],
                    iterations_to_accuracy=None if hit is None else hit[1],
                    final_ratio=r["f"][-1] / f_star if f_star > 0 else None,
                    trace_seconds=r["seconds"],
                    trace_ratio=[f / f_star for f in r["f"]] if f_star > 0 else None,
                )
            else:
                row.update(reached=False, time_to_accuracy_s=None, final_ratio=None)
            if not row["reached"]:
                row["not_reached"] = _not_reached_reason(r)
            rows.append(row)
    return {
        "format": RECORD_FORMAT,
        "what": "time to f/f* <= accuracy per pipeline on generated graphs "
                "(experiments.time_to_accuracy)",
        "plan": to_dict(plan),
        "f_star_how": "lowest edge cost (linslam.cost.graph_cost) over every trace point of "
                      "the graph's runs: the pipelines' and LM from the generator's truth "
                      f"({REFERENCE}); `run` and `iteration` say where it was reached",
        "graphs": graphs,
        "rows": rows,
    }


def write_summary(plan: PlanConfig, out: Path) -> dict[str, Any]:
    """Summarize the records in `out/runs` into `out/summary.json` (atomically)."""
    from experiments.environment import environment

    summary = summarize(plan, read_records(plan, out))
    summary["environment"] = environment()
    summary["command"] = "python -m experiments.time_to_accuracy " + " ".join(
        _argv_of(plan, out))
    with atomic_write(out / "summary.json") as fh:
        json.dump(summary, fh, indent=1, allow_nan=False)
        fh.write("\n")
    return summary


def _argv_of(plan: PlanConfig, out: Path) -> list[str]:
    return ["--out", str(out), "--sizes", *map(str, plan.sizes), "--seeds",
            *map(str, plan.seeds), "--pipelines", *plan.pipelines, "--budget",
            f"{plan.budget_s:g}", "--max-iterations", str(plan.max_iterations),
            "--accuracy", f"{plan.accuracy:g}", "--blas-threads", str(plan.blas_threads),
            *([] if plan.reference else ["--no-reference"])]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path, help="folder of runs/ and summary")
    parser.add_argument("--sizes", nargs="+", type=int, default=list(SIZES))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0])
    parser.add_argument("--pipelines", nargs="+", default=list(PIPELINES))
    parser.add_argument("--budget", type=float, default=BUDGET_S, help="seconds per run")
    parser.add_argument("--max-iterations", type=int, default=100)
    parser.add_argument("--accuracy", type=float, default=ACCURACY)
    parser.add_argument("--blas-threads", type=int, default=1)
    parser.add_argument("--no-reference", action="store_true",
                        help=f"leave out {REFERENCE} (f* from the pipelines alone)")
    parser.add_argument("--summary-only", action="store_true",
                        help="rewrite summary.json from the records, run nothing")
    args = parser.parse_args(argv)
    try:
        plan = PlanConfig(tuple(args.sizes), tuple(args.seeds), tuple(args.pipelines),
                          budget_s=args.budget, max_iterations=args.max_iterations,
                          accuracy=args.accuracy, blas_threads=args.blas_threads,
                          reference=not args.no_reference)
        if args.summary_only:
            write_summary(plan, args.out)
        else:
            run_plan(plan, args.out)
    except InputError as err:
        print(f"time_to_accuracy: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
