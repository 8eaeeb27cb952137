"""Summary statistics of a pose graph, to compare generated graphs with the real data sets.

Odometry edges are those labelled so (or j = i + 1 when unlabelled); everything else counts as a
loop closure. Lengths are those of the measurements (metres), spans are |j - i| in poses.
"""

from __future__ import annotations

import numpy as np

from linslam.graph import EdgeKind, PoseGraph

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


def graph_statistics(graph: PoseGraph) -> dict[str, float]:
    """Flat dict of counts, step lengths, turn fractions and loop-closure length/span quantiles."""
    kinds = graph.kinds()
    odo = kinds == EdgeKind.ODOMETRY
    loop = ~odo
    z = graph.measurement
    step = np.hypot(z[odo, 0], z[odo, 1])
    length = np.hypot(z[loop, 0], z[loop, 1])
    span = np.abs(graph.j[loop] - graph.i[loop])
    out: dict[str, float] = {
        "poses": graph.n_poses,
        "edges": graph.n_edges,
        "odometry": int(odo.sum()),
        "loops": int(loop.sum()),
        "loops_per_pose": float(loop.sum() / graph.n_poses),
        "step_mean": float(step.mean()) if len(step) else float("nan"),
        "step_median": float(np.median(step)) if len(step) else float("nan"),
        "turn_frac": float(np.mean(np.abs(z[odo, 2]) > 0.5)) if len(step) else float("nan"),
        "odo_abs_dtheta_mean": float(np.abs(z[odo, 2]).mean()) if len(step) else float("nan"),
    }
    for q in QUANTILES:
        key = f"q{int(round(q * 100)):02d}"
        out[f"loop_length_{key}"] = float(np.quantile(length, q)) if len(length) else float("nan")
        out[f"loop_span_{key}"] = float(np.quantile(span, q)) if len(span) else float("nan")
    if len(length):
        out["loop_length_max"] = float(length.max())
        out["loop_abs_dtheta_median"] = float(np.median(np.abs(z[loop, 2])))
    later = np.maximum(graph.i[loop], graph.j[loop])
    out["max_loops_per_pose"] = int(np.bincount(later).max()) if len(later) else 0
    return out


#: rows of the comparison table: (key, label, format)
TABLE_ROWS = (
    ("poses", "poses", "{:.0f}"),
    ("edges", "edges", "{:.0f}"),
    ("loops", "loop closures", "{:.0f}"),
    ("loops_per_pose", "loop closures per pose", "{:.3f}"),
    ("step_mean", "mean step (m)", "{:.3f}"),
    ("step_median", "median step (m)", "{:.3f}"),
    ("turn_frac", "odometry steps turning > 0.5 rad", "{:.3f}"),
    ("odo_abs_dtheta_mean", "mean odometry abs(dtheta) (rad)", "{:.3f}"),
    ("loop_length_q25", "loop length q25 (m)", "{:.3f}"),
    ("loop_length_q50", "loop length median (m)", "{:.3f}"),
    ("loop_length_q95", "loop length q95 (m)", "{:.3f}"),
    ("loop_span_q05", "loop span q05 (poses)", "{:.0f}"),
    ("loop_span_q50", "loop span median (poses)", "{:.0f}"),
    ("loop_span_q95", "loop span q95 (poses)", "{:.0f}"),
    ("loop_abs_dtheta_median", "loop abs(dtheta) median (rad)", "{:.3f}"),
    ("max_loops_per_pose", "most closures at one pose", "{:.0f}"),
)


def comparison_table(real: dict[str, float], generated: list[dict[str, float]]) -> str:
    """Markdown table: the real graph, generated seed 0, and the generated mean [min, max]."""
    lines = ["| statistic | real | generated (seed 0) | generated mean [min, max] |",
             "|---|---|---|---|"]
    for key, label, fmt in TABLE_ROWS:
        vals = np.array([g[key] for g in generated])
        spread = f"{fmt.format(vals.mean())} [{fmt.format(vals.min())}, {fmt.format(vals.max())}]"
        lines.append(f"| {label} | {fmt.format(real[key])} | {fmt.format(vals[0])} | {spread} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """`python -m datasets.stats [SEEDS]`: M3500 and Intel against their generators."""
    import sys

    from datasets import registry
    from datasets.intel_like import generate_intel
    from datasets.manhattan import generate_manhattan

    args = sys.argv[1:] if argv is None else argv
    seeds = range(int(args[0]) if args else 20)
    for name, gen in (("manhattan", generate_manhattan), ("intel", generate_intel)):
        real = graph_statistics(registry.load(name))
        generated = [graph_statistics(gen(seed=s)) for s in seeds]
        print(f"\n{name}.g2o vs generated ({len(generated)} seeds)\n")
        print(comparison_table(real, generated))


if __name__ == "__main__":
    main()
