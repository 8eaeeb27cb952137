"""The experiment runner: trials -> one JSON file each -> a tidy `results.csv`.

Every trial is written atomically, with its resolved back-end config, to
`RESULTS_DIR/trials/<trial_id>.json` as soon as it ends;
a failed trial is a row with its error, not a crash. Running the same spec into the same folder
again skips the trials already there, so a stopped sweep resumes where it was. `results.csv`
(one row per trial) and `spec.json` (the resolved experiment) are rewritten atomically at the end.

Accuracy: against ground truth for generated graphs; for real files against the GTSAM LM
optimum, computed once per file and cached in `RESULTS_DIR/references/`. `cost_ratio` is the
cost under the graph's information divided by `cost_ref`: the LM optimum's cost for real files,
the cost of the ground truth for generated graphs (below 1 is normal there: the optimum fits
the noise).
"""

from __future__ import annotations

import json
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from experiments.spec import ExperimentSpec, GraphSpec, Trial, load_spec
from linslam.cost import graph_cost
from linslam.errors import InputError
from linslam.graph import PoseGraph
from linslam.io.atomic import atomic_write
from linslam.metrics import trajectory_error

COLUMNS = (
    "experiment", "trial_id", "graph", "seed", "method", "method_name", "overrides",
    "poses", "edges", "ate_rmse", "ate_max", "rot_rmse", "ate_rmse_sim2", "scale_error",
    "cost", "cost_ref", "cost_ratio", "setup_s", "solve_s", "total_s", "iterations",
    "status", "error",
)


def resolve_file(name: str) -> Path:
    """A real graph file: absolute, or relative to the data directory."""
    p = Path(name)
    if p.is_absolute() or p.exists():
        return p
    from datasets.registry import data_dir

    return Path(data_dir()) / name


def build_graph(spec: GraphSpec, seed: int) -> PoseGraph:
    """The input graph of a trial."""
    if spec.file is not None:
        from linslam.io import read_graph

        path = resolve_file(spec.file)
        if not path.exists():
            raise InputError("data set file not found (run `linslam datasets fetch`)",
                             source=str(path))
        return read_graph(path)
    from datasets.generate import config_from_cli, generate

    assert spec.kind is not None
    return generate(config_from_cli(kind=spec.kind, seed=seed, **spec.options))


def reference_poses(graph: PoseGraph, cache: Path) -> np.ndarray:
    """The GTSAM LM optimum of a real graph (cached as a trajectory CSV)."""
    from datasets.resimulate import reference_optimum
    from linslam.io import read_trajectory_csv, write_trajectory_csv

    if cache.exists():
        _, poses = read_trajectory_csv(cache)
        if len(poses) == graph.n_poses:
            return poses
    poses = reference_optimum(graph)
    write_trajectory_csv(cache, graph.ids, poses)
    return poses


def run_trial(trial: Trial, experiment: str, out_dir: str) -> dict[str, Any]:
    """Run one trial; never raises for bad input or a failing back-end: the row says why."""
    from linslam.methods import get_method

    row: dict[str, Any] = {c: None for c in COLUMNS}
    row.update(experiment=experiment, trial_id=trial.trial_id, graph=trial.graph.label,
               seed=trial.seed, method=trial.method.label, method_name=trial.method.name,
               overrides=json.dumps(trial.method.overrides, sort_keys=True))
    try:
        graph = build_graph(trial.graph, trial.seed)
        row.update(poses=graph.n_poses, edges=graph.n_edges)
        if graph.truth is not None:
            ref, cost_ref = graph.truth, None
        else:
            ref_path = Path(out_dir) / "references" / f"{trial.graph.label}.csv"
            ref = reference_poses(graph, ref_path)
            cost_ref = graph_cost(graph, ref)
        method = get_method(trial.method.name)
        est = method.solve(graph, method.config(trial.method.overrides))
        err = trajectory_error(est.poses, ref)
        sim = trajectory_error(est.poses, ref, with_scale=True)
        cost = graph_cost(graph, est.poses)
        if cost_ref is None and graph.truth is not None:
            cost_ref = graph_cost(graph, graph.truth)
        row.update(
            ate_rmse=err.ate_rmse, ate_max=err.ate_max, rot_rmse=err.rot_rmse,
            ate_rmse_sim2=sim.ate_rmse, scale_error=abs(sim.scale - 1.0), cost=cost,
            cost_ref=cost_ref, cost_ratio=cost / cost_ref if cost_ref else None,
            setup_s=est.setup_s, solve_s=est.solve_s, total_s=est.total_s,
            iterations=est.iterations, status=est.status,
        )
        row["config"] = est.config  # the resolved config, kept in the trial's JSON file
    except Exception as err:  # a failed trial is a row with its error
        row.update(status="failed", error=f"{type(err).__name__}: {' '.join(str(err).split())}")
    return row


def _write_row(out: Path, row: dict[str, Any]) -> None:
    with atomic_write(out / "trials" / f"{row['trial_id']}.json") as fh:
        json.dump(row, fh, indent=1, default=float)


def collect(out_dir: str | Path) -> list[dict[str, Any]]:
    """Every trial row written so far."""
    rows = []
    for p in sorted((Path(out_dir) / "trials").glob("*.json")):
        rows.append(json.loads(p.read_text(encoding="utf-8")))
    return rows


def write_results_csv(out_dir: str | Path, rows: list[dict[str, Any]]) -> Path:
    """`results.csv`, atomically."""
    import pandas as pd

    path = Path(out_dir) / "results.csv"
    frame = pd.DataFrame(rows, columns=list(COLUMNS))
    with atomic_write(path) as fh:
        frame.to_csv(fh, index=False)
    return path


def run_experiment(
    config: str | Path | ExperimentSpec, out_dir: str | Path, jobs: int = 1,
    scheduler: str | None = None, progress: bool = True,
) -> Path:
    """Run (or resume) an experiment into `out_dir`; returns the path of results.csv."""
    spec = config if isinstance(config, ExperimentSpec) else load_spec(config)
    out = Path(out_dir)
    (out / "trials").mkdir(parents=True, exist_ok=True)
    with atomic_write(out / "spec.json") as fh:
        json.dump({"name": spec.name, "source": spec.source, "seeds": spec.seeds,
                   "trials": [t.describe() | {"trial_id": t.trial_id} for t in spec.trials()]},
                  fh, indent=1)
    done = {p.stem for p in (out / "trials").glob("*.json")}
    todo = [t for t in spec.trials() if t.trial_id not in done]
    if progress:
        print(f"{spec.name}: {len(todo)} of {len(spec.trials())} trials to run", flush=True)
    start = time.perf_counter()
    if scheduler is not None:
        try:
            from dask.distributed import Client
        except ImportError:
            raise InputError(
                "--scheduler needs dask.distributed (pip install distributed)"
            ) from None
        client = Client(scheduler)
        futures = [client.submit(run_trial, t, spec.name, str(out), pure=False) for t in todo]
        for fut in futures:
            _write_row(out, fut.result())
    elif jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            pending = [pool.submit(run_trial, t, spec.name, str(out)) for t in todo]
            for fut in as_completed(pending):
                _write_row(out, fut.result())
    else:
        for k, trial in enumerate(todo):
            row = run_trial(trial, spec.name, str(out))
            _write_row(out, row)
            if progress:
                print(f"[{k + 1}/{len(todo)}] {trial.graph.label} seed {trial.seed} "
                      f"{trial.method.label}: {row['status']} ate={row['ate_rmse']} "
                      f"({time.perf_counter() - start:.1f} s)", flush=True)
    by_id = {r["trial_id"]: r for r in collect(out)}
    ordered = [by_id[t.trial_id] for t in spec.trials() if t.trial_id in by_id]  # spec order
    return write_results_csv(out, ordered)
