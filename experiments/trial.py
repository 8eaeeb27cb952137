"""One trial, as a worker runs it: build the graph, solve, measure, and hand back the record.

`execute_trial` never raises for a bad input or a failing back-end: the record says why, with
the traceback of an unexpected exception. It writes nothing itself: it returns the trial record
and the text of its files (estimate, truth, labels, optimum), so the parent process writes them
all (atomically, the JSON last) whether the trial ran in-process, in a pool or on a cluster.

Accuracy comes from `linslam.metrics`: against the truth for generated graphs
(`accuracy_against_truth`: ATE, RPE, f, f_truth, scale error, ...) and, for graphs with
`optimum`, against the best-known optimum (`linslam.optimum.best_known_optimum`, cached on disk;
`accuracy_against_optimum`: f, f*, f/f*, ...). The headline `ate_rmse` is against the truth when
there is one (`reference = "truth"`), else against the optimum (`reference = "optimum"`); with
both, the optimum's trajectory metrics are the `opt_` columns. The optimum's caveats (an
unusable cache entry, an estimate below the cached f*, which makes it recompute the optimum with
LM from that estimate as one more start) are `linslam: warning:` lines on stderr.

Graphs are loaded and memory is read by `experiments.measure`. A timed trial (`timing = true`,
run alone in a fresh process by the runner) follows `experiments.measure.timing_protocol`: the
method first solves a small generated graph of another structure (`time.warmup`), then the
trial's graph once (the first call: the estimate the row scores, `setup_s`, `solve_s`, `total_s`
and `time.first_*`, and its memory rise `solve_rss_mb`), then `TIMING_REPEATS` more times
(`time.median_*`; every repeat is kept in the record's "timing"), with the load average before
and after. An untimed trial solves once and leaves those columns empty.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from experiments.measure import (
    TIMING_REPEATS,
    ProtocolResult,
    generated_graph,
    peak_rss_mb,
    read_graph_file,
    timing_protocol,
    warmup_graph,
)
from experiments.measure import resolve_file as resolve_file
from experiments.spec import GraphSpec, Trial
from linslam.errors import InputError, LinslamError
from linslam.graph import EdgeKind, PoseGraph

TRIAL_BLAS_THREADS = 1
"""BLAS/OpenMP threads a trial may use (threadpoolctl), wherever it runs."""

SHARED_OPTIMUM_KEYS = frozenset({"f", "f_star", "f_ratio", "optimum_start", "flat_optimum",
                                 "extent"})
"""Keys of `accuracy_against_optimum` kept as they are; with a truth, its other (trajectory)
metrics become `opt_<key>` columns beside the truth's."""


def warn_on_stderr(message: str) -> None:
    """One `linslam: warning:` line on stderr (from whichever process runs the trial)."""
    print("linslam: warning: " + " ".join(message.split()), file=sys.stderr, flush=True)


def build_graph(spec: GraphSpec, seed: int) -> PoseGraph:
    """The input graph of a trial."""
    if spec.file is not None:
        return read_graph_file(resolve_file(spec.file))
    assert spec.kind is not None
    return generated_graph(spec.kind, seed, **dict(spec.options))


def graph_stem(trial: Trial) -> str:
    """File stem of a graph's files under graphs/: label, seed and a hash of its content."""
    content = {"kind": trial.graph.kind, "file": trial.graph.file,
               "options": dict(trial.graph.options), "seed": trial.seed}
    digest = hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:8]
    return f"{re.sub(r'[^A-Za-z0-9._=,+-]', '_', trial.graph.label)}-{trial.seed}-{digest}"


def _scalar(v: Any) -> Any:
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v if isinstance(v, (bool, int, float, str)) or v is None else None


def _json_diagnostics(diagnostics: dict[str, Any]) -> dict[str, Any]:
    """The back-end's diagnostics that fit in JSON: scalars, short lists of scalars, and the
    rejected edges in full."""
    out: dict[str, Any] = {}
    for key, value in diagnostics.items():
        if isinstance(value, (list, tuple, np.ndarray)):
            items = np.asarray(value).ravel().tolist() if isinstance(value, np.ndarray) \
                else list(value)
            if key == "rejected_edges" or len(items) <= 1000:
                cleaned = [_scalar(v) for v in items]
                if all(c is not None or v is None for c, v in zip(cleaned, items, strict=True)):
                    out[key] = cleaned
        elif _scalar(value) is not None:
            out[key] = _scalar(value)
    return out


def _file_text(write: Any) -> str:
    """The text a linslam.io writer produces, via a temporary file."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "file"
        write(path)
        return path.read_text(encoding="utf-8")


def _rejections(graph: PoseGraph, diagnostics: dict[str, Any]) -> dict[str, Any]:
    """n_rejected, and precision/recall of the rejections against the graph's outlier labels."""
    rejected = diagnostics.get("rejected_edges")
    if rejected is None:
        return {}
    rejected = np.unique(np.asarray(rejected, dtype=np.int64))
    out: dict[str, Any] = {"n_rejected": int(len(rejected))}
    if graph.kind is not None:
        outlier = graph.kinds() == EdgeKind.OUTLIER
        hits = int(np.count_nonzero(outlier[rejected])) if len(rejected) else 0
        n_out = int(np.count_nonzero(outlier))
        out["precision"] = hits / len(rejected) if len(rejected) else None
        out["recall"] = hits / n_out if n_out else None
    return out


def _accuracy(graph: PoseGraph, poses: np.ndarray, trial: Trial,
              optimum_cache: str | None) -> tuple[dict[str, Any], dict[str, str]]:
    """The metric columns, and the optimum's file text when there is an optimum."""
    from linslam.metrics import accuracy_against_optimum, accuracy_against_truth

    row: dict[str, Any] = {}
    files: dict[str, str] = {}
    if graph.truth is not None:
        row.update({k: _scalar(v) for k, v in accuracy_against_truth(poses, graph).items()})
        row["reference"] = "truth"
    if trial.graph.optimum:
        from linslam.io import write_trajectory_csv
        from linslam.optimum import best_known_optimum

        cache: Any = optimum_cache if optimum_cache else None
        optimum = best_known_optimum(graph, cache_dir=cache, estimate=poses,
                                     estimate_name=f"estimate of {trial.method.label}",
                                     warn=warn_on_stderr)
        acc = accuracy_against_optimum(poses, graph, optimum)
        for k, v in acc.items():
            key = k if graph.truth is None or k in SHARED_OPTIMUM_KEYS else f"opt_{k}"
            row[key] = _scalar(v)
        row.setdefault("reference", "optimum")
        rel = f"graphs/{graph_stem(trial)}.optimum.csv"
        files[rel] = _file_text(lambda p: write_trajectory_csv(p, graph.ids, optimum.poses))
        row["optimum_file"] = rel
    if "f" not in row:
        from linslam.cost import graph_cost

        row["f"] = float(graph_cost(graph, poses))
        row.setdefault("reference", "none")
    return row, files


def warmup_structure(trial: Trial) -> str:
    """What the trial's graph is, for the choice of its warm-up: generator kind, file or label."""
    return trial.graph.kind or trial.graph.file or trial.graph.label


def timing_columns(result: ProtocolResult) -> dict[str, Any]:
    """The row's `time.*`, load and memory columns of a timed trial."""
    median = result.median
    return {
        "time.first_s": result.first.total_s, "time.first_setup_s": result.first.setup_s,
        "time.first_solve_s": result.first.solve_s,
        "time.median_s": median.total_s if median else None,
        "time.median_setup_s": median.setup_s if median else None,
        "time.median_solve_s": median.solve_s if median else None,
        "time.repeats": len(result.repeats), "time.warmup": result.warmup,
        "load_before": result.load_before, "load_after": result.load_after,
        "solve_rss_mb": result.solve_rss_mb, "solve_rss_floor": result.solve_rss_floor,
    }


def timing_record(result: ProtocolResult) -> dict[str, Any]:
    """Every call's times, for the trial record (the row keeps the first and the medians)."""
    def times(t: Any) -> dict[str, float]:
        return {"wall_s": t.wall_s, "setup_s": t.setup_s, "solve_s": t.solve_s}

    return {"warmup": result.warmup, "first": times(result.first),
            "repeats": [times(t) for t in result.repeats],
            "rss_before_mb": result.rss_before_mb, "rss_peak_mb": result.rss_peak_mb,
            "memory_reading": result.memory_reading}


def base_row(trial: Trial, section: str) -> dict[str, Any]:
    """The identifying columns of a trial's row."""
    row: dict[str, Any] = {
        "experiment": trial.experiment, "section": section, "variant": trial.variant,
        "part": trial.part, "trial_id": trial.trial_id, "graph": trial.graph.label,
        "graph_base": trial.graph.base, "kind": trial.graph.kind, "file": trial.graph.file,
        "seed": trial.seed, "method": trial.method.label,
        "method_base": trial.method.base or trial.method.label,
        "method_name": trial.method.name, "timing": trial.timing,
    }
    row.update({f"graph.{k}": v for k, v in trial.graph.options.items()})
    row.update({f"set.{k}": v for k, v in trial.method.settings.items()})
    return row


def execute_trial(trial: Trial, section: str = "", optimum_cache: str | None = None,
                  blas_limit: int | None = TRIAL_BLAS_THREADS) -> dict[str, Any]:
    """Run one trial; returns {"record": trial record, "files": {relative path: text}}.

    BLAS is limited to `blas_limit` threads while it runs (None: no limit).
    """
    from threadpoolctl import threadpool_limits

    from experiments.environment import blas_threads
    from experiments.results import SCHEMA
    from linslam.config import to_dict
    from linslam.methods import available_methods

    methods = available_methods()  # imports the back-ends before the baseline RSS
    start = time.perf_counter()
    row = base_row(trial, section)
    record: dict[str, Any] = {"schema": SCHEMA, "trial_id": trial.trial_id, "row": row,
                              "trial": trial.describe(), "traceback": None, "pid": os.getpid()}
    files: dict[str, str] = {}
    row.update(status="failed", error=None, estimate_file=None, base_rss_mb=peak_rss_mb())
    try:
        with threadpool_limits(limits=blas_limit):
            row["blas_threads"] = blas_threads()
            graph = build_graph(trial.graph, trial.seed)
            row.update(poses=graph.n_poses, edges=graph.n_edges,
                       n_gps=len(graph.gps) if graph.gps is not None else 0,
                       n_outliers=int(np.count_nonzero(graph.kinds() == EdgeKind.OUTLIER))
                       if graph.kind is not None else None)
            files.update(_graph_files(graph, trial, row))
            if trial.method.name not in methods:
                raise InputError(f"unknown method {trial.method.name!r}")
            method = methods[trial.method.name]
            config = method.config(trial.method.overrides)
            record["config"] = to_dict(config)
            if trial.timing:
                result = timing_protocol(lambda g: method.solve(g, config), graph,
                                         warmup_graph(warmup_structure(trial), graph),
                                         TIMING_REPEATS)
                est = result.estimate
                row.update(timing_columns(result))
                record["timing"] = timing_record(result)
            else:
                est = method.solve(graph, config)
            record.update(config=est.config, phases=est.phases, backend_cost=est.cost,
                          diagnostics=_json_diagnostics(est.diagnostics))
            row.update(setup_s=est.setup_s, solve_s=est.solve_s, total_s=est.total_s,
                       iterations=est.iterations, message=" ".join(est.message.split()))
            row.update(_rejections(graph, est.diagnostics))
            for key in ("rho", "n_gps_triangles"):
                if key in est.diagnostics:
                    row[key] = _scalar(est.diagnostics[key])
            accuracy, optimum_files = _accuracy(graph, est.poses, trial, optimum_cache)
            row.update(accuracy)
            files.update(optimum_files)
            from linslam.io import write_g2o

            rel = f"trials/{trial.trial_id}.g2o"
            files[rel] = _file_text(lambda p: write_g2o(p, graph, est.poses))
            row.update(estimate_file=rel, status=est.status)
    except LinslamError as err:  # bad input, a back-end's refusal or failure: the row says
        row["error"] = f"{type(err).__name__}: {' '.join(str(err).split())}"
    except Exception as err:  # unexpected: keep the traceback in the trial file
        row["error"] = f"{type(err).__name__}: {' '.join(str(err).split())}"
        record["traceback"] = traceback.format_exc()
    row["trial_s"] = time.perf_counter() - start
    row["peak_rss_mb"] = peak_rss_mb() if trial.timing else None
    if not trial.timing:
        row["base_rss_mb"] = None
    return {"record": record, "files": files}


def _graph_files(graph: PoseGraph, trial: Trial, row: dict[str, Any]) -> dict[str, str]:
    """Truth and labels of a generated graph (kept once per graph and seed under graphs/)."""
    from linslam.io import write_labels_csv, write_trajectory_csv

    files: dict[str, str] = {}
    stem = f"graphs/{graph_stem(trial)}"
    if graph.truth is not None:
        truth = graph.truth
        files[f"{stem}.truth.csv"] = _file_text(
            lambda p: write_trajectory_csv(p, graph.ids, truth))
        row["truth_file"] = f"{stem}.truth.csv"
    if graph.kind is not None:
        files[f"{stem}.labels.csv"] = _file_text(lambda p: write_labels_csv(p, graph.kinds()))
        row["labels_file"] = f"{stem}.labels.csv"
    return files
