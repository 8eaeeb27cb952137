"""How the delayed-state EKF's cost grows with the map: total time on Manhattan-like graphs of
250, 500, 1000 and 2000 poses, and time and cost on intel.g2o.

    python -m experiments.bench_ekf [--sizes 250 500 1000 2000] [--seed 0] [--repeat 3]
                                    [--data DIR] [--out DIR]

Each graph is solved `--repeat` times and the fastest run is reported (timings on a shared
machine are noisy). The BLAS thread count matters: the per-step products are small, and on a
busy 2-core machine `OPENBLAS_NUM_THREADS=1` was 2-4x faster than the default; the value in
effect is printed.

Graphs come from `datasets.manhattan.generate_manhattan` (M3500's statistics); when that module
is not importable, from `grid_walk_graph` below (a grid random walk with loop closures to
earlier poses in the same cell). With `--out`, `ekf_sizes.csv` (one row per run) and
`ekf_steps.csv` (time and state size of every filter step, to plot the growth) are written.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from baselines.ekf import STEP_UPDATE, EkfConfig, solve
from datasets.registry import data_dir
from linslam import se2
from linslam.estimate import Estimate
from linslam.graph import PoseGraph
from linslam.io.atomic import atomic_write


def grid_walk_graph(n: int, seed: int = 0, sigma: float = 0.0224, half: int = 12) -> PoseGraph:
    """A grid random walk (unit moves, quarter turns, walls at +-half) with a loop closure to
    an earlier pose in the same cell (at least 4 poses back) with probability 0.3."""
    rng = np.random.default_rng(seed)
    dirs = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]])
    turns = rng.choice([0, 1, 3, 2], size=n - 1, p=[0.763, 0.079, 0.079, 0.079])
    cell, h = np.zeros(2, dtype=np.int64), 0
    truth = np.zeros((n, 3))
    for k in range(n - 1):  # sequential by nature: integer bookkeeping only
        for t in (turns[k], 1, 3, 2):
            nh = (h + t) % 4
            if np.all(np.abs(cell + dirs[nh]) <= half):
                break
        h, cell = nh, cell + dirs[nh]
        truth[k + 1] = (cell[0], cell[1], se2.wrap_angle(h * np.pi / 2))
    key = truth[:, 0] * (4 * half + 3) + truth[:, 1]
    order = np.lexsort((np.arange(n), key))
    same = key[order][1:] == key[order][:-1]
    a, b = order[:-1][same], order[1:][same]  # consecutive visits of a cell
    keep = (b - a >= 4) & (rng.random(len(a)) < 0.3)
    i = np.r_[np.arange(n - 1), a[keep]]
    j = np.r_[np.arange(1, n), b[keep]]
    m = len(i)
    meas = se2.compose(se2.between(truth[i], truth[j]), se2.exp(rng.normal(0, sigma, (m, 3))))
    info = np.tile(np.eye(3) / sigma**2, (m, 1, 1))
    return PoseGraph(n, i, j, meas, info, truth=truth, name=f"grid-walk-{n}")


def manhattan_like(n: int, seed: int) -> tuple[PoseGraph, str]:
    """The project's Manhattan-like generator when present, else `grid_walk_graph`."""
    try:
        from datasets.manhattan import ManhattanConfig, generate_manhattan
    except ImportError:
        return grid_walk_graph(n, seed), "grid_walk_graph (datasets.manhattan not importable)"
    return generate_manhattan(ManhattanConfig(n_poses=n), seed=seed), "datasets.manhattan"


def _row(name: str, graph: PoseGraph, est: Estimate) -> dict[str, object]:
    d = est.diagnostics
    kinds = d["step_kinds"]
    return {
        "graph": name,
        "poses": graph.n_poses,
        "edges": graph.n_edges,
        "updates": int((kinds == STEP_UPDATE).sum()),
        "setup_s": float(est.setup_s),
        "solve_s": float(est.solve_s),
        "total_s": float(est.total_s),
        "cost": float(est.cost if est.cost is not None else np.nan),
        "memory_gb": float(d["memory_estimate_gb"]),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[250, 500, 1000, 2000])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--data", type=Path, default=data_dir())
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)

    config = EkfConfig()
    rows, steps = [], []
    runs: list[tuple[str, PoseGraph]] = []
    source = "none"
    for n in args.sizes:
        graph, source = manhattan_like(n, args.seed)
        runs.append((f"manhattan-like-{n}", graph))
    intel = args.data / "intel.g2o"
    if intel.exists():
        from linslam.io import read_graph

        runs.append(("intel.g2o", read_graph(intel)))
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "default")
    print(f"Manhattan-like graphs from {source}, seed {args.seed}; EkfConfig defaults; "
          f"best of {args.repeat}; OPENBLAS_NUM_THREADS={threads}")
    print(f"{'graph':<22}{'poses':>7}{'edges':>7}{'updates':>8}{'setup_s':>9}{'solve_s':>9}"
          f"{'total_s':>9}{'cost':>12}{'mem_GB':>8}")
    for name, graph in runs:
        est = min((solve(graph, config) for _ in range(max(args.repeat, 1))),
                  key=lambda e: e.total_s)
        row = _row(name, graph, est)
        rows.append(row)
        print(f"{name:<22}{graph.n_poses:>7}{graph.n_edges:>7}{row['updates']:>8}"
              f"{est.setup_s:>9.3f}{est.solve_s:>9.3f}{est.total_s:>9.3f}{est.cost:>12.4f}"
              f"{row['memory_gb']:>8.3f}", flush=True)
        d = est.diagnostics
        steps.append((name, d["step_kinds"], d["step_sizes"], d["step_times"]))
    if args.out is not None:
        with atomic_write(args.out / "ekf_sizes.csv") as fh:
            fh.write(",".join(rows[0]) + "\n")
            for row in rows:
                fh.write(",".join(repr(v) if isinstance(v, float) else str(v)
                                  for v in row.values()) + "\n")
        with atomic_write(args.out / "ekf_steps.csv") as fh:
            fh.write("graph,step,kind,state_size,seconds\n")
            for name, kinds, sizes, times in steps:
                for s in range(len(kinds)):  # writing a file: one line per step
                    fh.write(f"{name},{s},{int(kinds[s])},{int(sizes[s])},{float(times[s])!r}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
