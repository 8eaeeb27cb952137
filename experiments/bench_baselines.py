"""Time and final cost of each GTSAM baseline on intel.g2o and manhattan.g2o (a Markdown table).

    python -m experiments.bench_baselines [--data DIR] [--repeat 3] [--methods a,b,...]

Each method runs `--repeat` times per data set with its default config; the table gives the
medians of setup_s, solve_s and their sum, and the final Gaussian edge cost (GTSAM's
`graph.error` under the graph's full information, `linslam.cost.graph_cost`), which is the same
in every repeat. The data directory defaults to $LINSLAM_DATA, else ../shared/datasets.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import warnings
from pathlib import Path

from datasets.registry import data_dir
from linslam.cost import graph_cost
from linslam.io import read_graph
from linslam.methods import get_method

METHODS = (
    "gtsam-lm",
    "gtsam-gn",
    "gtsam-dogleg",
    "gtsam-gnc",
    "gtsam-lm-huber",
    "gtsam-lm-cauchy",
    "lago",
    "lago+lm",
    "fastsync",
    "linear+lm",
)
DATASETS = ("intel.g2o", "manhattan.g2o")


def default_data_dir() -> Path:
    return data_dir()


def bench(data: Path, methods: list[str], repeat: int) -> list[dict[str, object]]:
    """One row per (data set, method) with median timings and the final cost."""
    rows: list[dict[str, object]] = []
    for name in DATASETS:
        graph = read_graph(data / name)
        for method_name in methods:
            method = get_method(method_name)
            runs = []
            for _ in range(repeat):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # LAGO's diagonal-noise note
                    runs.append(method.solve(graph, method.config()))
            last = runs[-1]
            rows.append(
                {
                    "data": name,
                    "method": method_name,
                    "setup_s": statistics.median(r.setup_s for r in runs),
                    "solve_s": statistics.median(r.solve_s for r in runs),
                    "total_s": statistics.median(r.total_s for r in runs),
                    "iterations": last.iterations,
                    "cost": graph_cost(graph, last.poses),
                    "status": last.status,
                }
            )
    return rows


def markdown(rows: list[dict[str, object]]) -> str:
    head = "| data | method | setup s | solve s | total s | iterations | cost | status |"
    lines = [head, "|---|---|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        lines.append(
            f"| {r['data']} | {r['method']} | {r['setup_s']:.4f} | {r['solve_s']:.4f} | "
            f"{r['total_s']:.4f} | {r['iterations']} | {r['cost']:.6g} | {r['status']} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=default_data_dir())
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--methods", default=",".join(METHODS))
    args = parser.parse_args(argv)
    methods = [m for m in args.methods.split(",") if m]
    print(markdown(bench(args.data, methods, args.repeat)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
