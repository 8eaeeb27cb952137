"""The time-to-accuracy figure and table, from the summary `experiments.time_to_accuracy` writes.

- `time_to_accuracy.{png,pdf}`: the time each pipeline needs to reach f/f* <= the plan's
  accuracy against poses, log-log, one line per pipeline through the median over seeds of the
  runs that reached it (filled markers, one per run); a run that did not reach it is an open
  marker at the per-run budget, and a pipeline that refused a size (Shonan above its
  `max_poses`) is named in the note under the axes.
- `time_to_accuracy_traces.{png,pdf}`: f/f* - 1 against elapsed time (start included), one
  panel per size, one line per (pipeline, seed), the accuracy as a dashed line; a trace point at
  f* itself is drawn at the axis floor.
- `time_to_accuracy.csv` and `time_to_accuracy.md`: the table (poses, seed, pipeline, time to
  accuracy or why not, final f/f*, LM iterations, the iteration that reached it, the start's
  seconds, the load average), the markdown with f* per graph and how it was found.

    python -m reports.time_to_accuracy results/time-to-accuracy/summary.json \
        --out results/time-to-accuracy/figures --md experiments/evidence/time_to_accuracy.md
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import statistics
import sys
from pathlib import Path
from typing import Any

from linslam.errors import InputError
from linslam.io.atomic import atomic_write
from reports.style import method_style

#: f/f* - 1 below this is drawn at it (the run that found f* reaches 0)
RATIO_FLOOR = 1e-9
TABLE_COLUMNS = ("poses", "seed", "pipeline", "time_to_accuracy_s", "final_ratio",
                 "iterations", "iterations_to_accuracy", "start_s", "stop", "load_before",
                 "commit")


def load_summary(path: str | Path) -> dict[str, Any]:
    """The summary JSON at `path`; an `InputError` naming the file when it is not one."""
    try:
        summary = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as err:
        raise InputError(f"cannot read the summary: {err.strerror}", source=str(path)) from None
    except ValueError as err:
        raise InputError(f"not JSON: {err}", source=str(path)) from None
    if not isinstance(summary, dict) or not isinstance(summary.get("rows"), list) \
            or not isinstance(summary.get("plan"), dict):
        raise InputError("not a time-to-accuracy summary (no `rows` and `plan`)",
                         source=str(path))
    return summary


def pipelines_of(summary: dict[str, Any]) -> list[str]:
    """The pipelines of the plan that have rows, in plan order (the truth run excluded)."""
    have = {r["pipeline"] for r in summary["rows"]}
    return [p for p in summary["plan"]["pipelines"] if p in have]


def medians(summary: dict[str, Any], pipeline: str) -> list[tuple[int, float]]:
    """(poses, median time to accuracy over the seeds that reached it), by poses."""
    by_size: dict[int, list[float]] = {}
    for r in summary["rows"]:
        if r["pipeline"] == pipeline and r.get("reached"):
            by_size.setdefault(int(r["poses"]), []).append(float(r["time_to_accuracy_s"]))
    return [(n, statistics.median(t)) for n, t in sorted(by_size.items())]


def not_reached(summary: dict[str, Any], pipeline: str) -> list[dict[str, Any]]:
    """The rows of `pipeline` that ran but did not reach the accuracy."""
    return [r for r in summary["rows"] if r["pipeline"] == pipeline and not r.get("reached")
            and r["status"] != "refused"]


def refused(summary: dict[str, Any]) -> list[dict[str, Any]]:
    return [r for r in summary["rows"] if r["status"] == "refused"]


def figures(summary: dict[str, Any], folder: Path) -> list[Path]:
    """Draw both figures into `folder`; the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    from reports.figures import save

    plan = summary["plan"]
    budget = float(plan["budget_s"])
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for pipeline in pipelines_of(summary):
        style = method_style(pipeline)
        line = medians(summary, pipeline)
        if line:
            ax.plot([n for n, _ in line], [t for _, t in line], color=style.color,
                    marker=style.marker, linestyle=style.linestyle, label=pipeline)
        points = [r for r in summary["rows"] if r["pipeline"] == pipeline and r.get("reached")]
        ax.scatter([r["poses"] for r in points], [r["time_to_accuracy_s"] for r in points],
                   color=style.color, marker=style.marker, s=14, zorder=3)
        missed = not_reached(summary, pipeline)
        if missed:
            ax.scatter([r["poses"] for r in missed], [budget] * len(missed),
                       facecolors="none", edgecolors=style.color, marker=style.marker, s=60,
                       zorder=3, label=None if line else f"{pipeline} (not reached)")
    ax.axhline(budget, color="0.6", linewidth=0.8, linestyle=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("map size n [poses]")
    ax.set_ylabel(f"time to f/f* <= {plan['accuracy']:g} [s]")
    ax.set_title(f"Time to accuracy, {plan['kind']}-like graphs")
    notes = [f"open marker at the budget ({budget:g} s, dotted): not reached",
             "(converged above, iteration cap, budget or failed: see the table)"]
    shut = refused(summary)
    if shut:
        by_pipeline: dict[str, set[int]] = {}
        for r in shut:
            by_pipeline.setdefault(r["pipeline"], set()).add(int(r["poses"]))
        sizes = "; ".join(f"{name} at {', '.join(f'{n:,}' for n in sorted(ns))} poses"
                          for name, ns in sorted(by_pipeline.items()))
        notes.append(f"refused: {sizes}")
    ax.text(0.02, 0.9, "\n".join(notes), transform=ax.transAxes, fontsize=6.5, va="top")
    ticks = sorted({int(r["poses"]) for r in summary["rows"]})
    ax.set_xticks(ticks, [f"{n:,}" for n in ticks])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.legend(fontsize=8, loc="lower right")
    paths = save(fig, folder, "time_to_accuracy")
    return paths + traces(summary, folder)


def traces(summary: dict[str, Any], folder: Path) -> list[Path]:
    """f/f* - 1 against elapsed time, one panel per size."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    from reports.figures import save

    plan = summary["plan"]
    sizes = sorted({int(r["poses"]) for r in summary["rows"] if r.get("trace_ratio")})
    cols = min(3, max(1, len(sizes)))
    rows_n = max(1, math.ceil(len(sizes) / cols))
    fig, axes = plt.subplots(rows_n, cols, figsize=(4.2 * cols, 3.4 * rows_n), squeeze=False)
    names = [*pipelines_of(summary), "truth+lm"]
    for ax, n in zip(axes.ravel(), sizes, strict=False):
        for r in summary["rows"]:
            if int(r["poses"]) != n or not r.get("trace_ratio") or r["pipeline"] not in names:
                continue
            style = method_style(r["pipeline"])
            excess = [max(q - 1.0, RATIO_FLOOR) for q in r["trace_ratio"]]
            ax.plot(r["trace_seconds"], excess, color=style.color, marker=style.marker,
                    markersize=3, linewidth=1,
                    linestyle=":" if r["pipeline"] == "truth+lm" else style.linestyle,
                    label=r["pipeline"] if r["seed"] == plan["seeds"][0] else None)
        ax.axhline(plan["accuracy"] - 1.0, color="0.3", linewidth=0.8, linestyle="--")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_title(f"{n:,} poses", fontsize=9)
        ax.set_xlabel("elapsed [s]")
        ax.set_ylabel("f/f* - 1 [-]")
        ax.legend(fontsize=6)
    for ax in axes.ravel()[len(sizes):]:
        ax.set_visible(False)
    return save(fig, folder, "time_to_accuracy_traces")


def _cell(row: dict[str, Any], column: str) -> str:
    value = row.get(column)
    if column == "time_to_accuracy_s" and not row.get("reached"):
        return f"not reached ({row.get('not_reached', row['status'])})"
    if value is None:
        return ""
    if column == "commit":  # the short hash, "+dirty" kept
        head, _, dirty = str(value).partition("+")
        return head[:7] + (f"+{dirty}" if dirty else "")
    if isinstance(value, float):
        return {"final_ratio": f"{value:.7f}", "load_before": f"{value:.2f}"}.get(
            column, f"{value:.6g}")
    return str(value)


def table_rows(summary: dict[str, Any]) -> list[list[str]]:
    return [[_cell(r, c) for c in TABLE_COLUMNS] for r in summary["rows"]]


def table_csv(summary: dict[str, Any]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(TABLE_COLUMNS)
    writer.writerows(table_rows(summary))
    return buf.getvalue()


def markdown(summary: dict[str, Any]) -> str:
    """The evidence note: what was run, f* per graph, the table; every figure from `summary`."""
    plan = summary["plan"]
    env = summary.get("environment", {})
    git = env.get("git", {}) if isinstance(env.get("git"), dict) else {}
    loads = [r["load_before"] for r in summary["rows"] if r.get("load_before") is not None]
    lines = [
        "# Time to accuracy (issue 24 item 5)",
        "",
        f"Time each pipeline needs to reach f/f* <= {plan['accuracy']:g} on {plan['kind']}-like "
        f"generated graphs; per-run budget {plan['budget_s']:g} s (start included), LM "
        f"iteration cap {plan['max_iterations']}, BLAS threads {plan['blas_threads']}, one fresh "
        "process per run. Written by `python -m reports.time_to_accuracy` from "
        "`time_to_accuracy.json`.",
        "",
        f"Command: `{summary.get('command', '')}`",
        "",
    ]
    if git:
        lines += [f"Summary written at commit {git.get('commit', '?')}"
                  + (" (uncommitted changes)" if git.get("dirty") else "")
                  + "; each run's own commit is in the table's last column (a resumed plan "
                  "keeps the runs it already has).", ""]
    if loads:
        lines += [f"1-minute load average before the runs: {min(loads):.2f} to "
                  f"{max(loads):.2f} (the machine is shared; times are what it gave).", ""]
    lines += [f"f*: {summary.get('f_star_how', '')}. `truth+lm` is that reference run, not "
              "a pipeline; the figure leaves it out.", "",
              "| poses | seed | edges | f* | from | iteration |", "|---|---|---|---|---|---|"]
    for g in summary.get("graphs", []):
        f_star = "" if g.get("f_star") is None else f"{g['f_star']:.10g}"
        lines.append(f"| {g['poses']} | {g['seed']} | {g.get('edges', '')} | {f_star} | "
                     f"{g.get('run', '')} | {g.get('iteration', '')} |")
    lines += ["", "| " + " | ".join(TABLE_COLUMNS) + " |",
              "|" + "---|" * len(TABLE_COLUMNS)]
    lines += ["| " + " | ".join(cells) + " |" for cells in table_rows(summary)]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("summary", help="summary.json of experiments.time_to_accuracy")
    parser.add_argument("--out", required=True, type=Path, help="folder of figures and table")
    parser.add_argument("--md", type=Path, help="also write the markdown here")
    args = parser.parse_args(argv)
    try:
        summary = load_summary(args.summary)
        for path in figures(summary, args.out):
            print(path)
        text = markdown(summary)
        for target, content in ((args.out / "time_to_accuracy.csv", table_csv(summary)),
                                (args.out / "time_to_accuracy.md", text),
                                *([(args.md, text)] if args.md else [])):
            with atomic_write(target) as fh:
                fh.write(content)
            print(target)
    except InputError as err:
        print(f"time_to_accuracy: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
