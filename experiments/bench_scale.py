"""Scaling benchmark: time and peak memory against poses, each run in a fresh child process.

`python -m experiments.bench_scale [--sizes 1000 10000 ...] [--methods linear-best ...]
[--ekf-sizes 250 500 ...] [--blas-threads T] [--out FILE.json]` generates Manhattan-like
graphs (seed 0, the generator's defaults: the world grows with n and loop closures are capped
near M3500's density) and runs each method once per size in a child process with BLAS pinned
to T threads (default 1), recording the generation time, the solve's wall time and phases,
and the child's peak RSS. A child that fails (out of memory, the EKF refusing a state too
large) is a row with its error. The log-log slope of time against poses is fitted per method
over the sizes that ran. The machine is shared with other work: single runs at large n are noisy.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from typing import Any

import numpy as np

from linslam.io.atomic import atomic_write

SIZES = (1_000, 3_000, 10_000, 30_000, 100_000, 300_000, 1_000_000)
EKF_SIZES = (250, 500, 1_000, 2_000, 3_000, 4_000)


def child(n: int, method_name: str, blas_threads: int = 1) -> dict[str, Any]:
    """One generation and one solve in this process (the `--child` mode)."""
    from threadpoolctl import threadpool_limits

    from datasets.manhattan import ManhattanConfig, generate_manhattan
    from linslam.cost import graph_cost
    from linslam.methods import get_method
    from linslam.metrics import trajectory_error

    t = time.perf_counter()
    graph = generate_manhattan(ManhattanConfig(n_poses=n), 0)
    gen_s = time.perf_counter() - t
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    method = get_method(method_name)
    with threadpool_limits(blas_threads):
        t = time.perf_counter()
        est = method.solve(graph, method.config())
        total = time.perf_counter() - t
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    assert graph.truth is not None
    return {
        "n": n, "method": method_name, "edges": graph.n_edges,
        "edges_per_pose": graph.n_edges / n, "generate_s": gen_s, "total_s": total,
        "setup_s": est.setup_s, "solve_s": est.solve_s, "phases": est.phases or {},
        "peak_rss_mb": peak, "rss_before_solve_mb": before,
        "cost": graph_cost(graph, est.poses),
        "ate_truth_m": trajectory_error(est.poses, graph.truth).ate_rmse, "status": "ok",
        "blas_threads": blas_threads,
    }


def run_child(n: int, method: str, timeout: float, blas_threads: int = 1) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "experiments.bench_scale", "--child", str(n), method,
           "--blas-threads", str(blas_threads)]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"n": n, "method": method, "status": "timeout", "error": f"> {timeout:g} s"}
    if out.returncode != 0:
        lines = (out.stderr.strip() or out.stdout.strip() or "killed").splitlines()
        return {"n": n, "method": method, "status": "failed",
                "error": f"exit {out.returncode}: {lines[-1] if lines else ''}"}
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def loglog_slope(rows: list[dict[str, Any]]) -> float | None:
    """Least-squares slope of log(total_s) against log(n) over the rows that ran."""
    ok = [r for r in rows if r.get("status") == "ok"]
    if len(ok) < 2:
        return None
    x = np.log([r["n"] for r in ok])
    y = np.log([r["total_s"] for r in ok])
    return float(np.polyfit(x, y, 1)[0])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    parser.add_argument("--methods", nargs="+", default=["linear-best", "linear-paper"])
    parser.add_argument("--ekf-sizes", type=int, nargs="*", default=list(EKF_SIZES))
    parser.add_argument("--timeout", type=float, default=1800.0, help="seconds per child")
    parser.add_argument("--out", help="write the rows and slopes as JSON here")
    parser.add_argument("--blas-threads", type=int, default=1,
                        help="BLAS threads of each child (1: comparable across methods; CHOLMOD's "
                             "supernodal factorization uses BLAS above 60,000 unknowns)")
    parser.add_argument("--child", nargs=2, metavar=("N", "METHOD"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(child(int(args.child[0]), args.child[1], args.blas_threads)))
        return 0
    plan = [(n, m) for m in args.methods for n in args.sizes]
    plan += [(n, "ekf") for n in args.ekf_sizes]
    rows: list[dict[str, Any]] = []
    for n, method in plan:
        row = run_child(n, method, args.timeout, args.blas_threads)
        rows.append(row)
        print(json.dumps(row), flush=True)
        if args.out:  # after every row, so a long run can be read while it goes
            result = {"rows": rows, "slopes": {
                m: loglog_slope([r for r in rows if r["method"] == m])
                for m in {r["method"] for r in rows}}}
            with atomic_write(args.out) as fh:
                json.dump(result, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
