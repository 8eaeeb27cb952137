"""The results folder: trial files, their validation, and the tidy tables built from them.

```
RESULTS_DIR/
  spec.json              the resolved experiment (parts, graphs, methods with their resolved
                         back-end configs, every trial id in order), rewritten by each run (a
                         folder belongs to one config: see `experiments.runner`)
  config.toml            the config file as given
  env.json               environment and git commit of the last run (experiments.environment)
  trials/<id>.json       one trial: its row, resolved config, phases, message, traceback
  trials/<id>.g2o        its estimate: the poses as vertices, then the graph's edges
  graphs/<graph>-<seed>-<hash>.truth.csv    truth of a generated graph (once per graph and seed)
  graphs/<graph>-<seed>-<hash>.labels.csv   its edge labels, when it has any
  graphs/<graph>-<seed>-<hash>.optimum.csv  the best-known optimum, for graphs with optimum
  results.csv, results.parquet              one row per trial of spec.json, in its order
```

Columns of the tidy table (one row per trial; typed: Int64, float64, boolean, string):
- what: experiment, section, variant (full | quick), part, trial_id, graph (full label),
  graph_base (before the sweep), kind, file, seed, method (full label), method_base,
  method_name, then `graph.<key>` per generator option and `set.<key>` per method setting;
- the graph: poses, edges, n_gps (fixes), n_outliers (labelled outlier edges);
- accuracy (`linslam.metrics`): reference (what ate_rmse is measured against: truth | optimum |
  none), ate_rmse, ate_max, rot_rmse, rpe_1, rpe_1_rot, rpe_10, rpe_10_rot, ate_rmse_sim2,
  scale_error, f, f_truth, f_ratio_truth; with an optimum f_star, f_ratio = f/f*,
  optimum_start, flat_optimum, extent, and (beside a truth) opt_ate_rmse ... opt_rpe_10_rot
  against the optimum;
- time and memory: setup_s, solve_s, total_s = setup_s + solve_s, the back-end's own figures
  of the call whose estimate the row scores: in a timed trial the first call on the graph
  (after the warm-up), so total_s = time.first_s, the figure `linslam solve --json` reports as
  total_s; in an untimed trial its only call, made beside other trials (not evidence);
  trial_s (the whole trial: graph, warm-up, solves, metrics); blas_threads, timing, iterations;
  timed trials only (`experiments.measure.timing_protocol`), empty otherwise:
  time.first_s, time.first_setup_s, time.first_solve_s (the first call on the trial's graph in
  a fresh process that first solved time.warmup, a small generated graph of another
  structure: the headline, what the verdicts use), time.median_s, time.median_setup_s,
  time.median_solve_s (medians, each taken apart, of the time.repeats calls after it),
  load_before and load_after (1-minute load average before the warm-up, after the last call),
  solve_rss_mb (peak RSS of the first call above the RSS just before it; never 0: a rise below
  the reading's resolution is the resolution, and solve_rss_floor is then true), peak_rss_mb
  (the process's peak RSS at the end of the trial) and base_rss_mb (its RSS after importing
  the back-ends, before the graph is built);
- outcome: status, error (one line), message; from the back-end's diagnostics n_rejected,
  precision and recall of the rejected edges against the outlier labels, rho, n_gps_triangles;
- files (relative to the folder): estimate_file, truth_file, labels_file, optimum_file; commit
  (git commit of the code, "+dirty" with uncommitted changes to tracked files).

A trial counts as done only when its JSON file parses, has the keys of a trial record with the
trial's own id, and (unless it failed) its estimate and graph files are there; anything else is
run again. Every path read or written is inside the folder (`inside_folder`): a trial file or
a file a record names that leads out of it (an absolute path, `..`, a link) is not read.
`collect_results` rebuilds the table from the trial files, so a reader never depends on
`results.csv` being current (`stale_results` says whether it is).
"""

from __future__ import annotations

import json
import math
import os
import stat
from collections.abc import Iterable
from pathlib import Path, PurePosixPath
from typing import Any

import pandas as pd

from linslam.errors import InputError
from linslam.io.atomic import atomic_write

SECTIONS = ("reproduce", "ablate-thresholds", "ablate-gps-triangles", "knobs", "noise",
            "outliers", "scaling", "initialization", "real", "ladder")
"""Report section kinds a config may name (the `section` of spec.json and of every row); each
has its builder and title in `reports.sections.CATALOGUE`, which names exactly these."""

SCHEMA = 2
"""Version of the trial record; records of another version are run again."""

REQUIRED_KEYS = frozenset({"schema", "trial_id", "row"})
ROW_KEYS = frozenset({"trial_id", "status", "experiment", "part", "graph", "method", "seed",
                      "estimate_file"})

ID_COLUMNS = ("experiment", "section", "variant", "part", "trial_id", "graph", "graph_base",
              "kind", "file", "seed", "method", "method_base", "method_name")
"""What the trial is (the graph.<key> and set.<key> columns follow these)."""

VALUE_COLUMNS = (
    "poses", "edges", "n_gps", "n_outliers", "reference",
    "ate_rmse", "ate_max", "rot_rmse", "rpe_1", "rpe_1_rot", "rpe_10", "rpe_10_rot",
    "ate_rmse_sim2", "scale_error", "f", "f_truth", "f_ratio_truth", "f_star", "f_ratio",
    "opt_ate_rmse", "opt_ate_max", "opt_rot_rmse", "opt_rpe_1", "opt_rpe_1_rot", "opt_rpe_10",
    "opt_rpe_10_rot", "flat_optimum", "optimum_start", "extent",
    "setup_s", "solve_s", "total_s", "trial_s", "time.first_s", "time.first_setup_s",
    "time.first_solve_s", "time.median_s", "time.median_setup_s", "time.median_solve_s",
    "time.repeats", "time.warmup", "load_before", "load_after", "solve_rss_mb",
    "solve_rss_floor", "peak_rss_mb", "base_rss_mb", "blas_threads", "timing", "iterations",
    "status", "error", "message",
    "n_rejected", "precision", "recall", "rho", "n_gps_triangles",
    "estimate_file", "truth_file", "labels_file", "optimum_file", "commit",
)
"""Metrics, timings, status and file paths (relative to the results folder)."""


_INT_COLUMNS = frozenset({"seed", "poses", "edges", "n_gps", "n_outliers", "blas_threads",
                          "iterations", "n_rejected", "n_gps_triangles", "time.repeats"})
_BOOL_COLUMNS = frozenset({"flat_optimum", "timing", "solve_rss_floor"})
_STR_COLUMNS = frozenset(ID_COLUMNS) - {"seed"} | {"reference", "optimum_start", "status", "error",
                                                  "message", "estimate_file", "truth_file",
                                                  "labels_file", "optimum_file", "commit",
                                                  "time.warmup"}
_FLOAT_COLUMNS = frozenset(VALUE_COLUMNS) - _INT_COLUMNS - _BOOL_COLUMNS - _STR_COLUMNS
_DTYPES = {**dict.fromkeys(_INT_COLUMNS, "Int64"), **dict.fromkeys(_BOOL_COLUMNS, "boolean"),
           **dict.fromkeys(_STR_COLUMNS, "string"), **dict.fromkeys(_FLOAT_COLUMNS, "float64")}
"""The type of every fixed column (graph.<key>, set.<key> and extra columns: by their values)."""


FILE_KEYS = ("estimate_file", "truth_file", "labels_file", "optimum_file")
"""The row's keys that name a file of the folder (relative paths)."""


def inside_folder(out: Path, rel: object, follow: bool = False) -> Path:
    """`out / rel` for a path relative to the results folder that stays inside it: not
    absolute, no `..`, no link among its folders that leads out (with `follow`, for a read, the
    file itself neither); else an `InputError` naming `rel`. A write replaces a link in the
    file's own place (`linslam.io.atomic`), so only its folders matter there."""
    if not isinstance(rel, str) or not rel.strip() or "\0" in rel:
        raise InputError("not a file name of the results folder", source=repr(rel))
    relative = PurePosixPath(rel)
    if relative.is_absolute() or ".." in relative.parts:
        raise InputError("leads out of the results folder", source=rel)
    if relative.name in ("", ".") or rel.endswith("/"):
        raise InputError("not a file name of the results folder", source=rel)
    path = out / rel
    root = os.path.realpath(out)
    real = os.path.realpath(path if follow else path.parent)
    if os.path.commonpath([root, real]) != root:
        raise InputError(f"leads out of the results folder (to {real})", source=rel)
    return path


def trial_json(out: Path, trial_id: str) -> Path:
    return out / "trials" / f"{trial_id}.json"


def read_trial(out: Path, trial_id: str) -> dict[str, Any] | None:
    """The trial's record when it is complete and valid, else None (it must run again)."""
    try:
        path = inside_folder(out, f"trials/{trial_id}.json", follow=True)
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, InputError):
        return None
    if not isinstance(record, dict) or not REQUIRED_KEYS <= set(record):
        return None
    row = record["row"]
    if record["schema"] != SCHEMA or record["trial_id"] != trial_id or not isinstance(row, dict):
        return None
    if not ROW_KEYS <= set(row) or row["trial_id"] != trial_id:
        return None
    if row["status"] != "failed":
        for key in FILE_KEYS:
            rel = row.get(key)
            if key == "estimate_file" and not rel:
                return None
            if rel and not _nonempty_inside(out, rel):
                return None
    return record


def _nonempty_inside(out: Path, rel: object) -> bool:
    try:
        return inside_folder(out, rel, follow=True).stat().st_size > 0
    except (OSError, InputError):
        return False


def regular_nonempty(path: Path) -> bool:
    """A non-empty regular file in that very place (a link is not one)."""
    try:
        info = os.lstat(path)
    except OSError:
        return False
    return stat.S_ISREG(info.st_mode) and info.st_size > 0


def _trial_ids(out: Path) -> list[str]:
    """The trial ids of the folder's last run (spec.json), else every trial file's stem."""
    spec = out / "spec.json"
    if spec.exists():
        try:
            data = json.loads(inside_folder(out, "spec.json", follow=True).read_text(
                encoding="utf-8"))
            return [str(t["trial_id"]) for t in data["trials"]]
        except (ValueError, KeyError, TypeError, InputError):
            raise InputError("unreadable spec.json (run `linslam run` again)",
                             source=str(spec)) from None
    return sorted(p.stem for p in (out / "trials").glob("*.json"))


def _column_order(records: Iterable[dict[str, Any]]) -> list[str]:
    options: dict[str, None] = {}
    settings: dict[str, None] = {}
    extra: dict[str, None] = {}
    known = set(ID_COLUMNS) | set(VALUE_COLUMNS)
    for r in records:
        for k in r:
            if k.startswith("graph."):
                options[k] = None
            elif k.startswith("set."):
                settings[k] = None
            elif k not in known:
                extra[k] = None
    return [*ID_COLUMNS, *options, *settings, *VALUE_COLUMNS, *extra]


def _typed(values: list[Any], dtype: str | None = None) -> pd.Series:
    """A column of the given type, or typed by its values: boolean, Int64, float64 or string
    (nulls kept)."""
    if dtype == "float64":
        return pd.Series([math.nan if v is None else float(v) for v in values], dtype=dtype)
    if dtype is not None:
        return pd.Series(values, dtype=dtype)
    present = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    if not present:
        return pd.Series(values, dtype="object")
    if all(isinstance(v, bool) for v in present):
        return pd.Series(values, dtype="boolean")
    if all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pd.Series(values, dtype="Int64")
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return pd.Series([math.nan if v is None else float(v) for v in values], dtype="float64")
    if all(isinstance(v, str) for v in present):
        return pd.Series(values, dtype="string")
    return pd.Series([None if v is None else json.dumps(v) for v in values], dtype="string")


def frame_of(rows: list[dict[str, Any]]) -> pd.DataFrame:
    """The tidy table of trial rows (each record's "row"): one row each, typed columns."""
    columns = _column_order(rows)
    data = {c: _typed([r.get(c) for r in rows], _DTYPES.get(c)) for c in columns}
    return pd.DataFrame(data, columns=columns)


def collect_results(out_dir: str | Path) -> pd.DataFrame:
    """One row per trial of the folder's last run, rebuilt from the trial files.

    Trials whose file is missing or damaged have no row; their ids are in
    `frame.attrs["missing"]` (run `linslam run` again to complete them).
    """
    out = Path(out_dir)
    if not (out / "trials").is_dir():
        raise InputError("no trials here (run `linslam run` first)", source=str(out))
    records, missing = [], []
    for trial_id in _trial_ids(out):
        record = read_trial(out, trial_id)
        if record is None:
            missing.append(trial_id)
        else:
            records.append(record["row"])
    frame = frame_of(records)
    frame.attrs["missing"] = missing
    return frame


def write_results(out_dir: str | Path, frame: pd.DataFrame | None = None) -> tuple[Path, Path]:
    """`results.csv` and `results.parquet` (atomically), from the trial files by default."""
    out = Path(out_dir)
    frame = collect_results(out) if frame is None else frame
    csv, parquet = out / "results.csv", out / "results.parquet"
    with atomic_write(parquet, "wb") as fh:
        frame.to_parquet(fh, index=False, engine="pyarrow")
    with atomic_write(csv) as fh:
        frame.to_csv(fh, index=False)
    return csv, parquet


def stale_results(out_dir: str | Path) -> bool:
    """True when results.csv is missing or older than a trial file or the spec."""
    out = Path(out_dir)
    csv = out / "results.csv"
    if not csv.exists():
        return True
    written = csv.stat().st_mtime_ns
    sources = [out / "spec.json", *(out / "trials").glob("*.json")]
    return any(p.exists() and p.stat().st_mtime_ns > written for p in sources)
