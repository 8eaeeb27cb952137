"""Re-choose linear-best: f/f* against the best-known optimum and ATE, generated and real graphs.

`python -m experiments.choose_linear_best` runs the grid of `best_preset()`'s docstring
(axis_length x edge_variance x refinement: `REFINEMENTS`) on 8 generated graphs (manhattan
and intel-like, seeds 0-1, noise spread 1 and 4) and the three real files, prints one line
per combination and writes experiments/results/choose_linear_best.json. Times are taken by
`python -m experiments.bench --variants`, not here.
"""

from __future__ import annotations

import itertools
import json
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from datasets.generate import generate
from datasets.registry import data_dir
from linslam.cost import graph_cost
from linslam.graph import PoseGraph
from linslam.io import read_graph
from linslam.io.atomic import atomic_write
from linslam.linear.backend import solve_linear
from linslam.linear.config import LinearConfig
from linslam.metrics import trajectory_error
from linslam.optimum import best_known_optimum

REAL = ("intel", "manhattan", "city10000")
OUT = "experiments/results/choose_linear_best.json"


def graphs() -> list[tuple[str, PoseGraph]]:
    out = [(f"{kind}-s{seed}-spread{spread:g}", generate(kind, seed=seed, noise_spread=spread))
           for kind in ("manhattan", "intel") for seed in (0, 1) for spread in (1.0, 4.0)]
    return out + [(k, read_graph(data_dir() / f"{k}.g2o")) for k in REAL]


def geomean(x: list[float]) -> float:
    return float(np.exp(np.mean(np.log(x))))


#: refinement labels: "linear"; gnK: K exact Gauss-Newton steps; pcgK: K truncated steps of
#: `gauss_newton_cg_iterations` (10) CG iterations with the block preconditioner; reuseK: one
#: exact step, then K - 1 steps of CG preconditioned by its factor (`linslam.linear.truncated`);
#: "@C" sets the CG iterations (reuse2@5); "+pos" adds the final position solve after pose
#: steps; a trailing "r" makes them rotation steps (`gauss_newton_update = "rotation"`, the
#: positions solved at each step's headings); "+hs" first solves the headings from the rotation
#: measurements in the recovered rotations' basin (`heading_solve`)
REFINEMENTS = ("linear", "gn1", "gn2", "pcg1", "pcg2", "reuse2@5", "gn1+pos", "gn2+pos",
               "pcg1+pos", "pcg2+pos", "gn1r", "gn2r", "pcg1r", "pcg2r", "linear+hs",
               "gn1r+hs", "gn2r+hs", "pcg1r+hs")

SOLVERS = {"gn": "direct", "pcg": "pcg", "reuse": "reuse"}


def config_of(L: float, variance: str, refinement: str) -> LinearConfig:
    refinement, hs, _ = refinement.partition("+hs")
    steps, final, _ = refinement.partition("+pos")
    rotation = steps.endswith("r") and refinement != "linear"
    label, _, cg = steps.removesuffix("r").partition("@") if rotation else steps.partition("@")
    kind = label.rstrip("0123456789")
    return LinearConfig(
        axis_length=L, equation_form="division_free", edge_variance=variance,  # type: ignore[arg-type]
        position_refinement="linear" if refinement == "linear" else "gauss-newton",
        gauss_newton_steps=1 if refinement == "linear" else int(label[len(kind):]),
        gauss_newton_solver=SOLVERS.get(kind, "direct"),  # type: ignore[arg-type]
        gauss_newton_cg_iterations=int(cg) if cg else 10,
        final_position_solve=bool(final),
        gauss_newton_update="rotation" if rotation else "pose",
        heading_solve=bool(hs),
    )


def main() -> None:
    rows: list[dict[str, Any]] = []
    with threadpool_limits(1):
        named = graphs()
        optima = {name: best_known_optimum(g) for name, g in named}
        grid = itertools.product([30, 100, 300, 1000], ["paper", "propagated"],
                                 REFINEMENTS)
        for L, variance, refinement in grid:
            row: dict[str, Any] = {"L": L, "var": variance, "ref": refinement}
            for name, g in named:
                est, opt = solve_linear(g, config_of(L, variance, refinement)), optima[name]
                row[name] = {"f_ratio": graph_cost(g, est.poses) / opt.f_star,
                             "ate_opt": trajectory_error(est.poses, opt.poses).ate_rmse}
                if g.truth is not None:
                    row[name]["ate_truth"] = trajectory_error(est.poses, g.truth).ate_rmse
                    row[name]["ate_truth_opt"] = trajectory_error(opt.poses, g.truth).ate_rmse
            generated = [n for n, g in named if g.truth is not None]
            f = [row[n]["f_ratio"] for n in generated]
            a = [row[n]["ate_truth"] / row[n]["ate_truth_opt"] for n in generated]
            row.update(gen_f_geomean=geomean(f), gen_f_max=max(f), gen_ate_geomean=geomean(a),
                       gen_ate_max=max(a))
            rows.append(row)
            real = " ".join(f"{k} {row[k]['f_ratio']:.4f}/{row[k]['ate_opt']:.2g}" for k in REAL)
            print(f"L={L} {variance} {refinement}: generated f/f* {geomean(f):.5f} "
                  f"(max {max(f):.4f}), ATE/ATE* {geomean(a):.4f} (max {max(a):.3f}) | {real}",
                  flush=True)
    with atomic_write(OUT) as fh:
        json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
