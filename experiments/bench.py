"""Benchmark: every contender in one process on the same input, repeated, with accuracy.

`python -m experiments.bench [--repeats R] [--out FILE.json] [--compare BASELINE.json]
[--graphs intel manhattan ...] [--orderings] [--scipy] [--variants] [--no-rss]` runs, per
graph (the real files intel, manhattan, city10000 by default; `manhattan-N` / `intel-N`
generate a graph of N poses, seed 0, whose truth then gives `ate_truth`):

- the physical reference: the paper preset's equation build, and one CHOLMOD factorization
  (analysis + numeric, CHOLMOD's defaults) of its reduced unit-diagonal normal matrix alone
  (formed beforehand, not timed), each timed apart. Its first call is measured the way the
  contenders' are (below): `--fresh-rounds` fresh processes (`reference_once` under
  `experiments.measure.run_fresh`: the graph loaded, BLAS pinned to one thread, both parts
  run once on the same warm-up graph, then each timed once on the graph), in the same
  round-robin as the contenders' fresh processes (`GRAPH.reference.first_s`, the median of
  the per-round build + factor, `first_build_s`, `first_factor_s`). Its repeat runs in the
  same rounds as the contenders' repeats (`GRAPH.reference.total_s`, `build_s`, `factor_s`: a
  tight loop of its own would run it with warmer caches than theirs: measured, it gave intel
  a reference 30 % lower). Without CHOLMOD only the build is timed, and no total or ratio to
  the reference is given;
- the contenders linear-paper, linear-best, LAGO, FAST-Sync and GTSAM LM (GTSAM's factor-graph
  construction, `setup_s`, timed apart from its solve), optionally linear-best with each
  fill-reducing ordering (`--orderings`), with SciPy (`--scipy`), and without the heading
  solve (the previous preset), without the Gauss-Newton step, with it as a pose step followed
  by the final position solve or alone, with a second step, or with the step by
  preconditioned conjugate gradients (`--variants`, the time-budget neighbours).

The headline, per contender and graph, is the first call a user gets: `first_s` (wall time;
`first_setup_s`, `first_solve_s` its phases), the first call on the graph in a fresh process
per contender and graph (`experiments.measure.fresh_solve`, every cache empty) after the same
warm-up on a small generated graph of another structure (`experiments.measure.warmup_graph`:
intel-like for the manhattan-like graphs, manhattan-like for intel), BLAS pinned to one thread
there too; `--fresh-rounds` such processes per contender, run round-robin over the contenders
(and the physical reference), `first_s` their median. The headline ratios `GRAPH.ratio.A_over_B`
are medians of the per-round ratios of these first calls, and `--compare` gates on them (and
f/f*). Among them the target against the physical reference,
`GRAPH.ratio.linear_paper_over_reference`: linear-paper's first call over the reference's first
call (build + factorization) from the same round, both in fresh processes after the same
warm-up, so that both pay for fresh memory and cold caches alike; the repeat figure
`GRAPH.ratio_repeat.linear_paper_over_reference` (below) is shown beside it, not gated.
On a graph that is a file (the real data sets, not the generated `KIND-N`), each round also
runs linear-best as a user does, `linslam solve FILE --method linear-best --json` in a new
process of this interpreter (`cli_solve`, last in the round): `GRAPH.linear_best.cli_total_s`
is the median of its JSON's `total_s`, and `GRAPH.ratio.linear_best_cli_over_repeat` that
median over linear-best's repeat median in this process measured the same way (the median of
the repeats' setup + solve, the estimate's `total_s`), gated like the other `GRAPH.ratio.*`
though it is a ratio of two medians, not of paired rounds.

Beside it, in this process, the repeat median: every contender runs once (`cold_s`: its first
call in this process, after the other contenders' and with the graph loaded; CHOLMOD's symbolic
analysis and the graph's ordering are cached after it), then `repeats` times interleaved
round-robin with the others; `total_s`, `setup_s`, `solve_s` are medians, and the
`GRAPH.ratio_repeat.A_over_B` ratios the median of their per-round ratios (the two sides timed
back to back in the same round, so that a slow spell of the shared machine weighs on both),
`GRAPH.ratio_repeat.linear_paper_over_reference` linear-paper's against the reference's repeats.
BLAS is pinned to one thread (threadpoolctl; `meta.blas_threads`) while timing,
and the garbage collector is run before and held off during each timed call, as `timeit` does.
Accuracy sits beside every timing: f, f/f* against the best-known optimum
(`linslam.optimum.best_known_optimum`, LM from several starts; `meta.optimum` names the
start that reached it), ATE against that optimum and, on generated graphs, against the truth.
Peak RSS is read in the same fresh processes, over the first call: its high-water mark reset
just before it where Linux allows it (`solve_rss_mb`: the first call's rise above the RSS just
before it, at least the reading's resolution; `peak_rss_mb`; medians over the rounds;
`--no-rss` leaves both out). Graphs are loaded by
`experiments.measure.load_graph`, the environment in `meta` is
`experiments.environment.bench_metadata`'s. The contract (key names, units, directions,
`--compare`) is `experiments.bench_contract`'s; `--compare` exits 1 when a ratio regressed by
more than 20 %.
The machine is shared: absolute times are noisy, the ratios of contenders timed in the same
process are the figures to read.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from datasets.registry import data_dir
from experiments.bench_contract import (
    CLI_RATIO,
    TOLERANCE,
    Metric,
    compare,
    load_metrics,
    metric_key,
)
from experiments.environment import bench_metadata
from experiments.measure import (
    MEMORY_RESOLUTION_MB,
    WARMUP_POSES,
    SolveRequest,
    fresh_solve,
    graph_path,
    load_graph,
    release_free_memory,
    run_fresh,
    timed,
    warmup_graph,
)
from linslam.config import to_dict
from linslam.cost import graph_cost
from linslam.errors import InputError, SolverError
from linslam.graph import PoseGraph
from linslam.io.atomic import atomic_write
from linslam.linear.backend import anchor_index
from linslam.linear.config import paper_preset
from linslam.linear.equations import build_edge_equations
from linslam.linear.sparse_solve import cholmod_available, normal_matrix, unit_diagonal
from linslam.methods import get_method
from linslam.metrics import trajectory_error
from linslam.optimum import best_known_optimum

REAL_GRAPHS = ("intel", "manhattan", "city10000")
CONTENDERS = ("linear-paper", "linear-best", "lago", "fastsync", "gtsam-lm")
ORDERINGS = ("amd", "metis", "nesdis", "colamd")


@dataclasses.dataclass(frozen=True)
class Contender:
    """A method and its overrides under a benchmark label."""

    label: str
    """The label in the keys (`linear-best@metis`)."""
    method: str
    """The registered method."""
    overrides: dict[str, str]
    """`--set` style overrides."""


def reference_optimum(graph: PoseGraph) -> tuple[np.ndarray, float, str]:
    """(poses, f*, source) of the best-known optimum (`linslam.optimum`, disk-cached)."""
    opt = best_known_optimum(graph)
    return np.asarray(opt.poses), float(opt.f_star), f"best_known_optimum (start {opt.start})"


def physical_reference(graph: PoseGraph) -> dict[str, Callable[[], object]]:
    """The physical reference's two timed parts: "build", the paper preset's equation build,
    and "factor", one CHOLMOD factorization (analysis and numeric, CHOLMOD's defaults) of its
    reduced, unit-diagonal normal matrix, formed beforehand and not timed ("factor" is absent
    without CHOLMOD)."""
    config = paper_preset()

    def build() -> object:
        return build_edge_equations(graph, config.axis_length, config.equation_form,
                                    config.eps_thres, config.edge_variance)

    parts: dict[str, Callable[[], object]] = {"build": build}
    if cholmod_available():
        from sksparse import cholmod

        system = build_edge_equations(graph, config.axis_length, config.equation_form,
                                      config.eps_thres, config.edge_variance)
        a = anchor_index(graph, config)
        keep = np.ones(system.n_virtual, dtype=bool)
        keep[[2 * a, 2 * a + 1]] = False
        M, _ = unit_diagonal(normal_matrix(sp.csc_matrix(system.matrix)[:, keep], system.weight))
        parts["factor"] = lambda: cholmod.cholesky(M)
    return parts


def time_contenders(
    graph: PoseGraph, contenders: list[Contender], repeats: int,
    reference: dict[str, Callable[[], object]] | None = None,
) -> tuple[dict[str, dict[str, Any]], dict[str, float], list[float]]:
    """Warm-up, then `repeats` round-robin rounds over the contenders and the `reference`'s
    parts (timed the same way, in the same rounds, so that neither runs with caches the other
    has not): the contenders' runs (total, setup and solve seconds per round), the
    reference's medians (`<part>_s`, and `total_s` the median of the per-round sums) and its
    per-round sums (empty without a "factor" part)."""
    prepared = []
    for c in contenders:
        method = get_method(c.method)
        prepared.append((c, method, method.config(c.overrides)))
    runs: dict[str, dict[str, Any]] = {}
    for c, method, config in prepared:
        t = time.perf_counter()
        est = method.solve(graph, config)
        runs[c.label] = {"cold_s": time.perf_counter() - t, "total": [], "setup": [], "solve": [],
                         "estimate": est}
    parts = reference or {}
    for fn in parts.values():
        fn()  # warm-up
    part_times: dict[str, list[float]] = {name: [] for name in parts}
    for _ in range(repeats):
        for name, fn in parts.items():
            part_times[name].append(timed(fn)[0])
        for c, method, config in prepared:
            elapsed, est = timed(lambda: method.solve(graph, config))  # noqa: B023
            r = runs[c.label]
            r["total"].append(elapsed)
            r["setup"].append(est.setup_s)
            r["solve"].append(est.solve_s)
            r["estimate"] = est
    medians = {f"{name}_s": statistics.median(ts) for name, ts in part_times.items()}
    rounds: list[float] = []
    if part_times and "factor" in part_times:
        rounds = [sum(ts) for ts in zip(*part_times.values(), strict=True)]
        medians["total_s"] = statistics.median(rounds)
    return runs, medians, rounds


def paired_ratio(numerator: list[float], denominator: list[float]) -> float:
    """The median over rounds of numerator[r] / denominator[r] (times from the same rounds)."""
    return statistics.median(a / b for a, b in zip(numerator, denominator, strict=True))


REFERENCE = "reference"
"""The physical reference's label in `first_calls` and its key part (`GRAPH.reference.*`)."""


def reference_once(graph_name: str, data: str | None = None,
                   blas_threads: int = 1) -> dict[str, Any]:
    """The physical reference's first call in this process, the way `solve_once` times a
    contender's: the graph loaded (`load_graph`), BLAS pinned to `blas_threads`
    (threadpoolctl), the reference's parts built for `warmup_graph`'s graph and each run once
    (the warm-up), then built for the graph (untimed: the normal matrix is formed beforehand)
    and each called once, timed by `timed` after freed memory is handed back
    (`release_free_memory`, as before a contender's first call). {"status": "ok", "build_s",
    "factor_s", "total_s": build_s + factor_s, "warmup": its label, "poses", "edges"}; without
    CHOLMOD (no "factor" part) neither "factor_s" nor "total_s"."""
    from threadpoolctl import threadpool_limits

    graph = load_graph(graph_name, data)
    label, warm = warmup_graph(graph_name, graph)
    out: dict[str, Any] = {"status": "ok", "poses": graph.n_poses, "edges": graph.n_edges,
                           "warmup": label}
    with threadpool_limits(blas_threads):
        for fn in physical_reference(warm).values():
            fn()
        parts = physical_reference(graph)
        for part, fn in parts.items():
            release_free_memory()
            out[f"{part}_s"] = timed(fn)[0]
    if "factor" in parts:
        out["total_s"] = out["build_s"] + out["factor_s"]
    return out


def fresh_reference(graph_name: str, data: Path,
                    timeout: float | None = None) -> dict[str, Any]:
    """`reference_once` in a fresh process (its figures, or a failed or timeout result)."""
    return run_fresh(reference_once, graph_name, str(data), timeout=timeout)


CLI = (sys.executable, "-c", "import sys; from linslam.cli import main; sys.exit(main())")
"""The `linslam` console script (`linslam = "linslam.cli:main"` in pyproject.toml) run by this
interpreter, so from this virtualenv (`linslam.cli` is a package without a `__main__`:
`python -m linslam.cli` does not run)."""

CLI_LABEL = "linear-best (linslam solve)"
"""linear-best's command-line runs' label in `first_calls`."""

CLI_TIMEOUT_S = 600.0
"""Seconds a `linslam solve` run may take before `cli_solve` gives up on it."""


def first_line(text: str) -> str:
    """The first non-blank line of `text`, stripped ("(no output)" when there is none)."""
    return next((line.strip() for line in text.splitlines() if line.strip()), "(no output)")


def cli_solve(graph_name: str, path: Path, timeout: float = CLI_TIMEOUT_S) -> dict[str, Any]:
    """`linslam solve PATH --method linear-best --json` as a user runs it (`CLI`, a new process,
    the environment inherited): the JSON summary it prints, with a numeric `total_s`. A
    `SolverError` naming the graph and the first line of stderr when it exits non-zero, runs
    past `timeout` seconds or prints no such JSON object."""
    argv = [*CLI, "solve", str(path), "--method", "linear-best", "--json"]
    what = f"linear-best on {graph_name}, `linslam solve {path}`"
    try:
        proc = subprocess.run(argv, capture_output=True, text=True, check=False, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise SolverError(f"{what}: no answer after {timeout:g} s") from None
    if proc.returncode != 0:
        raise SolverError(f"{what}: exit {proc.returncode}: {first_line(proc.stderr)}")
    try:
        summary = json.loads(proc.stdout)
        summary["total_s"] = float(summary["total_s"])
    except (ValueError, TypeError, KeyError) as err:
        raise SolverError(f"{what}: unparsable output ({type(err).__name__}: {err}); stderr: "
                          f"{first_line(proc.stderr)}") from None
    return dict(summary)


def first_calls(graph_name: str, data: Path, contenders: list[Contender], rounds: int,
                reference: bool = False, cli: Path | None = None,
                ) -> dict[str, list[dict[str, Any]]]:
    """Per contender, `rounds` fresh processes' figures (`fresh_solve` with the warm-up), run
    round-robin over the contenders; with `reference`, the physical reference's too
    (`fresh_reference`, under `REFERENCE`), first in each round, so that a slow spell of the
    machine weighs on both sides of a round; with `cli` (the graph's file) and linear-best
    among the contenders, `linslam solve` on it (`cli_solve`'s summaries, under `CLI_LABEL`),
    last in each round. A `SolverError` naming the contender (or the reference, or the
    command line) when one failed."""
    out: dict[str, list[dict[str, Any]]] = {c.label: [] for c in contenders}
    if reference:
        out[REFERENCE] = []
    if not any(c.label == "linear-best" for c in contenders):
        cli = None
    if cli is not None:
        out[CLI_LABEL] = []
    for _ in range(rounds):
        if reference:
            figures = fresh_reference(graph_name, data)
            if figures["status"] != "ok":
                raise SolverError(f"the physical reference on {graph_name}, fresh process: "
                                  f"{figures['error']}")
            out[REFERENCE].append(figures)
        for c in contenders:
            figures = fresh_solve(SolveRequest(graph_name, c.method, c.overrides, str(data),
                                               warmup=True))
            if figures["status"] != "ok":
                raise SolverError(f"{c.label} on {graph_name}, fresh process: "
                                  f"{figures['error']}")
            out[c.label].append(figures)
        if cli is not None:
            out[CLI_LABEL].append(cli_solve(graph_name, cli))
    return out


def reference_first_call_metrics(graph: str, reference: list[dict[str, Any]],
                                 linear_paper: list[dict[str, Any]] | None,
                                 ) -> dict[str, Metric]:
    """The physical reference's first-call figures (medians over its fresh processes):
    `GRAPH.reference.first_build_s`, and with a "factor" part `first_factor_s` and `first_s`
    (the median of the per-round totals) and, given linear-paper's first calls from the same
    rounds, `GRAPH.ratio.linear_paper_over_reference`, the median of the per-round ratios of
    their totals (`paired_ratio`)."""
    k = metric_key(graph, REFERENCE)

    def median(field: str) -> float:
        return statistics.median(float(f[field]) for f in reference)

    out = {f"{k}.first_build_s": Metric(median("build_s"), "s", "lower")}
    if reference and all("factor_s" in f for f in reference):
        out[f"{k}.first_factor_s"] = Metric(median("factor_s"), "s", "lower")
        out[f"{k}.first_s"] = Metric(median("total_s"), "s", "lower")
        if linear_paper is not None:
            out[metric_key(graph, "ratio", "linear-paper_over_reference")] = Metric(
                paired_ratio([float(f["total_s"]) for f in linear_paper],
                             [float(f["total_s"]) for f in reference]), "ratio", "lower")
    return out


def cli_metrics(graph: str, cli: list[dict[str, Any]], repeat_s: float) -> dict[str, Metric]:
    """linear-best from the command line (`cli_solve`'s summaries, one per round):
    `GRAPH.linear_best.cli_total_s`, the median over the rounds of the JSON's `total_s` (the
    back-end's setup + solve, as `Estimate.total_s`), and
    `GRAPH.ratio.linear_best_cli_over_repeat`, that median over `repeat_s`, linear-best's
    repeat median in this process measured the same way (the median over the repeats of the
    estimate's setup + solve; `GRAPH.linear_best.total_s` is the wall time of the call).
    Not a paired ratio: the repeats run in this one process, not in the rounds of the command
    line's processes, so it is the ratio of the two medians, not the median of per-round
    ratios."""
    median = statistics.median(float(s["total_s"]) for s in cli)
    k = metric_key(graph, "linear-best")
    return {f"{k}.cli_total_s": Metric(median, "s", "lower"),
            metric_key(graph, "ratio", CLI_RATIO): Metric(median / repeat_s, "ratio", "lower")}


def first_call_metrics(key: str, fresh: list[dict[str, Any]], rss: bool) -> dict[str, Metric]:
    """A contender's first-call figures (medians over its fresh processes) under `key`."""
    def median(field: str) -> float:
        return statistics.median(float(f[field]) for f in fresh)

    out = {f"{key}.first_s": Metric(median("total_s"), "s", "lower"),
           f"{key}.first_setup_s": Metric(median("setup_s"), "s", "lower"),
           f"{key}.first_solve_s": Metric(median("solve_s"), "s", "lower")}
    if rss:
        rise = statistics.median(max(float(f["peak_mb"]) - float(f["before_mb"]),
                                     MEMORY_RESOLUTION_MB) for f in fresh)
        out[f"{key}.peak_rss_mb"] = Metric(median("peak_mb"), "MB", "lower")
        out[f"{key}.solve_rss_mb"] = Metric(rise, "MB", "lower")
    return out


RATIO_PAIRS = (
    *((slow, fast, "higher") for fast in ("linear-best", "linear-paper")
      for slow in ("gtsam-lm", "lago", "fastsync")),
    ("linear-best", "linear-paper", "lower"),
)
"""(numerator, denominator, better) of the ratios, where both contenders ran."""


def ratio_metrics(graph: str, namespace: str, rounds: dict[str, list[float]]) -> dict[str, Metric]:
    """`GRAPH.NAMESPACE.A_over_B` for `RATIO_PAIRS` present in `rounds` (paired medians)."""
    out = {}
    for a, b, better in RATIO_PAIRS:
        if a in rounds and b in rounds:
            out[metric_key(graph, namespace, f"{a}_over_{b}")] = Metric(
                paired_ratio(rounds[a], rounds[b]), "ratio", better)  # type: ignore[arg-type]
    return out


def bench_graph(
    name: str, data: Path, contenders: list[Contender], repeats: int, rss: bool,
    fresh_rounds: int = 1,
) -> tuple[dict[str, Metric], str]:
    graph = load_graph(name, data)
    g = metric_key(name)
    out: dict[str, Metric] = {
        f"{g}.poses": Metric(graph.n_poses, "count", "none"),
        f"{g}.edges": Metric(graph.n_edges, "count", "none"),
    }
    opt_poses, f_star, source = reference_optimum(graph)
    out[f"{g}.f_star"] = Metric(f_star, "count", "none")
    fresh = first_calls(name, data, contenders, fresh_rounds, reference=True,
                        cli=graph_path(name, data))
    runs, ref, ref_rounds = time_contenders(graph, contenders, repeats,
                                            physical_reference(graph))
    out.update(reference_first_call_metrics(name, fresh[REFERENCE], fresh.get("linear-paper")))
    for k, v in ref.items():
        out[f"{g}.{REFERENCE}.{k}"] = Metric(v, "s", "lower")
    for c in contenders:
        r = runs[c.label]
        k = metric_key(name, c.label)
        est = r["estimate"]
        f = graph_cost(graph, est.poses)
        out.update(first_call_metrics(k, fresh[c.label], rss))
        out[f"{k}.total_s"] = Metric(statistics.median(r["total"]), "s", "lower")
        out[f"{k}.setup_s"] = Metric(statistics.median(r["setup"]), "s", "lower")
        out[f"{k}.solve_s"] = Metric(statistics.median(r["solve"]), "s", "lower")
        out[f"{k}.cold_s"] = Metric(r["cold_s"], "s", "lower")
        out[f"{k}.f"] = Metric(f, "count", "lower")
        out[f"{k}.f_ratio"] = Metric(f / f_star, "ratio", "lower")
        out[f"{k}.ate_opt_m"] = Metric(trajectory_error(est.poses, opt_poses).ate_rmse, "m",
                                       "lower")
        if graph.truth is not None:
            out[f"{k}.ate_truth_m"] = Metric(trajectory_error(est.poses, graph.truth).ate_rmse,
                                             "m", "lower")
    if CLI_LABEL in fresh:
        # like with like: the back-end's own setup + solve of each repeat, as the JSON's total_s
        r = runs["linear-best"]
        repeat_s = statistics.median(a + b for a, b in zip(r["setup"], r["solve"], strict=True))
        out.update(cli_metrics(name, fresh[CLI_LABEL], repeat_s))
    out.update(ratio_metrics(name, "ratio",
                             {c.label: [float(f["total_s"]) for f in fresh[c.label]]
                              for c in contenders}))
    repeat_rounds = {c.label: runs[c.label]["total"] for c in contenders}
    out.update(ratio_metrics(name, "ratio_repeat", repeat_rounds))
    if "linear-paper" in repeat_rounds and ref_rounds:
        out[metric_key(name, "ratio_repeat", "linear-paper_over_reference")] = Metric(
            paired_ratio(repeat_rounds["linear-paper"], ref_rounds), "ratio", "lower")
    return out, source


#: linear-best's neighbours under the time budget (`--variants`)
VARIANTS = (
    ("linear-best@nohs", {"heading_solve": "false"}),
    ("linear-best@linear", {"position_refinement": "linear"}),
    ("linear-best@pose", {"gauss_newton_update": "pose"}),
    ("linear-best@gn1", {"gauss_newton_update": "pose", "final_position_solve": "false"}),
    ("linear-best@gn2", {"gauss_newton_steps": "2"}),
    ("linear-best@pcg", {"gauss_newton_solver": "pcg"}),
)


def contenders_for(orderings: bool, scipy: bool, variants: bool = False) -> list[Contender]:
    out = [Contender(name, name, {}) for name in CONTENDERS]
    if variants:
        out += [Contender(label, "linear-best", dict(o)) for label, o in VARIANTS]
    if orderings and cholmod_available():
        out += [Contender(f"linear-best@{o}", "linear-best", {"ordering": o}) for o in ORDERINGS]
    if scipy:
        out.append(Contender("linear-best@scipy", "linear-best", {"solver": "scipy"}))
    return out


def run(args: argparse.Namespace) -> dict[str, Any]:
    from threadpoolctl import threadpool_limits

    data = Path(args.data)
    contenders = contenders_for(args.orderings, args.scipy, args.variants)
    metrics: dict[str, Metric] = {}
    sources = {}
    with threadpool_limits(1):
        meta = bench_metadata({
            "repeats": args.repeats, "warmup": 1, "statistic": "median", "blas_pinned": 1,
            "blas_threads": 1, "headline": "first_s", "fresh_rounds": args.fresh_rounds,
            "first_call": "the first call on the graph in a fresh process per contender (and "
                          "the physical reference) and graph, after a warm-up solve of a "
                          f"generated {WARMUP_POSES}-pose "
                          "graph of another structure (intel-like for manhattan-like graphs, "
                          "manhattan-like for intel-like)",
            "contenders": [dataclasses.asdict(c) for c in contenders],
            "linear_best_cli": "linslam solve FILE --method linear-best --json (its total_s), "
                               "once per round on the graphs that are files",
            "linear_best_config": to_dict(get_method("linear-best").config()),
            "cholmod_mode": "simplicial", "graphs": list(args.graphs),
        })
        for name in args.graphs:
            figures, sources[name] = bench_graph(name, data, contenders, args.repeats,
                                                 not args.no_rss, args.fresh_rounds)
            metrics.update(figures)
            print(f"{name}: done", file=sys.stderr, flush=True)
    meta["optimum"] = sources
    meta["load_average_after"] = list(os.getloadavg())
    return {"meta": meta, "metrics": {k: m.as_json() for k, m in metrics.items()}}


def read_metrics(path: str) -> dict[str, Metric]:
    """`load_metrics(path)`, a file that is no benchmark result being bad input."""
    try:
        return load_metrics(path)
    except ValueError as err:
        raise InputError(str(err)) from None


def _main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--data", default=str(data_dir()), help="data directory (LINSLAM_DATA)")
    parser.add_argument("--graphs", nargs="+", default=list(REAL_GRAPHS))
    parser.add_argument("--orderings", action="store_true",
                        help="also linear-best with each CHOLMOD ordering")
    parser.add_argument("--scipy", action="store_true", help="also linear-best with SciPy")
    parser.add_argument("--variants", action="store_true",
                        help="also linear-best's time-budget neighbours (module docstring)")
    parser.add_argument("--fresh-rounds", type=int, default=3,
                        help="fresh processes per contender and graph for the first call")
    parser.add_argument("--no-rss", action="store_true", help="leave out the memory figures")
    parser.add_argument("--out", help="write the result JSON here")
    parser.add_argument("--compare", metavar="BASELINE", help="exit 1 when a ratio regressed")
    parser.add_argument("--current", metavar="RESULT",
                        help="with --compare: compare this result file instead of running")
    parser.add_argument("--tolerance", type=float, default=TOLERANCE)
    args = parser.parse_args(argv)
    if args.repeats < 5:
        print("bench: --repeats below 5 gives unstable medians", file=sys.stderr)
    if args.current:
        current = read_metrics(args.current)
    else:
        result = run(args)
        for k, m in result["metrics"].items():
            print(f"{k:56s} {m['value']:12.6g} {m['unit']:5s} {m['better']}")
        if args.out:
            with atomic_write(args.out) as fh:
                json.dump(result, fh, indent=1, sort_keys=True)
        current = {k: Metric(m["value"], m["unit"], m["better"])
                   for k, m in result["metrics"].items()}
    if args.compare:
        regressions = compare(current, read_metrics(args.compare), args.tolerance)
        for r in regressions:
            print(f"REGRESSION {r}", file=sys.stderr)
        if regressions:
            return 1
        print(f"no ratio regressed by more than {100 * args.tolerance:g} %", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """The command line: `_main`, with bad input (an unknown graph, a missing data set, a
    baseline or result file that cannot be read) one line and exit 2, and a contender's
    numerical failure one line and exit 1; the result file is written only once every graph
    has run."""
    try:
        return _main(argv)
    except InputError as err:
        print(f"bench: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # a baseline or result file that cannot be read
        print(f"bench: {err.filename}: {err.strerror}", file=sys.stderr)
        return 2
    except SolverError as err:
        print(f"bench: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
