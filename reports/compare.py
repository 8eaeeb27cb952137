"""`linslam report --compare A B -o OUT`: two results folders of one config side by side.

What a change did (two commits, two machines, a config before and after a sweep was added):
for each (part, graph, method) the median over its matched trials of the ratio B/A of each
metric, with the count of matched trials, as `compare.md`, `compare.csv` and `compare.html`.

- Same config: the two folders' `spec.json` name the same experiment and the same variant
  (full or quick). Trials and back-end configs may differ; that is what is compared. Folders
  of different experiments or variants are refused (`InputError`: exit code 2, one line).
- Matching: by trial id, the hash of the trial's definition (experiment, part, variant, timing,
  graph with its options, method with its settings, seed), so a trial matches its own re-run
  whatever the code's resolved defaults are. Trials of one folder only are listed; so are the
  matched trials that failed in one folder and not the other (a failed trial has no ratios).
- A ratio B/A is taken where both values are finite and A > 0; a cell with fewer such pairs
  than matched trials says how many it is over.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from linslam.errors import InputError
from linslam.io.atomic import atomic_write
from reports.data import Results, load_results, one_line
from reports.html import markdown_to_html
from reports.tables import md_cell

METRICS: tuple[tuple[str, str], ...] = (
    ("ate_rmse", "ATE"),
    ("opt_ate_rmse", "ATE vs optimum"),
    ("f_ratio", "f/f*"),
    ("rpe_1", "RPE(1)"),
    ("rpe_10", "RPE(10)"),
    ("time.first_s", "first call"),
    ("time.median_s", "repeat median"),
    ("total_s", "total"),
    ("memory_mb", "memory"),
)
"""(row column, title) of each metric compared."""

KEYS = ("part", "graph", "method")
"""A comparison row per group of these."""


@dataclass(frozen=True)
class Comparison:
    """Two results folders compared."""

    a: Path
    """The first folder (the denominator of every ratio)."""
    b: Path
    """The second folder."""
    experiment: str
    """The config's experiment name."""
    ratios: pd.DataFrame
    """One row per (part, graph, method): `matched` trials, then per metric the median ratio
    B/A (`<metric>`) and the number of trial pairs it is over (`<metric>.n`)."""
    only_a: tuple[str, ...]
    """Trials of A with no trial in B (id and labels)."""
    only_b: tuple[str, ...]
    """Trials of B with no trial in A."""
    status_changed: tuple[str, ...]
    """Matched trials that failed in one folder only (id, labels, status in A -> in B)."""


def config_difference(a: Results, b: Results) -> str | None:
    """Why the two folders are not runs of the same config (None when they are)."""
    name_a, name_b = one_line(a.spec.get("name")), one_line(b.spec.get("name"))
    var_a, var_b = (one_line(a.spec.get("variant")) or "full",
                    one_line(b.spec.get("variant")) or "full")
    if not name_a or not name_b:
        missing = a.folder if not name_a else b.folder
        return f"{missing} has no experiment name in spec.json (run `linslam run` again)"
    if (name_a, var_a) != (name_b, var_b):
        return (f"results of different configs: experiment {name_a!r} ({var_a}) in {a.folder}, "
                f"{name_b!r} ({var_b}) in {b.folder}; --compare needs two runs of one config")
    return None


def _label(row: pd.Series) -> str:
    return (f"`{one_line(row['trial_id'])}` ({one_line(row['part'])}, {one_line(row['graph'])}, "
            f"{one_line(row['method'])}, seed {one_line(row['seed'])})")


def _numeric(rows: pd.DataFrame, col: str) -> pd.Series:
    if col not in rows:
        return pd.Series(np.nan, index=rows.index, dtype="float64")
    return pd.to_numeric(rows[col], errors="coerce").astype("float64")


def compare(a: Results, b: Results) -> Comparison:
    """Match the trials of `a` and `b` by id and take the median ratio B/A of each metric per
    (part, graph, method); an `InputError` for folders of different configs or without a
    trial in common."""
    why = config_difference(a, b)
    if why is not None:
        raise InputError(why)
    rows_a = a.rows.drop_duplicates("trial_id").set_index("trial_id", drop=False)
    rows_b = b.rows.drop_duplicates("trial_id").set_index("trial_id", drop=False)
    common = [t for t in rows_a.index if t in rows_b.index]
    if not common:
        raise InputError(f"no trial of {a.folder} is in {b.folder} (same config, but no trial "
                         "in common: were they run with different seeds, graphs or methods?)")
    only_a = tuple(_label(rows_a.loc[t]) for t in rows_a.index if t not in rows_b.index)
    only_b = tuple(_label(rows_b.loc[t]) for t in rows_b.index if t not in rows_a.index)
    ma, mb = rows_a.loc[common], rows_b.loc[common]
    status_a, status_b = ma["status"].astype(str), mb["status"].astype(str)
    changed = (status_a == "failed") != (status_b == "failed")
    status_changed = tuple(f"{_label(ma.loc[t])}: {status_a[t]} -> {status_b[t]}"
                           for t in ma.index[changed.to_numpy()])
    pairs = ma[list(KEYS)].astype(str).copy()
    for col, _ in METRICS:
        va, vb = _numeric(ma, col), _numeric(mb, col)
        usable = np.isfinite(va) & np.isfinite(vb) & (va > 0)
        pairs[col] = (vb / va).where(usable)
    grouped = pairs.groupby(list(KEYS), sort=False)
    out = grouped.size().rename("matched").reset_index()
    for col, _ in METRICS:
        out[col] = grouped[col].median().to_numpy()
        out[f"{col}.n"] = grouped[col].count().to_numpy()
    return Comparison(a.folder, b.folder, a.name, out, only_a, only_b, status_changed)


def _cell(ratio: float, n: int, matched: int) -> str:
    if n == 0 or not np.isfinite(ratio):
        return "—"
    text = f"{ratio:.3g}"
    return text if n == matched else f"{text} ({n})"


def _listed(title: str, items: tuple[str, ...], limit: int = 50) -> str:
    lines = [f"**{title}** ({len(items)}):", ""] + [f"- {i}" for i in items[:limit]]
    if len(items) > limit:
        lines.append(f"- ... and {len(items) - limit} more")
    return "\n".join(lines)


def comparison_markdown(cmp: Comparison) -> str:
    """The comparison as a Markdown page."""
    shown = [(col, title) for col, title in METRICS if cmp.ratios[f"{col}.n"].sum() > 0]
    header = [*KEYS, "matched", *(f"{title} B/A" for _, title in shown)]
    lines = ["| " + " | ".join(md_cell(h) for h in header) + " |", "|" + "---|" * len(header)]
    for _, r in cmp.ratios.iterrows():
        cells = [md_cell(r[k]) for k in KEYS] + [str(int(r["matched"]))]
        cells += [_cell(float(r[col]), int(r[f"{col}.n"]), int(r["matched"])) for col, _ in shown]
        lines.append("| " + " | ".join(cells) + " |")
    text = [f"# linslam comparison: {md_cell(cmp.experiment)}",
            f"A = `{one_line(cmp.a)}`, B = `{one_line(cmp.b)}`. Each cell is the median over "
            "the matched trials (same trial id: same part, graph, method and seed) of the "
            "ratio B/A: below 1, B is lower (better for errors, times and memory). A ratio is "
            "taken where both values are finite and A's is positive; a number in brackets is "
            "how many trial pairs a cell is over when that is fewer than the matched trials. "
            "Metrics without any such pair are left out; the values are in compare.csv.",
            "\n".join(lines)]
    if cmp.status_changed:
        text.append(_listed("Trials that failed in one folder only", cmp.status_changed))
    if cmp.only_a:
        text.append(_listed("Trials only in A", cmp.only_a))
    if cmp.only_b:
        text.append(_listed("Trials only in B", cmp.only_b))
    return "\n\n".join(text) + "\n"


def write_comparison(cmp: Comparison, out: Path) -> list[Path]:
    """`compare.md`, `compare.csv` (the ratios and their counts) and `compare.html` in `out`;
    returns their paths, compare.md first."""
    out.mkdir(parents=True, exist_ok=True)
    md = comparison_markdown(cmp)
    written = []
    for name, text in (("compare.md", md), ("compare.csv", cmp.ratios.to_csv(index=False)),
                       ("compare.html", markdown_to_html(md, f"linslam comparison: "
                                                         f"{cmp.experiment}"))):
        with atomic_write(out / name) as fh:
            fh.write(text)
        written.append(out / name)
    return written


def compare_folders(a: str | Path, b: str | Path, out: str | Path) -> list[Path]:
    """Read both results folders, compare them and write the comparison into `out`."""
    return write_comparison(compare(load_results(a), load_results(b)), Path(out))
