"""What a report reads from a results folder: the rows, the spec, saved estimates and truths.

Rows are rebuilt from the trial files, each checked by `experiments.results.read_trial` and typed
by its `frame_of` (a `results.csv` that is older than the trials is never read); that module,
the record schema, is all this package imports of `experiments`. Estimates are the
trials' `.g2o` files (vertex poses = the estimate, edges = the input graph), truths the
generated graphs' truth CSV under `graphs/`, optima the best-known optimum CSV beside them;
each row names its files (`estimate_file`, `truth_file`, `optimum_file`).

A trial the report cannot use (a damaged record, a value of the wrong type, a stored path that
leads out of the results folder) is left out and listed with why; no stored path is read
unless it resolves inside the results folder (symbolic links followed).
"""

from __future__ import annotations

import json
import re
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pandas as pd

from experiments.results import FILE_KEYS, frame_of, inside_folder, read_trial, trial_json
from linslam.errors import InputError
from linslam.graph import PoseGraph
from linslam.types import FloatArray

_T = TypeVar("_T")


IDENTITY_KEYS = ("trial_id", "experiment", "part", "graph", "method", "seed", "status")
"""Row keys a usable trial must have a value for."""

MAX_LISTED = 20
"""Damaged trials named one by one in the report (the rest are counted)."""


@dataclass(frozen=True)
class Results:
    """A results folder, read once."""

    folder: Path
    """The results directory."""
    rows: pd.DataFrame
    """One row per usable trial (the tidy columns of `experiments.results`)."""
    spec: dict[str, Any]
    """The resolved experiment (`spec.json`): name, section, description, parts."""
    damaged: dict[str, str] = field(default_factory=dict)
    """Trial id -> why it is left out or lacks its figures (one line each); sections add the
    trials whose files turn out unreadable when they read them."""

    @property
    def name(self) -> str:
        return one_line(self.spec.get("name")) or self.folder.name

    @property
    def section(self) -> str:
        return one_line(self.spec.get("section"))

    @property
    def description(self) -> str:
        return one_line(self.spec.get("description"))

    def part_description(self, part: str) -> str:
        parts = self.spec.get("parts")
        for p in parts if isinstance(parts, list) else []:
            if isinstance(p, dict) and p.get("name") == part:
                return one_line(p.get("description"))
        return ""


def one_line(value: object) -> str:
    """A user-supplied value as one line of text ("" for None), so it cannot start a Markdown
    block (a heading, a table row, a list) of its own."""
    return "" if value is None else " ".join(str(value).split())


def load_results(folder: str | Path) -> Results:
    """The usable trials (rows typed as `frame_of` types them), the resolved spec,
    and the damaged trials with their reasons.

    A trial file the runner would run again (`read_trial` refuses it) is damaged; so is a row
    that names a file outside the folder (never read) or holds a value of the wrong type.
    Trials without a trial file are in `rows.attrs["missing"]`.
    """
    path = Path(folder)
    if not (path / "trials").is_dir():
        raise InputError("not a results folder (no trials/; run `linslam run` first)",
                         source=str(folder))
    spec = _read_spec(path)
    records: list[dict[str, Any]] = []
    damaged: dict[str, str] = {}
    missing: list[str] = []
    for trial_id in _trial_ids(path, spec):
        if safe_name(trial_id) != trial_id:  # "../x" would name a file outside trials/
            damaged[trial_id] = "spec.json names it, but it is not a trial id (not read)"
            continue
        if not trial_json(path, trial_id).exists():
            missing.append(trial_id)
            continue
        row, reason = _usable_row(path, trial_id)
        if row is not None:
            records.append(row)
        else:
            damaged[trial_id] = reason
    if not records:
        raise _nothing_usable(path, damaged)
    rows = frame_of(records)
    rows.attrs["missing"] = missing
    for col, default in (("part", "main"), ("graph_base", None), ("method_base", None)):
        if col not in rows:
            rows[col] = default
    rows["graph_base"] = rows["graph_base"].fillna(rows["graph"])
    rows["method_base"] = rows["method_base"].fillna(rows["method"])
    rows["part"] = rows["part"].fillna("main")
    if "peak_rss_mb" in rows and "base_rss_mb" in rows:  # what the trial itself added
        rows["rss_growth_mb"] = (pd.to_numeric(rows["peak_rss_mb"], errors="coerce")
                                 - pd.to_numeric(rows["base_rss_mb"], errors="coerce"))
    shown = with_shown_figures(rows)
    rows["time_s"], rows["memory_mb"] = shown["time_s"], shown["memory_mb"]
    return Results(path, rows, spec, damaged)


def _numeric(rows: pd.DataFrame, col: str) -> pd.Series:
    if col not in rows:
        return pd.Series(np.nan, index=rows.index, dtype="float64")
    return pd.to_numeric(rows[col], errors="coerce").astype("float64")


def with_shown_figures(rows: pd.DataFrame) -> pd.DataFrame:
    """`rows` with the figures the tables and figures show (a copy; idempotent):
    - `time_s`: `time.first_s` (the first call after a warm-up on another graph, timed trials)
      where there is one, else `total_s` (the single in-process call of an untimed trial);
    - `memory_mb`: `solve_rss_mb` (the first call's peak above the RSS just before it) where
      there is one, else `rss_growth_mb` (results written before the timing protocol)."""
    out = rows.copy()
    out["time_s"] = _numeric(rows, "time.first_s").fillna(_numeric(rows, "total_s"))
    out["memory_mb"] = _numeric(rows, "solve_rss_mb").fillna(_numeric(rows, "rss_growth_mb"))
    return out


def timed_trials(rows: pd.DataFrame) -> pd.Series:
    """Which rows ran the timing protocol (they have a `time.first_s`)."""
    return _numeric(rows, "time.first_s").notna()


def timing_note(rows: pd.DataFrame) -> str:
    """What was done to get the times of `rows`, for a caption."""
    timed = timed_trials(rows)
    repeats = sorted({int(r) for r in _numeric(rows, "time.repeats").dropna()})
    median = (f"median of {'/'.join(map(str, repeats))} repeats beside" if repeats
              else "no repeats")
    protocol = ("first call on the graph after a warm-up on another graph (a fresh process per "
                f"trial, BLAS on one thread), {median}")
    if len(rows) and timed.all():
        return f"time: {protocol}"
    if not timed.any():
        if "timing" in rows and rows["timing"].fillna(False).astype(bool).any():
            return ("timed before the warm-up protocol: single cold calls in fresh processes, "
                    "no repeats")
        return "untimed run: times are single in-process calls, not evidence"
    return (f"time: for the {int(timed.sum())} timed trials, {protocol}; the other trials are "
            "untimed: single in-process calls, not evidence")


def _usable_row(folder: Path, trial_id: str) -> tuple[dict[str, Any] | None, str]:
    """The trial's row when the report can use it, else (None, why not)."""
    file = trial_json(folder, trial_id)
    if inside(folder, str(file.relative_to(folder))) is None:
        return None, "the trial file links out of the results folder (not read)"
    reason = _path_damage(folder, _raw_row(file))
    if reason is not None:
        return None, reason
    try:
        record = read_trial(folder, trial_id)
    except (TypeError, ValueError, OSError) as err:  # a record `read_trial` trips on
        return None, f"unreadable trial record ({one_line(err)})"
    if record is None:
        return None, "not a complete trial record (`linslam run` runs it again)"
    reason = row_damage(record["row"])
    return (record["row"], "") if reason is None else (None, reason)


def _read_spec(folder: Path) -> dict[str, Any]:
    """`spec.json` as an object ({} when there is none)."""
    spec_path = folder / "spec.json"
    if not spec_path.exists():
        return {}
    try:
        spec = json.loads(spec_path.read_text(encoding="utf-8"))
    except ValueError:  # includes a file that is not UTF-8
        spec = None
    if not isinstance(spec, dict):
        raise InputError("unreadable spec.json (run `linslam run` again)", source=str(spec_path))
    return spec


def _trial_ids(folder: Path, spec: dict[str, Any]) -> list[str]:
    """The trial ids of the folder's last run (spec.json), else every trial file's stem."""
    if not spec:
        return sorted(p.stem for p in (folder / "trials").glob("*.json"))
    trials = spec.get("trials")
    entries = trials if isinstance(trials, list) else []
    if not entries or not all(isinstance(t, dict) and "trial_id" in t for t in entries):
        raise InputError("spec.json lists no trials (run `linslam run` again)",
                         source=str(folder / "spec.json"))
    return [str(t["trial_id"]) for t in entries]


def _nothing_usable(folder: Path, damaged: dict[str, str]) -> InputError:
    if not damaged:
        return InputError("no finished trials in this results folder", source=str(folder))
    trial_id, reason = next(iter(damaged.items()))
    more = f" (and {len(damaged) - 1} more damaged)" if len(damaged) > 1 else ""
    return InputError(f"{reason}; no usable trial in the results folder{more}",
                      source=str(trial_json(folder, trial_id)))


def _raw_row(file: Path) -> dict[str, Any]:
    """The record's row as stored ({} when the file does not hold one)."""
    try:
        record = json.loads(file.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    row = record.get("row") if isinstance(record, dict) else None
    return row if isinstance(row, dict) else {}


def inside(folder: Path, stored: str) -> Path | None:
    """The file a row names, when `stored` is a relative path that stays inside `folder`
    (`experiments.results.inside_folder`, links followed); None for anything else."""
    try:
        return inside_folder(folder, stored, follow=True)
    except (InputError, OSError, RuntimeError, ValueError):  # a link loop, a name the OS refuses
        return None


def _path_damage(folder: Path, row: dict[str, Any]) -> str | None:
    """Why the row's file paths cannot be read (None when they all can)."""
    for key in FILE_KEYS:
        stored = row.get(key)
        if stored is None or stored == "":
            continue
        if not isinstance(stored, str):
            return f"{key} is not a path ({_shown(stored)})"
        if inside(folder, stored) is None:
            return f"{key} {_shown(stored)} is outside the results folder (not read)"
    return None


@cache
def _declared_type(key: str) -> str:
    """The column type the results table gives `key` whatever its values ("object": typed by
    the values, as graph.<key>, set.<key> and extra columns are)."""
    return str(frame_of([{key: None}])[key].dtype)


_INT64 = range(-(2**63), 2**63)
"""What an Int64 column holds."""


def _fits(value: Any, declared: str) -> bool:
    """Whether `value` is of the column's declared type (and within its range)."""
    if value is None:
        return True
    if isinstance(value, bool):
        return declared in ("boolean", "object")
    if declared == "float64":
        return isinstance(value, float) or (isinstance(value, int) and abs(value) < 2**1023)
    if declared == "Int64":
        return (isinstance(value, int) and value in _INT64) or (
            isinstance(value, float) and value.is_integer() and abs(value) < 2**63)
    if declared == "boolean":
        return False
    if declared == "string":
        return isinstance(value, str)
    return True


def _untableable(row: dict[str, Any]) -> str | None:
    """Why `frame_of` cannot table `row` (None when it can); a lossy cast counts,
    so its warning never reaches the terminal."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            frame_of([row])
        except (TypeError, ValueError, OverflowError, Warning) as err:
            return one_line(err) or type(err).__name__
    return None


def row_damage(row: dict[str, Any]) -> str | None:
    """Why a trial's row cannot be tabled (a value of the wrong type, an identity key without
    a value), or None."""
    for key in IDENTITY_KEYS:
        if row.get(key) is None:
            return f"{key} has no value"
    for key, value in row.items():
        declared = _declared_type(key)
        if not _fits(value, declared):
            expected = {"float64": "a number", "Int64": "an integer", "boolean": "true or false",
                        "string": "a string"}[declared]
            return f"{key} is {_shown(value)}, not {expected}"
    if _untableable(row) is None:
        return None
    for key, value in row.items():  # name the value the table cannot hold
        why = _untableable({key: value})
        if why is not None:
            return f"{key} is {_shown(value)}, which the results table cannot hold ({why})"
    return f"a value the results table cannot hold ({_untableable(row)})"


def _shown(value: Any) -> str:
    """A stored value as the note shows it (JSON, cut short)."""
    text = json.dumps(value, default=str)
    return text if len(text) <= 60 else text[:57] + "..."


def safe_name(label: str) -> str:
    """A label as a file-name fragment."""
    return re.sub(r"[^A-Za-z0-9._=+-]+", "_", label).strip("_")


def _file(results: Results, row: pd.Series | dict[str, Any], key: str) -> Path | None:
    stored = row.get(key) if isinstance(row, dict) else row.get(key, None)
    if not isinstance(stored, str) or not stored:
        return None
    path = inside(results.folder, stored)
    return path if path is not None and path.exists() else None


def _read(results: Results, row: pd.Series | dict[str, Any], key: str,
          reader: Callable[[Path], _T]) -> _T | None:
    """`reader` on the row's file `key`; None when there is none or it cannot be read (the
    trial is then noted as damaged)."""
    path = _file(results, row, key)
    if path is None:
        return None
    try:
        return reader(path)
    except (InputError, OSError, ValueError) as err:
        trial_id = str(row.get("trial_id") or "?")
        results.damaged.setdefault(trial_id, f"{key} unreadable ({one_line(err)})")
        return None


def estimate_graph(results: Results, row: pd.Series | dict[str, Any]) -> PoseGraph | None:
    """The trial's saved estimate as a graph (vertex poses = the estimate), or None."""
    from linslam.io import read_graph

    return _read(results, row, "estimate_file", read_graph)


def _trajectory(path: Path) -> FloatArray:
    from linslam.io import read_trajectory_csv

    _, poses = read_trajectory_csv(path)
    return np.asarray(poses, dtype=np.float64)


def reference_poses(results: Results, row: pd.Series | dict[str, Any]) -> FloatArray | None:
    """What the trial is scored against: the generated graph's truth, else the best-known
    optimum (real graphs), else None."""
    for key in ("truth_file", "optimum_file"):
        poses = _read(results, row, key, _trajectory)
        if poses is not None:
            return poses
    return None


def optimum_poses(results: Results, row: pd.Series | dict[str, Any]) -> FloatArray | None:
    """The best-known optimum of the trial's graph, when the run computed one."""
    return _read(results, row, "optimum_file", _trajectory)


def trial_record(results: Results, trial_id: str) -> dict[str, Any]:
    """The trial's JSON record (row, config, phases, diagnostics); {} when unreadable."""
    try:
        record = json.loads(trial_json(results.folder, trial_id).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return record if isinstance(record, dict) else {}


def diagnostic(results: Results, trial_id: str, key: str) -> Any:
    """One value of the trial's back-end diagnostics (None when it has none)."""
    diagnostics = trial_record(results, trial_id).get("diagnostics")
    return diagnostics.get(key) if isinstance(diagnostics, dict) else None


def ok_rows(rows: pd.DataFrame) -> pd.DataFrame:
    """The trials that did not fail."""
    return rows[rows["status"] != "failed"] if "status" in rows else rows


def swept_columns(rows: pd.DataFrame) -> list[str]:
    """`graph.*` and `set.*` columns that take more than one value in `rows`."""
    out = []
    for c in rows.columns:
        if c.startswith(("graph.", "set.")) and rows[c].astype(str).nunique(dropna=True) > 1:
            out.append(c)
    return out
