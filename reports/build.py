"""Build a report folder from a results directory written by `linslam run`.

Reads only `results.csv`. For every (graph, method) it gives the median ATE, rotation error,
Sim(2) scale error, cost ratio f/f*, setup and solve time over seeds, the number of trials and
of failures, and each method's median solve time as a ratio to the fastest method on that graph.
Writes `summary.md`, `summary.csv`, `summary.tex`, and `ate.png`/`ate.pdf`, `time.png`/`time.pdf`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from linslam.errors import InputError
from linslam.io.atomic import atomic_write

METRICS = ("ate_rmse", "rot_rmse", "scale_error", "cost_ratio", "setup_s", "solve_s")


def load_results(results_dir: str | Path) -> pd.DataFrame:
    path = Path(results_dir) / "results.csv"
    if not path.exists():
        raise InputError("no results.csv here (run `linslam run` first)", source=str(results_dir))
    try:
        return pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise InputError(f"unreadable results: {' '.join(str(err).split())}",
                         source=str(path)) from None


def summarise(frame: pd.DataFrame) -> pd.DataFrame:
    """Medians per (graph, method) over successful trials, with counts and time ratios."""
    keys = ["graph", "method"]
    failed = frame.assign(failed=frame["status"] == "failed")
    table = failed.groupby(keys, sort=False).agg(
        trials=("status", "size"), failed=("failed", "sum")
    )
    ok = frame[frame["status"] != "failed"]
    table = table.join(ok.groupby(keys, sort=False)[list(METRICS)].median())
    fastest = table.groupby(level="graph")["solve_s"].transform("min")
    table["solve_vs_fastest"] = table["solve_s"] / fastest.replace(0, np.nan)
    return table.reset_index()


def _figure(frame: pd.DataFrame, column: str, ylabel: str, out: Path, log: bool) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = frame[frame["status"] != "failed"]
    graphs = list(dict.fromkeys(ok["graph"]))
    methods = list(dict.fromkeys(ok["method"]))
    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(methods) * len(graphs) ** 0.5), 4))
    width = 0.8 / max(len(methods), 1)
    for k, m in enumerate(methods):
        vals = [ok[(ok.graph == g) & (ok.method == m)][column].median() for g in graphs]
        ax.bar(np.arange(len(graphs)) + k * width, vals, width, label=m)
    ax.set_xticks(np.arange(len(graphs)) + 0.4 - width / 2, graphs)
    ax.set_ylabel(ylabel)
    if log:
        ax.set_yscale("log")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    paths = []
    for ext in ("png", "pdf"):
        p = out / f"{column}.{ext}"
        with atomic_write(p, "wb") as fh:
            fig.savefig(fh, format=ext, dpi=150)
        paths.append(p)
    plt.close(fig)
    return paths


def build_report(results_dir: str | Path, report_dir: str | Path) -> list[Path]:
    """Write the tables and figures; returns the paths written."""
    frame = load_results(results_dir)
    out = Path(report_dir)
    out.mkdir(parents=True, exist_ok=True)
    table = summarise(frame)
    written = []
    for name, text in (
        ("summary.md", table.to_markdown(index=False, floatfmt=".4g")),
        ("summary.csv", table.to_csv(index=False)),
        ("summary.tex", table.to_latex(index=False, float_format="%.4g")),
    ):
        with atomic_write(out / name) as fh:
            fh.write(text if text.endswith("\n") else text + "\n")
        written.append(out / name)
    written += _figure(frame, "ate_rmse", "ATE RMSE [m] (median over seeds)", out, log=True)
    written += _figure(frame, "solve_s", "solve time [s] (median)", out, log=True)
    return written

