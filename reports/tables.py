"""Tables as Markdown, CSV and LaTeX (booktabs), best value per row group in bold.

`aggregate` reduces the trials of each group to a centre and a spread: mean and standard
deviation, or median and inter-quartile range (the statistic is part of the table and stated
in its caption). `Table.write` puts the three renderings side by side in a folder.
`TextTable` is a table whose cells are already text (the benchmark table of
`reports.benchmark`, blocks of rows per data set), with the same three renderings.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd

from linslam.io.atomic import atomic_write

Statistic = Literal["mean", "median"]
Better = Literal["lower", "higher", "none"]


@dataclass(frozen=True)
class Column:
    """One metric column of a table."""

    key: str
    """Column of the results frame."""
    title: str
    """Header, with its unit."""
    better: Better = "lower"
    """Which end is best (bold); "none": never bold."""
    scale: float = 1.0
    """Multiply values by this before printing (e.g. 1000 for s -> ms)."""


@dataclass(frozen=True)
class Table:
    """A finished table: rows of (centre, spread) cells under a caption."""

    name: str
    """File stem (`NAME.md`, `.csv`, `.tex`)."""
    caption: str
    """Caption, stating the statistic and what is bold."""
    keys: tuple[str, ...]
    """The grouping columns shown first."""
    columns: tuple[Column, ...]
    """Metric columns."""
    frame: pd.DataFrame
    """One row per group: the key columns, then `<key>` (centre), `<key>.spread`, `n`."""
    bold_within: tuple[str, ...] = ()
    """Key columns within whose groups the best value is bold (empty: the whole column)."""
    text: dict[str, list[str]] = field(default_factory=dict)
    """Rendered cells per metric (filled by `render_cells`)."""

    def best_mask(self, col: Column) -> pd.Series:
        values = self.frame[col.key].astype(float)
        if col.better == "none" or values.isna().all():
            return pd.Series(False, index=self.frame.index)
        groups = [self.frame[k] for k in self.bold_within] if self.bold_within else None
        if col.better == "lower":
            best = values.groupby(groups).transform("min") if groups else values.min()
        else:
            best = values.groupby(groups).transform("max") if groups else values.max()
        return np.isclose(values, best, rtol=1e-12, atol=0.0) & values.notna()

    def cells(self, col: Column, fmt: str) -> list[str]:
        """`centre ± spread` strings (`fmt` on the scaled values)."""
        out = []
        for c, s in zip(self.frame[col.key], self.frame[f"{col.key}.spread"], strict=True):
            if c is None or not np.isfinite(c):
                out.append("—")
            elif s is None or not np.isfinite(s):
                out.append(_num(c * col.scale, fmt))
            else:
                out.append(f"{_num(c * col.scale, fmt)} ± {_num(s * col.scale, fmt)}")
        return out

    def markdown(self, fmt: str = ".3g") -> str:
        header = list(self.keys) + [c.title for c in self.columns] + ["n"]
        body: list[list[object]] = [self.frame[k].tolist() for k in self.keys]
        for col in self.columns:
            mask = self.best_mask(col).tolist()
            body.append([f"**{t}**" if b else t
                         for t, b in zip(self.cells(col, fmt), mask, strict=True)])
        body.append(self.frame["n"].astype(int).astype(str).tolist())
        lines = ["| " + " | ".join(md_cell(h) for h in header) + " |",
                 "|" + "---|" * len(header)]
        for r in range(len(self.frame)):
            lines.append("| " + " | ".join(md_cell(b[r]) for b in body) + " |")
        return "\n".join(lines) + "\n"

    def latex(self, fmt: str = ".3g") -> str:
        align = "l" * len(self.keys) + "r" * (len(self.columns) + 1)
        header = [_tex(k) for k in self.keys] + [_tex(c.title) for c in self.columns] + ["$n$"]
        lines = [
            r"\begin{table}[t]", r"\centering", rf"\caption{{{_tex(self.caption)}}}",
            rf"\label{{tab:{self.name}}}", rf"\begin{{tabular}}{{{align}}}", r"\toprule",
            " & ".join(header) + r" \\", r"\midrule",
        ]
        body = [[_tex(str(v)) for v in self.frame[k]] for k in self.keys]
        for col in self.columns:
            mask = self.best_mask(col).tolist()
            cells = [t.replace("±", r"$\pm$").replace("—", "--")
                     for t in self.cells(col, fmt)]
            body.append([rf"\textbf{{{t}}}" if b else t for t, b in zip(cells, mask, strict=True)])
        body.append(self.frame["n"].astype(int).astype(str).tolist())
        for r in range(len(self.frame)):
            lines.append(" & ".join(b[r] for b in body) + r" \\")
        lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
        return "\n".join(lines) + "\n"

    def write(self, folder: Path, fmt: str = ".3g") -> list[Path]:
        """`NAME.md` (caption + table), `NAME.csv` (centres, spreads and n) and `NAME.tex`."""
        folder.mkdir(parents=True, exist_ok=True)
        paths = []
        for ext, text in (
            ("md", f"{self.caption}\n\n{self.markdown(fmt)}"),
            ("csv", self.frame.to_csv(index=False)),
            ("tex", self.latex(fmt)),
        ):
            p = folder / f"{self.name}.{ext}"
            with atomic_write(p) as fh:
                fh.write(text)
            paths.append(p)
        return paths


def _num(v: float, fmt: str) -> str:
    return format(float(v), fmt)


def md_cell(value: object) -> str:
    """A value as the text of one Markdown table cell: one line, `|` escaped as `\\|` (what
    `reports.html` reads back), "—" for a missing value."""
    if value is None or (pd.api.types.is_scalar(value) and bool(pd.isna(value))):
        return "—"
    return " ".join(str(value).split()).replace("|", r"\|")


def _tex(s: str) -> str:
    for a, b in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("_", r"\_"),
                 ("#", r"\#"), ("$", r"\$"), ("{", r"\{"), ("}", r"\}"), ("~", r"\~{}"),
                 ("^", r"\^{}"), ("±", r"$\pm$"), ("—", "--"), ("×", r"$\times$"),
                 ("÷", r"$\div$"), ("ρ", r"$\rho$"), ("δ", r"$\delta$")):
        s = s.replace(a, b)
    return s


def centre_spread(values: pd.Series, statistic: Statistic) -> tuple[float, float]:
    """(mean, std) or (median, IQR) of the finite values; NaN when there are none."""
    v = pd.to_numeric(values, errors="coerce").to_numpy(dtype=float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return float("nan"), float("nan")
    if statistic == "mean":
        return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else float("nan")
    q1, q2, q3 = np.percentile(v, [25, 50, 75])
    return float(q2), float(q3 - q1) if len(v) > 1 else float("nan")


def aggregate(
    frame: pd.DataFrame,
    keys: Sequence[str],
    columns: Sequence[Column],
    name: str,
    caption: str,
    statistic: Statistic = "median",
    bold_within: Sequence[str] = (),
) -> Table:
    """One row per group of `keys` (in order of first appearance) over successful trials."""
    ok = frame[frame["status"] != "failed"] if "status" in frame else frame
    rows = []
    for group_key, group in ok.groupby(list(keys), sort=False, dropna=False):
        key_values = group_key if isinstance(group_key, tuple) else (group_key,)
        row: dict[str, object] = dict(zip(keys, key_values, strict=True))
        for col in columns:
            c, s = centre_spread(group[col.key], statistic) if col.key in group else (np.nan,) * 2
            row[col.key], row[f"{col.key}.spread"] = c, s
        row["n"] = len(group)
        rows.append(row)
    result = pd.DataFrame(rows, columns=list(keys) + [x for c in columns
                                                      for x in (c.key, f"{c.key}.spread")] + ["n"])
    what = "mean ± standard deviation" if statistic == "mean" else "median ± inter-quartile range"
    full = f"{caption} Cells: {what} over trials (n per row); best value in bold" + (
        f" within each {', '.join(bold_within)}." if bold_within else " per column.")
    return Table(name, full, tuple(keys), tuple(columns), result, tuple(bold_within))


@dataclass(frozen=True)
class TextTable:
    """A table of finished text cells, in blocks of rows (a `\\midrule` between blocks in
    LaTeX), with the numbers behind it as the CSV."""

    name: str
    """File stem (`NAME.md`, `.csv`, `.tex`)."""
    caption: str
    """Caption: what the cells are, their statistic, what is bold."""
    header: tuple[str, ...]
    """Column titles, with units."""
    cells: tuple[tuple[str, ...], ...]
    """Rows of cell text ("" for a cell left empty, such as a block's repeated key)."""
    frame: pd.DataFrame
    """The values behind the cells, one row per table row (what `NAME.csv` holds)."""
    bold: frozenset[tuple[int, int]] = frozenset()
    """(row, column) of the cells shown in bold."""
    block_starts: tuple[int, ...] = ()
    """Rows that start a new block (other than row 0)."""
    align: str = ""
    """LaTeX column alignment ("l" for every column when empty)."""

    def __post_init__(self) -> None:
        if any(len(r) != len(self.header) for r in self.cells):
            raise ValueError(f"table {self.name}: every row needs {len(self.header)} cells")
        if self.align and len(self.align) != len(self.header):
            raise ValueError(f"table {self.name}: align needs {len(self.header)} letters")

    def markdown(self) -> str:
        lines = ["| " + " | ".join(md_cell(h) for h in self.header) + " |",
                 "|" + "---|" * len(self.header)]
        for r, row in enumerate(self.cells):
            shown = [(f"**{c}**" if (r, k) in self.bold and c else c) for k, c in enumerate(row)]
            lines.append("| " + " | ".join(md_cell(c) for c in shown) + " |")
        return "\n".join(lines) + "\n"

    def latex(self) -> str:
        align = self.align or "l" * len(self.header)
        lines = [
            r"\begin{table}[t]", r"\centering", rf"\caption{{{_tex(self.caption)}}}",
            rf"\label{{tab:{self.name}}}", rf"\begin{{tabular}}{{{align}}}", r"\toprule",
            " & ".join(_tex(h) for h in self.header) + r" \\", r"\midrule",
        ]
        for r, row in enumerate(self.cells):
            if r in self.block_starts and r > 0:
                lines.append(r"\midrule")
            cells = [_tex(c) for c in row]
            lines.append(" & ".join(rf"\textbf{{{c}}}" if (r, k) in self.bold and c else c
                                    for k, c in enumerate(cells)) + r" \\")
        lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
        return "\n".join(lines) + "\n"

    def write(self, folder: Path) -> list[Path]:
        """`NAME.md` (caption + table), `NAME.csv` (the values) and `NAME.tex`."""
        folder.mkdir(parents=True, exist_ok=True)
        paths = []
        for ext, text in (("md", f"{self.caption}\n\n{self.markdown()}"),
                          ("csv", self.frame.to_csv(index=False)), ("tex", self.latex())):
            p = folder / f"{self.name}.{ext}"
            with atomic_write(p) as fh:
                fh.write(text)
            paths.append(p)
        return paths
