"""What a report reads from a results folder: the rows, the spec, saved estimates and truths.

Rows always come from the runner's `collect_results`, which rebuilds them from the trial files
(a `results.csv` that is older than the trials is never read silently). Estimates are the
trials' `.g2o` files (vertex poses = the estimate, edges = the input graph), truths the
generated graphs' truth CSV under `graphs/`, optima the best-known optimum CSV beside them;
each row names its files (`estimate_file`, `truth_file`, `optimum_file`).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from linslam.errors import InputError
from linslam.graph import PoseGraph
from linslam.types import FloatArray


@dataclass(frozen=True)
class Results:
    """A results folder, read once."""

    folder: Path
    """The results directory."""
    rows: pd.DataFrame
    """One row per trial (the runner's tidy columns)."""
    spec: dict[str, Any]
    """The resolved experiment (`spec.json`): name, section, description, parts."""

    @property
    def name(self) -> str:
        return str(self.spec.get("name") or self.folder.name)

    @property
    def section(self) -> str:
        return str(self.spec.get("section") or "")

    def part_description(self, part: str) -> str:
        for p in self.spec.get("parts", []):
            if p.get("name") == part:
                return str(p.get("description") or "")
        return ""


def load_results(folder: str | Path) -> Results:
    """Rows (rebuilt from the trial files by the runner) and the resolved spec."""
    from experiments.runner import collect_results

    path = Path(folder)
    if not (path / "trials").is_dir():
        raise InputError("not a results folder (no trials/; run `linslam run` first)",
                         source=str(folder))
    rows = collect_results(path)
    if rows.empty:
        raise InputError("no finished trials in this results folder", source=str(folder))
    spec_path = path / "spec.json"
    spec = json.loads(spec_path.read_text(encoding="utf-8")) if spec_path.exists() else {}
    for col, default in (("part", "main"), ("graph_base", None), ("method_base", None)):
        if col not in rows:
            rows[col] = default
    rows["graph_base"] = rows["graph_base"].fillna(rows["graph"])
    rows["method_base"] = rows["method_base"].fillna(rows["method"])
    rows["part"] = rows["part"].fillna("main")
    if "peak_rss_mb" in rows and "base_rss_mb" in rows:  # what the trial itself added
        rows["rss_growth_mb"] = (pd.to_numeric(rows["peak_rss_mb"], errors="coerce")
                                 - pd.to_numeric(rows["base_rss_mb"], errors="coerce"))
    return Results(path, rows, spec)


def safe_name(label: str) -> str:
    """A label as a file-name fragment."""
    return re.sub(r"[^A-Za-z0-9._=+-]+", "_", label).strip("_")


def _file(results: Results, row: pd.Series | dict[str, Any], key: str) -> Path | None:
    rel = row.get(key) if isinstance(row, dict) else row.get(key, None)
    if rel is None or (isinstance(rel, float) and np.isnan(rel)) or not str(rel):
        return None
    path = results.folder / str(rel)
    return path if path.exists() else None


def estimate_graph(results: Results, row: pd.Series | dict[str, Any]) -> PoseGraph | None:
    """The trial's saved estimate as a graph (vertex poses = the estimate), or None."""
    from linslam.io import read_graph

    path = _file(results, row, "estimate_file")
    return read_graph(path) if path is not None else None


def reference_poses(results: Results, row: pd.Series | dict[str, Any]) -> FloatArray | None:
    """What the trial is scored against: the generated graph's truth, else the best-known
    optimum (real graphs), else None."""
    from linslam.io import read_trajectory_csv

    for key in ("truth_file", "optimum_file"):
        path = _file(results, row, key)
        if path is not None:
            _, poses = read_trajectory_csv(path)
            return np.asarray(poses, dtype=np.float64)
    return None


def optimum_poses(results: Results, row: pd.Series | dict[str, Any]) -> FloatArray | None:
    """The best-known optimum of the trial's graph, when the run computed one."""
    from linslam.io import read_trajectory_csv

    path = _file(results, row, "optimum_file")
    if path is None:
        return None
    _, poses = read_trajectory_csv(path)
    return np.asarray(poses, dtype=np.float64)


def trial_record(results: Results, trial_id: str) -> dict[str, Any]:
    """The trial's JSON record (row, config, phases, diagnostics); {} when unreadable."""
    p = results.folder / "trials" / f"{trial_id}.json"
    try:
        return dict(json.loads(p.read_text(encoding="utf-8")))
    except (OSError, ValueError):
        return {}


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
