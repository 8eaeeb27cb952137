"""Scaling record: time and peak memory against poses, each run in a fresh child process.

`python -m experiments.bench_scale` regenerates experiments/evidence/bench_scale.json's plan
with its defaults: Manhattan-like graphs of `SIZES` poses (seed 0, the generator's defaults:
the world grows with n and loop closures are capped near M3500's density) for linear-best and
linear-paper, and the EKF at `EKF_SIZES`, one load and solve per child process
(`experiments.measure.fresh_solve`) with BLAS pinned to one thread. Other plans are a call of
`scale(...)` (other sizes, methods, BLAS threads; see experiments/evidence/README.md). Each row
records the generation time, the solve's wall time and phases, and the child's peak RSS (the
process's `ru_maxrss` before and after the solve); a child that fails (out of memory, the EKF
refusing a state too large) is a row with its error. The log-log slope of time against poses
is fitted per method over the sizes that ran. The `scaling` experiment config
(`linslam run experiments/configs/scaling.toml`) is the report's view of the same question.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from experiments.measure import SolveRequest, fresh_solve
from linslam.io.atomic import atomic_write

SIZES = (1_000, 3_000, 10_000, 30_000, 100_000, 300_000, 1_000_000)
EKF_SIZES = (250, 500, 1_000, 2_000, 3_000, 4_000)
METHODS = ("linear-best", "linear-paper")
TIMEOUT_S = 1800.0
"""Seconds a child may run before it is killed (a "timeout" row)."""
OUT = Path(__file__).resolve().parent / "evidence" / "bench_scale.json"


def method_label(method: str, blas_threads: int) -> str:
    """The row's `method`: the name, with the BLAS threads when more than one."""
    return method if blas_threads == 1 else f"{method} ({blas_threads} BLAS threads)"


def run_child(n: int, method: str, timeout: float = TIMEOUT_S,
              blas_threads: int = 1) -> dict[str, Any]:
    """One row: a Manhattan-like graph of n poses and one solve, in a fresh process."""
    label = method_label(method, blas_threads)
    figures = fresh_solve(SolveRequest(f"manhattan-{n}", method, {}, None, blas_threads,
                                       reset_peak=False), timeout=timeout)
    if figures["status"] != "ok":
        return {"n": n, "method": label, "status": figures["status"], "error": figures["error"]}
    return {
        "n": n, "method": label, "edges": figures["edges"],
        "edges_per_pose": figures["edges"] / n, "generate_s": figures["load_s"],
        "total_s": figures["total_s"], "setup_s": figures["setup_s"],
        "solve_s": figures["solve_s"], "phases": figures["phases"],
        "peak_rss_mb": figures["peak_mb"], "rss_before_solve_mb": figures["before_mb"],
        "cost": figures["cost"], "ate_truth_m": figures["ate_truth_m"], "status": "ok",
        "blas_threads": blas_threads,
    }


def loglog_slope(rows: list[dict[str, Any]]) -> float | None:
    """Least-squares slope of log(total_s) against log(n) over the rows that ran."""
    ok = [r for r in rows if r.get("status") == "ok"]
    if len(ok) < 2:
        return None
    x = np.log([r["n"] for r in ok])
    y = np.log([r["total_s"] for r in ok])
    return float(np.polyfit(x, y, 1)[0])


def slopes(rows: list[dict[str, Any]]) -> dict[str, float | None]:
    """The log-log slope of each method's rows."""
    return {m: loglog_slope([r for r in rows if r["method"] == m])
            for m in dict.fromkeys(r["method"] for r in rows)}


def scale(sizes: Sequence[int] = SIZES, methods: Sequence[str] = METHODS,
          ekf_sizes: Sequence[int] = EKF_SIZES, blas_threads: int = 1,
          timeout: float = TIMEOUT_S, out: str | Path | None = None) -> dict[str, Any]:
    """Run the plan, one JSON line per row on stdout; {"rows", "slopes"}, also written to `out`
    after every row (so a long run can be read while it goes; None: not written)."""
    plan = [(n, m) for m in methods for n in sizes] + [(n, "ekf") for n in ekf_sizes]
    rows: list[dict[str, Any]] = []
    result: dict[str, Any] = {"rows": rows, "slopes": {}}
    for n, method in plan:
        row = run_child(n, method, timeout, blas_threads)
        rows.append(row)
        print(json.dumps(row), flush=True)
        result["slopes"] = slopes(rows)
        if out is not None:
            with atomic_write(out) as fh:
                json.dump(result, fh, indent=1)
    return result


if __name__ == "__main__":
    scale(out=OUT)
