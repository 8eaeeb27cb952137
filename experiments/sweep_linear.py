"""The linear back-end's knob sweep on generated graphs, and its figures on the real files.

    python -m experiments.sweep_linear sweep [--seeds 0 1 2] [--noise 1 2 4] [--out DIR]
    python -m experiments.sweep_linear real [--data DIR] [--out DIR]

`sweep` runs every combination of `LinearConfig`'s accuracy knobs (axis length, equation
form, edge variance, scale terms, rotation, position refinement) on Manhattan-like and
Intel-like graphs (`datasets.generate`) at several seeds and noise levels (multiples of each
generator's default sigmas), and ranks the combinations by the geometric mean over all graphs
of ATE against the truth (SE(2)-aligned). The equations are solved once per (L, form,
variance) and shared by the knobs of the later steps (`backend.finish_linear`). This is how
`best_preset` was chosen; the real files are never used for it.

`real` measures the presets (and LAGO when registered) on intel.g2o, manhattan.g2o and
city10000.g2o against the GTSAM Levenberg-Marquardt optimum: ATE (SE(2)-aligned), f/f* under
the graph's own information, timings, and the equation build time on each file.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import itertools
import time
from pathlib import Path
from typing import Any, get_args

import numpy as np
from numpy.typing import NDArray

from linslam.cost import graph_cost
from linslam.graph import PoseGraph
from linslam.linear.backend import finish_linear, solve_virtual
from linslam.linear.config import (
    EdgeVariance,
    EquationForm,
    LinearConfig,
    PositionRefinement,
    RotationMethod,
    ScaleTerms,
    best_preset,
    paper_preset,
)
from linslam.linear.equations import build_edge_equations
from linslam.metrics import trajectory_error
from linslam.spanning import spanning_tree_guess

AXIS_LENGTHS = (0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)
FORMS: tuple[EquationForm, ...] = get_args(EquationForm)
VARIANCES: tuple[EdgeVariance, ...] = get_args(EdgeVariance)
SCALES: tuple[ScaleTerms, ...] = get_args(ScaleTerms)
ROTATIONS: tuple[RotationMethod, ...] = get_args(RotationMethod)
REFINEMENTS: tuple[PositionRefinement, ...] = get_args(PositionRefinement)
KNOBS = (
    "axis_length",
    "equation_form",
    "edge_variance",
    "scale_terms",
    "rotation",
    "position_refinement",
)


def gtsam_optimum(
    graph: PoseGraph, start: NDArray[np.float64] | None = None, max_iterations: int = 500
) -> NDArray[np.float64]:
    """GTSAM LM to convergence from `start` (default: the spanning-tree guess), with a prior
    on the anchor pose. Generated graphs start from their truth: from the spanning tree, LM
    stops in a local minimum on some of the noisier ones."""
    import gtsam

    fg = gtsam.NonlinearFactorGraph()
    for e in range(graph.n_edges):  # factor-graph construction: the accepted Python loop
        noise = gtsam.noiseModel.Gaussian.Information(graph.information[e])
        z = gtsam.Pose2(*graph.measurement[e])
        fg.add(gtsam.BetweenFactorPose2(int(graph.i[e]), int(graph.j[e]), z, noise))
    guess = spanning_tree_guess(graph) if start is None else np.asarray(start, dtype=np.float64)
    a = graph.anchor
    fg.add(
        gtsam.PriorFactorPose2(a, gtsam.Pose2(*guess[a]), gtsam.noiseModel.Isotropic.Sigma(3, 1e-6))
    )
    values = gtsam.Values()
    for k, p in enumerate(guess):
        values.insert(k, gtsam.Pose2(*p))
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-12)
    params.setAbsoluteErrorTol(1e-12)
    params.setMaxIterations(max_iterations)
    result = gtsam.LevenbergMarquardtOptimizer(fg, values, params).optimize()
    return np.array(
        [
            [result.atPose2(k).x(), result.atPose2(k).y(), result.atPose2(k).theta()]
            for k in range(graph.n_poses)
        ]
    )


def generated_graphs(
    seeds: list[int], noise: list[float]
) -> list[tuple[str, float, int, PoseGraph]]:
    from datasets.generate import generate

    defaults = {"manhattan": (0.0224, 0.0224), "intel": (0.015, 0.005)}
    out = []
    for kind, (st, sr) in defaults.items():
        for k in noise:
            for seed in seeds:
                g = generate(kind, seed=seed, noise_t=st * k, noise_r=sr * k)
                out.append((kind, k, seed, g))
    return out


def sweep(seeds: list[int], noise: list[float], out: Path | None) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    for kind, k, seed, g in generated_graphs(seeds, noise):
        t0 = time.perf_counter()
        assert g.truth is not None
        opt = gtsam_optimum(g, start=g.truth)
        f_star = graph_cost(g, opt)
        ate_opt = trajectory_error(opt, g.truth).ate_rmse
        for L, form, var in itertools.product(AXIS_LENGTHS, FORMS, VARIANCES):
            base = LinearConfig(axis_length=L, equation_form=form, edge_variance=var)
            stage = solve_virtual(g, base)
            for scale, rot, ref in itertools.product(SCALES, ROTATIONS, REFINEMENTS):
                cfg = dataclasses.replace(
                    base, scale_terms=scale, rotation=rot, position_refinement=ref
                )
                est = finish_linear(g, cfg, stage)
                err = trajectory_error(est.poses, g.truth)
                row = {
                    "kind": kind,
                    "noise": k,
                    "seed": seed,
                    **{f: getattr(cfg, f) for f in KNOBS},
                    "ate": err.ate_rmse,
                    "rot": err.rot_rmse,
                    "ate_opt": ate_opt,
                    "f": est.cost,
                    "f_star": f_star,
                }
                rows.append(row)
        print(
            f"{kind} noise x{k} seed {seed}: n={g.n_poses} f*={f_star:.4g} "
            f"ATE(opt)={ate_opt:.4g} ({time.perf_counter() - t0:.1f} s)",
            flush=True,
        )
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "sweep_linear.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    summarise(rows)
    return rows


def summarise(rows: list[dict[str, Any]], top: int = 15) -> None:
    """Print the combinations ranked by the geometric mean of ATE / ATE(optimum)."""
    by: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        by.setdefault(tuple(r[f] for f in KNOBS), []).append(r)

    def gm(rs: list[dict[str, Any]], kind: str | None = None) -> float:
        v = [r["ate"] / r["ate_opt"] for r in rs if kind is None or r["kind"] == kind]
        return float(np.exp(np.mean(np.log(v))))

    def gm_f(rs: list[dict[str, Any]]) -> float:
        return float(np.exp(np.mean(np.log([r["f"] / r["f_star"] for r in rs]))))

    ranked = sorted(by.items(), key=lambda kv: gm(kv[1]))
    # the choice: among the combinations within 1 % of the best geometric mean (ties on these
    # graphs, whose edges all share one information matrix), the smallest worst case
    near = [kv for kv in ranked if gm(kv[1]) <= 1.01 * gm(ranked[0][1])]
    chosen = min(near, key=lambda kv: max(r["ate"] / r["ate_opt"] for r in kv[1]))
    paper = by[tuple(getattr(paper_preset(), f) for f in KNOBS)]
    print(
        f"\n{len(by)} combinations on {len(paper)} graphs; ATE ratio = ATE / ATE of the GTSAM "
        "optimum (both against the truth), geometric means"
    )
    print("| rank | " + " | ".join(KNOBS) + " | ATE ratio | manhattan | intel | worst | f/f* |")
    print("|" + "---|" * (len(KNOBS) + 6))

    def line(rank: str, key: tuple, rs: list[dict[str, Any]]) -> None:
        cells = " | ".join(str(x) for x in key)
        worst = max(r["ate"] / r["ate_opt"] for r in rs)
        print(
            f"| {rank} | {cells} | {gm(rs):.4g} | {gm(rs, 'manhattan'):.4g} | "
            f"{gm(rs, 'intel'):.4g} | {worst:.4g} | {gm_f(rs):.4g} |"
        )

    for n, (key, rs) in enumerate(ranked[:top]):
        line(str(n + 1), key, rs)
    print(f"{len(near)} combinations within 1 % of the best; chosen (smallest worst case):")
    line("chosen", *chosen)
    best_no_gn = next(kv for kv in ranked if kv[0][-1] != "gauss-newton")
    line("best without GN", *best_no_gn)
    line("paper", tuple(getattr(paper_preset(), f) for f in KNOBS), paper)
    key_best = tuple(getattr(best_preset(), f) for f in KNOBS)
    if key_best in by:
        line("best_preset()", key_best, by[key_best])


def real(data: Path, out: Path | None) -> None:
    from linslam.io import read_graph
    from linslam.methods import available_methods

    methods: dict[str, Any] = {"linear-paper": paper_preset(), "linear-best": best_preset()}
    registry = available_methods()
    rows = []
    for name in ("intel", "manhattan", "city10000"):
        g = read_graph(data / f"{name}.g2o")
        builds = []
        for _ in range(21):
            t = time.perf_counter()
            build_edge_equations(g, 1.0, "paper", 1e-9, "paper")
            builds.append(time.perf_counter() - t)
        t = time.perf_counter()
        opt = gtsam_optimum(g)
        lm_s = time.perf_counter() - t
        f_star = graph_cost(g, opt)
        print(
            f"{name}: n={g.n_poses} m={g.n_edges} f*={f_star:.6g} (LM {lm_s:.1f} s); paper build "
            f"min {1e3 * min(builds):.1f} ms, median {1e3 * np.median(builds):.1f} ms",
            flush=True,
        )
        runs = list(methods.items()) + [(m, None) for m in ("lago",) if m in registry]
        for label, cfg in runs:
            if cfg is None:
                est = registry[label].solve(g, registry[label].config())
            else:
                from linslam.linear.backend import solve_linear

                est = solve_linear(g, cfg, method=label)
            err = trajectory_error(est.poses, opt)
            f = graph_cost(g, est.poses)
            rows.append(
                {
                    "graph": name,
                    "method": label,
                    "ate": err.ate_rmse,
                    "ate_max": err.ate_max,
                    "rot": err.rot_rmse,
                    "f": f,
                    "f_ratio": f / f_star,
                    "setup_s": est.setup_s,
                    "solve_s": est.solve_s,
                    "rho": est.diagnostics.get("rho", float("nan")),
                }
            )
    print(
        "\n| graph | method | ATE vs optimum (m) | max (m) | rot RMSE (rad) | f | f/f* | "
        "setup s | solve s | rho |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['graph']} | {r['method']} | {r['ate']:.4g} | {r['ate_max']:.4g} | "
            f"{r['rot']:.3g} | {r['f']:.6g} | {r['f_ratio']:.4g} | {r['setup_s']:.3f} | "
            f"{r['solve_s']:.3f} | {r['rho']:.4g} |"
        )
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "real_linear.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="mode", required=True)
    s = sub.add_parser("sweep", help="sweep the knobs on generated graphs")
    s.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    s.add_argument("--noise", type=float, nargs="+", default=[1.0, 2.0, 4.0])
    s.add_argument("--out", type=Path, default=None)
    r = sub.add_parser("real", help="the presets on the real data sets")
    r.add_argument(
        "--data", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "datasets"
    )
    r.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    if args.mode == "sweep":
        sweep(args.seeds, args.noise, args.out)
    else:
        real(args.data, args.out)


if __name__ == "__main__":
    main()
