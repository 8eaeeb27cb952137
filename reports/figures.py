"""Figures as PNG and PDF (matplotlib's Agg backend, never a display).

Every function takes tidy rows (or arrays), draws one figure with labelled axes (units in
brackets), a legend and the fixed per-method styles of `reports.style`, and returns the PNG and
PDF paths it wrote atomically. Spread bars are the inter-quartile range around the median
unless a caption says otherwise.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from linslam.io.atomic import atomic_write  # noqa: E402
from linslam.types import FloatArray  # noqa: E402
from reports.style import method_style  # noqa: E402


def save(fig: Figure, folder: Path, name: str) -> list[Path]:
    """Write `name.png` (150 dpi) and `name.pdf`; closes the figure."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    fig.tight_layout()
    for ext in ("png", "pdf"):
        p = folder / f"{name}.{ext}"
        with atomic_write(p, "wb") as fh:
            fig.savefig(fh, format=ext, dpi=150)
        paths.append(p)
    plt.close(fig)
    return paths


def _quartiles(values: pd.Series) -> tuple[float, float, float]:
    v = pd.to_numeric(values, errors="coerce").to_numpy(dtype=float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return (np.nan, np.nan, np.nan)
    q1, q2, q3 = np.percentile(v, [25, 50, 75])
    return float(q1), float(q2), float(q3)


def _mean_se(values: pd.Series) -> tuple[float, float, float]:
    v = pd.to_numeric(values, errors="coerce").to_numpy(dtype=float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return (np.nan, np.nan, np.nan)
    m = float(v.mean())
    se = float(v.std(ddof=1) / np.sqrt(len(v))) if len(v) > 1 else 0.0
    return m - se, m, m + se


def metric_vs_parameter(
    rows: pd.DataFrame, x: str, y: str, series: str, xlabel: str, ylabel: str,
    folder: Path, name: str, title: str = "", logx: bool = False, logy: bool = False,
    style_key: str = "method_base", statistic: str = "median",
    references: pd.DataFrame | None = None, symlogx: bool = False,
) -> list[Path]:
    """Median of `y` against `x`, one line per value of `series`, IQR error bars
    (`statistic="mean"`: the mean with standard-error bars, e.g. for shares of 0/1 outcomes)."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, group in rows.groupby(series, sort=False):
        base = str(group[style_key].iloc[0]) if style_key in group else str(label)
        st = method_style(base)
        xs, med, lo, hi = [], [], [], []
        for xv, g in group.groupby(x, sort=True):
            q1, q2, q3 = _quartiles(g[y]) if statistic == "median" else _mean_se(g[y])
            if np.isfinite(q2):
                xs.append(float(xv))
                med.append(q2)
                lo.append(q2 - q1)
                hi.append(q3 - q2)
        if not xs:
            continue
        ax.errorbar(xs, med, yerr=[lo, hi], label=str(label), color=st.color, marker=st.marker,
                    linestyle=st.linestyle, capsize=3, markersize=5)
    if references is not None:  # methods that do not take the parameter: their median, flat
        for label, group in references.groupby(series, sort=False):
            base = str(group[style_key].iloc[0]) if style_key in group else str(label)
            value = pd.to_numeric(group[y], errors="coerce").median()
            if np.isfinite(value):
                ax.axhline(value, color=method_style(base).color, linestyle="--", linewidth=1,
                           label=f"{label} (not swept)")
    if symlogx:
        ax.set_xscale("symlog", linthresh=10.0)
        top = float(pd.to_numeric(rows[x], errors="coerce").max())
        ax.set_xlim(-1.0, top * 1.6)
    _finish(ax, xlabel, ylabel, title, logx and not symlogx, logy)
    return save(fig, folder, name)


def time_vs_poses(
    rows: pd.DataFrame, y: str, ylabel: str, folder: Path, name: str, title: str = "",
    series: str = "method",
) -> tuple[list[Path], dict[str, float]]:
    """Median `y` against poses on log-log axes with a least-squares slope per method (the
    slope of log y on log n over the medians); returns the paths and the slopes."""
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    slopes: dict[str, float] = {}
    for label, group in rows.groupby(series, sort=False):
        st = method_style(str(group["method_base"].iloc[0]))
        med = group.groupby("poses")[y].median().dropna()
        med = med[med > 0]
        if med.empty:
            continue
        n, t = med.index.to_numpy(dtype=float), med.to_numpy(dtype=float)
        slope = fit_slope(n, t)
        text = f"{label} (slope {slope:.2f})" if np.isfinite(slope) else str(label)
        if np.isfinite(slope):
            slopes[str(label)] = slope
        ax.plot(n, t, color=st.color, marker=st.marker, linestyle=st.linestyle, label=text)
    _finish(ax, "poses n", ylabel, title, True, True)
    return save(fig, folder, name), slopes


def fit_slope(x: FloatArray, y: FloatArray) -> float:
    """Least-squares slope of log y against log x (NaN with fewer than two points)."""
    ok = (x > 0) & (y > 0) & np.isfinite(x) & np.isfinite(y)
    if np.count_nonzero(ok) < 2 or len(np.unique(x[ok])) < 2:
        return float("nan")
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])


def trajectories(
    truth: FloatArray, estimates: dict[str, tuple[str, FloatArray]], folder: Path, name: str,
    title: str = "",
) -> list[Path]:
    """Truth and each estimate's positions (already aligned); `estimates` maps a label to
    (method base name, poses)."""
    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    ax.plot(truth[:, 0], truth[:, 1], color="black", linewidth=2.2, alpha=0.35, label="truth")
    for label, (base, poses) in estimates.items():
        st = method_style(base)
        ax.plot(poses[:, 0], poses[:, 1], color=st.color, linewidth=0.9, linestyle=st.linestyle,
                label=label)
    ax.set_aspect("equal", adjustable="datalim")
    _finish(ax, "x [m]", "y [m]", title, False, False)
    return save(fig, folder, name)


def precision_recall(
    rows: pd.DataFrame, folder: Path, name: str, title: str = "", series: str = "method",
) -> list[Path]:
    """Each trial's (recall, precision) of its rejected edges, one marker per method."""
    fig, ax = plt.subplots(figsize=(5.6, 4.6))
    for label, group in rows.groupby(series, sort=False):
        st = method_style(str(group["method_base"].iloc[0]))
        g = group[["recall", "precision"]].apply(pd.to_numeric, errors="coerce").dropna()
        if g.empty:
            continue
        ax.scatter(g["recall"], g["precision"], color=st.color, marker=st.marker, s=28,
                   alpha=0.75, label=str(label))
    ax.set_xlim(-0.05, 1.05)
    ax.set_ylim(-0.05, 1.05)
    _finish(ax, "recall of injected outliers [-]", "precision of rejections [-]", title,
            False, False)
    return save(fig, folder, name)


def binned_curves(
    curves: dict[str, tuple[str, FloatArray, FloatArray]], xlabel: str, ylabel: str,
    folder: Path, name: str, title: str = "", logy: bool = False,
    variants: dict[str, int] | None = None,
) -> list[Path]:
    """Pre-computed curves: label -> (method base name, x, y). `variants` numbers curves of
    one method (0: the method's own style; 1, 2, ...: dotted / dash-dotted, hollow markers)."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, (base, xs, ys) in curves.items():
        st = method_style(base)
        k = (variants or {}).get(label, 0)
        line = st.linestyle if k == 0 else (":", "-.", "--")[(k - 1) % 3]
        ax.plot(xs, ys, color=st.color, marker=st.marker, linestyle=line, markersize=5,
                markerfacecolor=st.color if k == 0 else "white", label=label)
    _finish(ax, xlabel, ylabel, title, False, logy)
    return save(fig, folder, name)


def grouped_bars(
    table: pd.DataFrame, groups: Sequence[str], bars: Sequence[str], ylabel: str,
    folder: Path, name: str, title: str = "", logy: bool = True,
) -> list[Path]:
    """Bars of `table.loc[group, bar]` (a frame indexed by group with one column per bar
    label; bar labels are method labels, styled by their base name before any '/')."""
    fig, ax = plt.subplots(figsize=(max(6.4, 0.9 * len(groups) * max(1, len(bars)) ** 0.5), 4.2))
    width = 0.8 / max(len(bars), 1)
    xs = np.arange(len(groups))
    shown: list[float] = []
    for k, bar in enumerate(bars):
        st = method_style(bar.split("/")[0])
        vals = [float(table.loc[g, bar]) if bar in table.columns else np.nan for g in groups]
        shown += vals
        ax.bar(xs + (k - (len(bars) - 1) / 2) * width, vals, width, color=st.color, label=bar)
    ax.set_xticks(xs, list(groups), rotation=15 if len(groups) > 4 else 0)
    _finish(ax, "", ylabel, title, False, logy)
    ax.set_ylim(*bar_limits(shown, ax.get_ylim(), logy))
    ax.legend(fontsize=7, loc="upper center", ncol=min(4, max(1, len(bars))))
    return save(fig, folder, name)


def bar_limits(values: Sequence[float], auto: tuple[float, float], logy: bool
               ) -> tuple[float, float]:
    """The y range of a bar chart from matplotlib's `auto` one: headroom for the legend above
    the tallest bar and, on a log axis (where bars have no zero to stand on), the bottom a
    factor 3 below the shortest positive bar, so that it shows as a bar and not a sliver."""
    low, high = auto
    if not logy:
        return low, high * 1.35
    positive = [v for v in values if np.isfinite(v) and v > 0]
    if positive:
        low = min(low, min(positive) / 3.0)
    if not low > 0:  # no positive bar to stand on (a log axis refuses a bottom <= 0)
        low = 0.1
    return low, max(high * 4.0, low * 10.0)


def _finish(ax: plt.Axes, xlabel: str, ylabel: str, title: str, logx: bool, logy: bool) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=10)
    if logx:
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    ax.grid(True, which="major", alpha=0.3)
    handles, _ = ax.get_legend_handles_labels()
    if handles:
        ax.legend(fontsize=7, loc="best", ncol=1 if len(handles) <= 6 else 2)
