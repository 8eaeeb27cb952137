"""The field's benchmark table for real graphs, and error statistics in evo's form.

The benchmark table follows the form of SE-Sync's and Cartan-Sync's tables: a block of rows per
data set (poses, edges, loop closures, the best-known optimum f*), a row per method with its
time (first call and median of the repeats, each split into setup + solve), f/f*, ATE against
the optimum and RPE over 1 and 10 poses.

The error statistics are those `evo_ape` and `evo_rpe` print (`evo/core/metrics.py`,
`PE.get_all_statistics`, without sse): rmse, mean, median, std (the population standard
deviation, numpy's default), min and max of
- APE, translation part: per pose, the distance between the reference position and the
  estimate's after the least-squares rigid alignment of the estimate onto the reference
  (`evo_ape --align`; for a planar trajectory SE(3) Umeyama is the SE(2) fit of
  `linslam.metrics.align`);
- RPE, translation part, delta 1 frame over all pairs (`evo_rpe --all_pairs --delta 1
  --delta_unit f`): for every i, the translation of (Q_i^-1 Q_i+1)^-1 (P_i^-1 P_i+1), Q the
  reference and P the estimate. Their rmse is the row's `ate_rmse` and `rpe_1`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from linslam import se2
from linslam.graph import EdgeKind, PoseGraph
from linslam.metrics import align
from linslam.types import FloatArray
from reports.tables import TextTable

STATISTICS = ("rmse", "mean", "median", "std", "min", "max")
"""evo's statistics of an error sequence, in the order the tables show them."""


def ape_errors(poses_est: FloatArray, poses_ref: FloatArray) -> FloatArray:
    """Per-pose translation error (m) of the estimate after its SE(2) alignment onto the
    reference (evo's APE, translation part, with alignment)."""
    aligned = align(poses_est, poses_ref).apply(poses_est)
    return np.asarray(np.hypot(aligned[:, 0] - poses_ref[:, 0], aligned[:, 1] - poses_ref[:, 1]))


def rpe_errors(poses_est: FloatArray, poses_ref: FloatArray, delta: int = 1) -> FloatArray:
    """Translation error (m) of the relative motion over `delta` poses, for every pair
    (i, i + delta) (evo's RPE, translation part, `--all_pairs`)."""
    if delta < 1:
        raise ValueError(f"delta must be >= 1, got {delta}")
    est = se2.between(poses_est[:-delta], poses_est[delta:])
    ref = se2.between(poses_ref[:-delta], poses_ref[delta:])
    err = se2.between(ref, est)
    return np.asarray(np.hypot(err[:, 0], err[:, 1]))


def error_statistics(errors: FloatArray) -> dict[str, float]:
    """rmse, mean, median, std (population), min and max of an error sequence, as evo gives
    them; NaN for each when the sequence is empty."""
    e = np.asarray(errors, dtype=np.float64).reshape(-1)
    if e.size == 0:
        return dict.fromkeys(STATISTICS, float("nan"))
    return {"rmse": float(np.sqrt(np.mean(e * e))), "mean": float(np.mean(e)),
            "median": float(np.median(e)), "std": float(np.std(e)), "min": float(np.min(e)),
            "max": float(np.max(e))}


def loop_closures(graph: PoseGraph) -> int:
    """Edges that are not odometry (`PoseGraph.kinds`: the stored labels, else j != i + 1)."""
    return int(np.count_nonzero(graph.kinds() != EdgeKind.ODOMETRY))


@dataclass(frozen=True)
class TrialErrors:
    """The per-pose and per-pair errors of one trial against its graph's best-known optimum."""

    graph: str
    """Data set label."""
    method: str
    """Method label."""
    seed: int
    """Trial seed."""
    ape: FloatArray
    """Per-pose APE (translation, m)."""
    rpe: FloatArray
    """Per-pair RPE over one pose (translation, m)."""
    base: str = ""
    """The method's base name (its figure style); "" for the method label itself."""


def trial_errors(graph: str, method: str, seed: int, poses_est: FloatArray,
                 poses_ref: FloatArray, base: str = "") -> TrialErrors:
    """The APE and RPE(1) errors of one trial's estimate against the reference poses."""
    return TrialErrors(graph, method, seed, ape_errors(poses_est, poses_ref),
                       rpe_errors(poses_est, poses_ref, 1), base)


def against_optimum(rows: pd.DataFrame, key: str) -> pd.Series:
    """The metric `key` (ate_rmse, rpe_1, rpe_10) measured against the best-known optimum:
    `opt_<key>` where the graph has a truth beside its optimum, else `<key>` when the row's
    reference is the optimum; NaN otherwise."""
    nan = pd.Series(np.nan, index=rows.index, dtype="float64")
    opt = pd.to_numeric(rows[f"opt_{key}"], errors="coerce") if f"opt_{key}" in rows else nan
    own = pd.to_numeric(rows[key], errors="coerce") if key in rows else nan
    reference = rows["reference"].astype(str) if "reference" in rows else pd.Series(
        "", index=rows.index)
    return opt.astype("float64").fillna(own.astype("float64").where(reference == "optimum"))


def _column(rows: pd.DataFrame, key: str) -> pd.Series:
    if key not in rows:
        return pd.Series(np.nan, index=rows.index, dtype="float64")
    return pd.to_numeric(rows[key], errors="coerce").astype("float64")


def _first(primary: pd.Series, fallback: pd.Series) -> pd.Series:
    return primary.fillna(fallback)


def benchmark_values(rows: pd.DataFrame, loops: dict[str, int]) -> pd.DataFrame:
    """One row per (graph, method), in order of first appearance: the median over its trials
    of the graph's size, loop closures (`loops`: trial id -> count) and f*, and of each time
    (ms) and error. Times are the first call's (`time.first_*`), or the single call's
    (`total_s`, `setup_s`, `solve_s`) of an untimed trial."""
    ms = 1000.0
    data = pd.DataFrame({
        "graph": rows["graph"].astype(str), "method": rows["method"].astype(str),
        "poses": _column(rows, "poses"), "edges": _column(rows, "edges"),
        "loop_closures": pd.to_numeric(rows["trial_id"].astype(str).map(loops),
                                       errors="coerce").astype("float64"),
        "f_star": _column(rows, "f_star"),
        "time_first_ms": _first(_column(rows, "time.first_s"), _column(rows, "total_s")) * ms,
        "time_first_setup_ms": _first(_column(rows, "time.first_setup_s"),
                                      _column(rows, "setup_s")) * ms,
        "time_first_solve_ms": _first(_column(rows, "time.first_solve_s"),
                                      _column(rows, "solve_s")) * ms,
        "time_median_ms": _column(rows, "time.median_s") * ms,
        "time_median_setup_ms": _column(rows, "time.median_setup_s") * ms,
        "time_median_solve_ms": _column(rows, "time.median_solve_s") * ms,
        "f_ratio": _column(rows, "f_ratio"),
        "ate_vs_optimum_m": against_optimum(rows, "ate_rmse"),
        "rpe_1_m": against_optimum(rows, "rpe_1"),
        "rpe_10_m": against_optimum(rows, "rpe_10"),
    }, index=rows.index)
    grouped = data.groupby(["graph", "method"], sort=False)
    out = grouped.median(numeric_only=True).reset_index()
    out["n"] = grouped.size().to_numpy()
    return out


def _num(v: float, digits: int = 3) -> str:
    """`v` to `digits` significant figures, without an exponent between 1e-3 and 1e6."""
    if v is None or not np.isfinite(v):
        return "—"
    if v == 0 or 1e-3 <= abs(v) < 10 ** max(digits, 6):
        decimals = max(0, digits - 1 - int(np.floor(np.log10(abs(v))))) if v != 0 else 0
        return f"{v:.{decimals}f}"
    return f"{v:.{digits - 1}e}"


def _ratio(v: float) -> str:
    """f/f*: six decimals near 1 (where methods differ), four significant figures above 10."""
    if v is None or not np.isfinite(v):
        return "—"
    return f"{v:.6f}" if abs(v) < 10 else _num(v, 4)


def _split(setup: float, solve: float) -> str:
    if not (np.isfinite(setup) and np.isfinite(solve)):
        return "—"
    return f"{_num(setup)} + {_num(solve)}"


def _count(v: float) -> str:
    return "—" if not np.isfinite(v) else str(int(v))


BOLD_COLUMNS = ("time_first_ms", "f_ratio", "ate_vs_optimum_m", "rpe_1_m", "rpe_10_m")
"""Benchmark columns whose lowest value per data set is bold."""


def benchmark_table(values: pd.DataFrame, name: str, caption: str,
                    time_title: str = "first call [ms]") -> TextTable:
    """The benchmark table of `benchmark_values`: a block per data set, its size, loop
    closures and f* on the block's first row; the lowest time, f/f*, ATE and RPEs of each data
    set in bold (every cell that shows the lowest value as printed)."""
    header = ("data set", "poses", "edges", "loop closures", "f*", "method", time_title,
              "setup + solve [ms]", "repeat median [ms]", "setup + solve [ms]", "f/f* [-]",
              "ATE vs f* [m]", "RPE(1) [m]", "RPE(10) [m]", "n")
    cells: list[tuple[str, ...]] = []
    bold: set[tuple[int, int]] = set()
    starts: list[int] = []
    position = {key: header.index(title) for key, title in (
        ("time_first_ms", time_title), ("f_ratio", "f/f* [-]"),
        ("ate_vs_optimum_m", "ATE vs f* [m]"), ("rpe_1_m", "RPE(1) [m]"),
        ("rpe_10_m", "RPE(10) [m]"))}
    for _, block in values.groupby("graph", sort=False):
        starts.append(len(cells))
        for k, (_, r) in enumerate(block.iterrows()):
            head = ((str(r["graph"]), _count(r["poses"]), _count(r["edges"]),
                     _count(r["loop_closures"]), _num(r["f_star"], 6)) if k == 0
                    else ("",) * 5)
            cells.append(head + (
                str(r["method"]), _num(r["time_first_ms"]),
                _split(r["time_first_setup_ms"], r["time_first_solve_ms"]),
                _num(r["time_median_ms"]),
                _split(r["time_median_setup_ms"], r["time_median_solve_ms"]),
                _ratio(r["f_ratio"]), _num(r["ate_vs_optimum_m"]), _num(r["rpe_1_m"]),
                _num(r["rpe_10_m"]), str(int(r["n"]))))
        for key in BOLD_COLUMNS:  # the lowest value as shown: cells that print alike tie
            column = block[key].astype(float).to_numpy()
            if np.isfinite(column).any():
                rows_of_block = range(starts[-1], starts[-1] + len(block))
                shown = [cells[r][position[key]] for r in rows_of_block]
                best = shown[int(np.nanargmin(column))]
                bold.update((r, position[key]) for r, text in zip(rows_of_block, shown,
                                                                  strict=True) if text == best)
    return TextTable(name, caption, header, tuple(cells), values, frozenset(bold),
                     tuple(starts), align="lrrrrl" + "r" * 9)


def statistics_values(errors: Sequence[TrialErrors]) -> pd.DataFrame:
    """One row per trial and error kind (APE, then RPE(1)): evo's statistics and the count of
    poses or pairs they are over."""
    records = []
    for t in errors:
        for metric, values in (("ape", t.ape), ("rpe_1", t.rpe)):
            records.append({"graph": t.graph, "method": t.method, "seed": t.seed,
                            "metric": metric, **error_statistics(values), "count": len(values)})
    return pd.DataFrame(records, columns=["graph", "method", "seed", "metric", *STATISTICS,
                                          "count"])


_METRIC_TITLES = {"ape": "APE", "rpe_1": "RPE(1)"}


def statistics_table(values: pd.DataFrame, name: str, caption: str) -> TextTable:
    """The statistics of `statistics_values` as a table, a block per data set."""
    header = ("data set", "method", "seed", "error", *(f"{s} [m]" for s in STATISTICS),
              "poses or pairs")
    cells: list[tuple[str, ...]] = []
    starts: list[int] = []
    for _, block in values.groupby("graph", sort=False):
        starts.append(len(cells))
        previous = None
        for _, r in block.iterrows():
            trial = (str(r["method"]), str(r["seed"]))
            shown = trial if trial != previous else ("", "")
            cells.append((str(r["graph"]) if len(cells) == starts[-1] else "", *shown,
                          _METRIC_TITLES.get(str(r["metric"]), str(r["metric"])),
                          *(_num(float(r[s])) for s in STATISTICS), str(int(r["count"]))))
            previous = trial
    return TextTable(name, caption, header, tuple(cells), values, frozenset(), tuple(starts),
                     align="llrl" + "r" * (len(STATISTICS) + 1))
