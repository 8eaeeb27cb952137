"""The linear back-end's knob sweep on generated graphs, and its figures on the real files.

    python -m experiments.sweep_linear sweep [--seeds 0 1] [--noise 1 4] [--spread 1 4]
        [--axis 1 3 10 30 100 300 1000] [--scale J1+J2] [--rotation svd] [--jobs 2] [--out DIR]
    python -m experiments.sweep_linear summary experiments/results/sweep_linear.csv.gz
    python -m experiments.sweep_linear real [--data DIR] [--out DIR]

`sweep` runs every combination of `LinearConfig`'s accuracy knobs (axis length, equation
form, edge variance, scale terms, rotation, position refinement) on Manhattan-like and
Intel-like graphs (`datasets.generate`) at several seeds, noise levels (multiples of each
generator's default sigmas) and per-edge noise spreads (`noise_spread`: every edge its own
anisotropic, correlated covariance, as real front-ends write; without it all edges share one
information matrix and the edge-variance modes cannot be told apart), and ranks the
combinations by the geometric mean over all graphs of ATE against the truth (SE(2)-aligned).
The equations are solved once per (L, form, variance) and shared by the knobs of the later
steps (`backend.finish_linear`). This is how `best_preset` was chosen; the real files are
never used for it.

`real` measures the presets (and LAGO when registered) on intel.g2o, manhattan.g2o and
city10000.g2o against the GTSAM Levenberg-Marquardt optimum: ATE (SE(2)-aligned), f/f* under
the graph's own information, timings, and the equation build time on each file.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import gzip
import itertools
import time
from pathlib import Path
from typing import Any, get_args

import numpy as np

from datasets.registry import data_dir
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
from linslam.types import FloatArray

AXIS_LENGTHS = (1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0)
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
    graph: PoseGraph, start: FloatArray | None = None, max_iterations: int = 500
) -> FloatArray:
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


#: noise profiles: (sigma_x, sigma_y, sigma_theta) per kind at noise factor 1. "default": each
#: generator's own; "m3500": the sigmas M3500's written information claims (anisotropic, and
#: rotation relatively far more precise than translation).
PROFILES: dict[str, dict[str, tuple[float, float, float]]] = {
    "default": {"manhattan": (0.0224, 0.0224, 0.0224), "intel": (0.015, 0.015, 0.005)},
    "m3500": {"manhattan": (0.15, 0.05, 0.01)},
    "m3500-claimed": {"manhattan": (0.0224, 0.0224, 0.0224)},
}
#: profiles whose written information misstates the noise drawn, as M3500's does (noise of
#: 0.0224 in x, y, theta, information claiming these sigmas; see `datasets.manhattan`)
CLAIMED: dict[str, dict[str, tuple[float, float, float]]] = {
    "m3500-claimed": {"manhattan": (0.15, 0.05, 0.01)},
}


@dataclasses.dataclass(frozen=True)
class Grid:
    """The knob values swept (each combination of them is run on every graph)."""

    axis_lengths: tuple[float, ...] = AXIS_LENGTHS
    forms: tuple[EquationForm, ...] = FORMS
    variances: tuple[EdgeVariance, ...] = VARIANCES
    scales: tuple[ScaleTerms, ...] = SCALES
    rotations: tuple[RotationMethod, ...] = ROTATIONS
    refinements: tuple[PositionRefinement, ...] = REFINEMENTS


Spec = tuple[str, str, float, float, int]


def graph_specs(
    seeds: list[int], noise: list[float], spread: list[float], profiles: list[str] | None = None
) -> list[Spec]:
    """(kind, noise profile, noise factor, spread, seed) of every generated graph."""
    return [
        (kind, profile, k, s, seed)
        for profile in profiles or ["default"]
        for kind in PROFILES[profile]
        for k in noise
        for s in spread
        for seed in seeds
    ]


def sweep_graph(spec: Spec, grid: Grid) -> list[dict[str, Any]]:
    """Every combination of `grid` (plus the paper preset) on one generated graph."""
    from datasets.generate import generate

    kind, profile, k, spread, seed = spec
    sx, sy, sr = PROFILES[profile][kind]
    t0 = time.perf_counter()
    g = generate(
        kind,
        seed=seed,
        noise_t=sx * k,
        noise_t_y=sy * k,
        noise_r=sr * k,
        noise_spread=spread,
    )
    if profile in CLAIMED:
        claimed = np.diag(1.0 / (np.array(CLAIMED[profile][kind]) * k) ** 2)
        g = g.replace(information=np.broadcast_to(claimed, g.information.shape).copy())
    assert g.truth is not None
    opt = gtsam_optimum(g, start=g.truth)
    f_star = graph_cost(g, opt)
    ate_opt = trajectory_error(opt, g.truth).ate_rmse
    configs: dict[tuple[float, EquationForm, EdgeVariance], list[LinearConfig]] = {}
    for L, form, var, scale, rot, ref in itertools.product(
        grid.axis_lengths,
        grid.forms,
        grid.variances,
        grid.scales,
        grid.rotations,
        grid.refinements,
    ):
        cfg = LinearConfig(
            axis_length=L,
            equation_form=form,
            edge_variance=var,
            scale_terms=scale,
            rotation=rot,
            position_refinement=ref,
        )
        configs.setdefault((L, form, var), []).append(cfg)
    paper = paper_preset()
    stage_key = (paper.axis_length, paper.equation_form, paper.edge_variance)
    if paper not in configs.get(stage_key, []):
        configs.setdefault(stage_key, []).append(paper)
    rows: list[dict[str, Any]] = []
    for (L, form, var), cfgs in configs.items():
        stage = solve_virtual(g, LinearConfig(axis_length=L, equation_form=form, edge_variance=var))
        for cfg in cfgs:
            est = finish_linear(g, cfg, stage)
            err = trajectory_error(est.poses, g.truth)
            rows.append(
                {
                    "kind": kind,
                    "profile": profile,
                    "noise": k,
                    "spread": spread,
                    "seed": seed,
                    **{f: getattr(cfg, f) for f in KNOBS},
                    "ate": err.ate_rmse,
                    "rot": err.rot_rmse,
                    "ate_opt": ate_opt,
                    "f": est.cost,
                    "f_star": f_star,
                }
            )
    print(
        f"{kind} {profile} noise x{k} spread {spread} seed {seed}: n={g.n_poses} f*={f_star:.4g} "
        f"ATE(opt)={ate_opt:.4g} ({time.perf_counter() - t0:.1f} s)",
        flush=True,
    )
    return rows


def sweep(
    seeds: list[int],
    noise: list[float],
    out: Path | None,
    spread: list[float] | None = None,
    grid: Grid | None = None,
    jobs: int = 1,
    profiles: list[str] | None = None,
) -> list[dict[str, Any]]:
    grid = grid or Grid()
    specs = graph_specs(seeds, noise, spread or [1.0], profiles)
    rows: list[dict[str, Any]] = []
    if jobs > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(jobs) as pool:
            for part in pool.map(sweep_graph, specs, [grid] * len(specs)):
                rows.extend(part)
    else:
        for spec in specs:
            rows.extend(sweep_graph(spec, grid))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        with gzip.open(out / "sweep_linear.csv.gz", "wt", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    summarise(rows)
    return rows


def load_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of a sweep CSV (plain or gzipped) with numbers parsed back."""
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", newline="") as fh:
        rows: list[dict[str, Any]] = list(csv.DictReader(fh))
    for r in rows:
        for f in ("noise", "spread", "axis_length", "ate", "rot", "ate_opt", "f", "f_star"):
            if f in r:
                r[f] = float(r[f])
        r["seed"] = int(r["seed"])
        r.setdefault("spread", 1.0)
        r.setdefault("profile", "default")
    return rows


def summarise(rows: list[dict[str, Any]], top: int = 15) -> None:
    """Print the combinations ranked by the geometric mean of ATE / ATE(optimum)."""
    by: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        by.setdefault(tuple(r[f] for f in KNOBS), []).append(r)

    def gm(rs: list[dict[str, Any]], kind: str | None = None, spread: str = "") -> float:
        v = [
            r["ate"] / r["ate_opt"]
            for r in rs
            if (kind is None or r["kind"] == kind)
            and (spread == "" or (r.get("spread", 1.0) > 1) == (spread == ">1"))
        ]
        return float(np.exp(np.mean(np.log(v)))) if v else float("nan")

    def gm_f(rs: list[dict[str, Any]]) -> float:
        return float(np.exp(np.mean(np.log([r["f"] / r["f_star"] for r in rs]))))

    ranked = sorted(by.items(), key=lambda kv: gm(kv[1]))
    # the choice: among the combinations within 1 % of the best geometric mean (near-ties),
    # the smallest worst case
    near = [kv for kv in ranked if gm(kv[1]) <= 1.01 * gm(ranked[0][1])]
    chosen = min(near, key=lambda kv: max(r["ate"] / r["ate_opt"] for r in kv[1]))
    paper = by[tuple(getattr(paper_preset(), f) for f in KNOBS)]
    print(
        f"\n{len(by)} combinations on {len(paper)} graphs; ATE ratio = ATE / ATE of the GTSAM "
        "optimum (both against the truth), geometric means"
    )
    print(
        "| rank | " + " | ".join(KNOBS) + " | ATE ratio | manhattan | intel | spread 1 | "
        "spread > 1 | worst | f/f* |"
    )
    print("|" + "---|" * (len(KNOBS) + 8))

    def line(rank: str, key: tuple, rs: list[dict[str, Any]]) -> None:
        cells = " | ".join(str(x) for x in key)
        worst = max(r["ate"] / r["ate_opt"] for r in rs)
        print(
            f"| {rank} | {cells} | {gm(rs):.4g} | {gm(rs, 'manhattan'):.4g} | "
            f"{gm(rs, 'intel'):.4g} | {gm(rs, spread='1'):.4g} | {gm(rs, spread='>1'):.4g} | "
            f"{worst:.4g} | {gm_f(rs):.4g} |"
        )

    for n, (key, rs) in enumerate(ranked[:top]):
        line(str(n + 1), key, rs)
    print(f"{len(near)} combinations within 1 % of the best; chosen (smallest worst case):")
    line("chosen", *chosen)
    best_no_gn = next(kv for kv in ranked if kv[0][-1] != "gauss-newton")
    line("best without GN", *best_no_gn)
    for var in VARIANCES:
        kv = next((kv for kv in ranked if kv[0][2] == var), None)
        if kv is not None:
            line(f"best with edge_variance={var}", *kv)
    for L in sorted({k[0] for k in by}):
        kv = next(kv for kv in ranked if kv[0][0] == L)
        line(f"best with L={L:g}", *kv)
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
    s.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    s.add_argument("--noise", type=float, nargs="+", default=[1.0, 4.0])
    s.add_argument("--spread", type=float, nargs="+", default=[1.0, 4.0])
    s.add_argument("--profiles", nargs="+", choices=list(PROFILES), default=["default"])
    s.add_argument("--axis", type=float, nargs="+", default=list(AXIS_LENGTHS))
    s.add_argument("--forms", nargs="+", choices=FORMS, default=list(FORMS))
    s.add_argument("--variances", nargs="+", choices=VARIANCES, default=list(VARIANCES))
    s.add_argument("--scale", nargs="+", choices=SCALES, default=["J1+J2"])
    s.add_argument("--rotation", nargs="+", choices=ROTATIONS, default=["svd"])
    s.add_argument(
        "--refinements", nargs="+", choices=REFINEMENTS, default=["linear", "gauss-newton"]
    )
    s.add_argument("--jobs", type=int, default=1, help="graphs run in parallel processes")
    s.add_argument("--out", type=Path, default=None)
    m = sub.add_parser("summary", help="rank the combinations of a sweep CSV")
    m.add_argument("csv", type=Path)
    r = sub.add_parser("real", help="the presets on the real data sets")
    r.add_argument(
        "--data", type=Path, default=data_dir()
    )
    r.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    if args.mode == "sweep":
        grid = Grid(
            tuple(args.axis),
            tuple(args.forms),
            tuple(args.variances),
            tuple(args.scale),
            tuple(args.rotation),
            tuple(args.refinements),
        )
        sweep(args.seeds, args.noise, args.out, args.spread, grid, args.jobs, args.profiles)
    elif args.mode == "summary":
        summarise(load_rows(args.csv))
    else:
        real(args.data, args.out)


if __name__ == "__main__":
    main()
