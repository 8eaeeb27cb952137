"""Benchmark: every contender in one process on the same input, repeated, medians and ratios.

`python -m experiments.bench [--repeats R] [--out FILE.json] [--data DIR]` runs, on the real
data sets (intel, manhattan, city10000): the linear back-end's equation build alone; the linear
back-end (paper and best presets) with CHOLMOD and with SciPy; GTSAM LM, LAGO, FAST-Sync and
linear+lm. Times are medians over the repeats after one warm-up; ratios are against GTSAM LM's
solve time on the same graph. Keys are stable dotted names (`intel.gtsam_lm.solve_s`) so a run
can be compared with a committed baseline (`experiments/bench_baseline.json`).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

from datasets.registry import data_dir
from linslam.cost import graph_cost
from linslam.io import read_graph
from linslam.io.atomic import atomic_write
from linslam.linear.equations import build_edge_equations
from linslam.linear.sparse_solve import cholmod_available
from linslam.methods import get_method

GRAPHS = ("intel.g2o", "manhattan.g2o", "city10000.g2o")
CONTENDERS: tuple[tuple[str, dict[str, str]], ...] = (
    ("linear-paper", {}), ("linear-best", {}),
    ("linear-paper", {"solver": "scipy"}), ("linear-best", {"solver": "scipy"}),
    ("gtsam-lm", {}), ("lago", {}), ("fastsync", {}), ("linear+lm", {}),
)


def median_time(fn: Callable[[], object], repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def key(name: str, overrides: dict[str, str]) -> str:
    suffix = "".join(f"_{v}" for v in overrides.values())
    return (name + suffix).replace("-", "_").replace("+", "_")


def run(data: Path, repeats: int) -> dict[str, float]:
    out: dict[str, float] = {"cholmod_available": float(cholmod_available())}
    for file in GRAPHS:
        graph = read_graph(data / file)
        g = Path(file).stem
        out[f"{g}.linear.build_s"] = median_time(partial(build_edge_equations, graph), 20)
        for name, overrides in CONTENDERS:
            method = get_method(name)
            config = method.config(overrides)
            setups, solves = [], []
            est = method.solve(graph, config)  # warm-up
            for _ in range(repeats):
                est = method.solve(graph, config)
                setups.append(est.setup_s)
                solves.append(est.solve_s)
            k = f"{g}.{key(name, overrides)}"
            out[f"{k}.setup_s"] = statistics.median(setups)
            out[f"{k}.solve_s"] = statistics.median(solves)
            out[f"{k}.cost"] = graph_cost(graph, est.poses)
        lm = out[f"{g}.gtsam_lm.solve_s"]
        for name, overrides in CONTENDERS:
            k = f"{g}.{key(name, overrides)}"
            out[f"{k}.solve_vs_gtsam_lm"] = out[f"{k}.solve_s"] / lm
        for preset in ("linear_paper", "linear_best"):
            out[f"{g}.{preset}.cholmod_speedup"] = (
                out[f"{g}.{preset}_scipy.solve_s"] / out[f"{g}.{preset}.solve_s"]
            )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--data", default=str(data_dir()), help="data directory (LINSLAM_DATA)")
    parser.add_argument("--out", help="write the figures as JSON here")
    args = parser.parse_args()
    results = run(Path(args.data), args.repeats)
    for k, v in results.items():
        print(f"{k:48s} {v:.6g}")
    if args.out:
        with atomic_write(args.out) as fh:
            json.dump(results, fh, indent=1, sort_keys=True)


if __name__ == "__main__":
    main()
