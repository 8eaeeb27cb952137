"""Figures as PNG and PDF (matplotlib's Agg backend, never a display).

Every function takes tidy rows (or arrays), draws one figure with labelled axes (units in
brackets; "[-]" only for unitless ratios), the fixed per-method styles of `reports.style`, and
returns the PNG and PDF paths it wrote atomically (`save`: the PDF is vector, for LaTeX).
Rules every figure keeps (tests/reports/test_figure_rules.py checks them):

- per-seed values are boxes with every trial as a point (`distributions`), never bars of a
  statistic; the statistic is named in the figure;
- a log axis only where the values span `LOG_SPAN` or more (`spans_decades`);
- a curve has strictly increasing x; a sweep with a single x value is drawn as a strip per
  method, not as a line;
- trajectories are small multiples, one panel per method, the reference in grey and the
  estimate coloured by its per-pose error on one shared colour bar (evo's convention);
- titles say what is shown, never a claim's number.

Spread bars of curves are the inter-quartile range around the median unless a caption says
otherwise.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.cm import ScalarMappable  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.colors import LogNorm, Normalize  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from linslam.io.atomic import atomic_write  # noqa: E402
from linslam.types import FloatArray  # noqa: E402
from reports.style import StyleBook, method_style  # noqa: E402


def save(fig: Figure, folder: Path, name: str) -> list[Path]:
    """Write `name.png` (150 dpi) and `name.pdf`; closes the figure."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    if fig.get_layout_engine() is None:  # figures drawn with a layout engine keep theirs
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


LOG_SPAN = 100.0
"""Largest over smallest value from which an axis is logarithmic (two decades)."""

BOX_NOTE = "box: median and inter-quartile range; whiskers: furthest trial within 1.5 IQR"
"""What the boxes of `distributions` show (its legend says it)."""

ERROR_LABEL = "position error after alignment [m]"
"""The per-pose error of `trajectory_panels` and `ate_over_trajectory`."""


def spans_decades(values: Sequence[float] | FloatArray | pd.Series, span: float = LOG_SPAN
                  ) -> bool:
    """Whether a log axis suits `values`: all finite ones positive, the largest at least
    `span` times the smallest."""
    v = pd.to_numeric(pd.Series(np.ravel(np.asarray(values))), errors="coerce").to_numpy(
        dtype=float)
    v = v[np.isfinite(v)]
    if len(v) < 2 or (v <= 0).any():
        return False
    return bool(v.max() / v.min() >= span)


def distinct_points(rows: pd.DataFrame, columns: Sequence[str]) -> int:
    """How many different finite points the rows' `columns` hold (a scatter of one point, or
    of one point many times over, is better a table row)."""
    if not set(columns) <= set(rows.columns):
        return 0
    points = rows[list(columns)].apply(pd.to_numeric, errors="coerce").dropna()
    return len(points.drop_duplicates())


def distributions(
    rows: pd.DataFrame, y: str, ylabel: str, folder: Path, name: str, title: str = "",
    series: str = "method", panels: str | None = "graph", style_key: str = "method_base",
    log: bool | None = None,
) -> list[Path]:
    """Each trial's `y` per value of `series` as a box (median, inter-quartile range,
    whiskers to the furthest trial within 1.5 IQR) with every trial drawn as a point, one
    panel per value of `panels` (None: one panel) on a shared y axis; logarithmic when `log`,
    or (None) when the values span `LOG_SPAN`."""
    values = pd.to_numeric(rows[y], errors="coerce") if y in rows else pd.Series(dtype=float)
    data = rows.assign(_y=values)
    data = data[np.isfinite(data["_y"].to_numpy(dtype=float))]
    if panels is not None and panels in data and len(data):
        groups = [(str(k), g) for k, g in data.groupby(panels, sort=False)]
    else:
        groups = [("", data)]
    labels = list(dict.fromkeys(map(str, data[series]))) if series in data else []
    logy = spans_decades(data["_y"]) if log is None else log
    width = max(2.6, 0.5 * len(labels) + 1.2)
    fig, axes = plt.subplots(1, len(groups), figsize=(min(max(width * len(groups) + 0.8, 5.0),
                                                          14.0), 4.6),
                             sharey=True, squeeze=False)
    rng = np.random.default_rng(0)  # the jitter of the points, the same in every build
    book = StyleBook()
    for col, (ax, (panel, g)) in enumerate(zip(axes[0], groups, strict=True)):
        for k, label in enumerate(labels):
            sel = g[g[series].astype(str) == label]
            vals = sel["_y"].to_numpy(dtype=float)
            if len(vals) == 0:
                continue
            st = book(label, str(sel[style_key].iloc[0]) if style_key in sel else label)
            line = {"color": st.color}
            ax.boxplot(vals, positions=[k], widths=0.55, showfliers=False, manage_ticks=False,
                       medianprops={"color": st.color, "linewidth": 2.0}, boxprops=line,
                       whiskerprops=line, capprops=line)
            jitter = rng.uniform(-0.14, 0.14, len(vals)) if len(vals) > 1 else np.zeros(1)
            ax.scatter(k + jitter, vals, color=st.color, marker=st.marker, s=24, alpha=0.85,
                       zorder=3)
        ax.set_xticks(range(len(labels)), labels, rotation=30 if len(labels) > 2 else 0,
                      ha="right" if len(labels) > 2 else "center", fontsize=8)
        ax.set_xlim(-0.6, max(len(labels), 1) - 0.4)
        if panel and len(groups) > 1:  # one panel: the figure's title names what it holds
            ax.set_title(panel, fontsize=9)
        if col == 0:
            ax.set_ylabel(ylabel)
        if logy:
            ax.set_yscale("log")
        ax.grid(True, axis="y", which="major", alpha=0.3)
    handles = [Line2D([], [], color="0.3", linewidth=2.0, label="median"),
               Patch(facecolor="white", edgecolor="0.3", label="inter-quartile range"),
               Line2D([], [], color="0.3", marker="o", linestyle="", markersize=4,
                      label="one trial (seed)")]
    axes[0][0].legend(handles=handles, fontsize=7, loc="best", title=None)
    if title:
        suptitle(fig, title)
    return save(fig, folder, name)


def suptitle(fig: Figure, title: str, fontsize: float = 10.0) -> None:
    """The figure's title, wrapped to the figure's width (a character of `fontsize` points
    taken as 0.55 em wide)."""
    fig.suptitle(_wrapped(title, fig.get_figwidth(), fontsize), fontsize=fontsize)


def _wrapped(text: str, inches: float, fontsize: float) -> str:
    return "\n".join(textwrap.wrap(text, max(int(inches * 72 / (0.55 * fontsize)), 20)))


def _strictly_increasing(x: FloatArray, what: str) -> None:
    if len(x) > 1 and not bool(np.all(np.diff(x) > 0)):
        raise ValueError(f"{what}: x must be strictly increasing, got {np.asarray(x).tolist()}")


def metric_vs_parameter(
    rows: pd.DataFrame, x: str, y: str, series: str, xlabel: str, ylabel: str,
    folder: Path, name: str, title: str = "", logx: bool = False, logy: bool = False,
    style_key: str = "method_base", statistic: str = "median",
    references: pd.DataFrame | None = None, symlogx: bool = False,
) -> list[Path]:
    """Median of `y` against `x`, one line per value of `series`, IQR error bars
    (`statistic="mean"`: the mean with standard-error bars, e.g. for shares of 0/1 outcomes).

    `logy` is honoured only where the values span `LOG_SPAN`. Rows with a single value of `x`
    are no curve: they are drawn by `distributions`, one box per series (the references
    beside them), the value of `x` in the title."""
    xs_all = pd.to_numeric(rows[x], errors="coerce").dropna().unique()
    if len(xs_all) == 1:
        what = xlabel.split(" [")[0]
        unit = xlabel.split(" [", 1)[1].rstrip("]") if " [" in xlabel else ""
        shown = f"{what} {float(xs_all[0]):g}" + (f" {unit}" if unit not in ("", "-") else "")
        both = rows if references is None else pd.concat([rows, references])
        head = title or f"{ylabel.split(' [')[0]} per method"
        return distributions(both, y, ylabel, folder, name, title=f"{head} at {shown}",
                             series=series, panels=None, style_key=style_key,
                             log=None if logy else False)
    logy = logy and spans_decades(pd.to_numeric(rows[y], errors="coerce"))
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    book = StyleBook()
    for label, group in rows.groupby(series, sort=False):
        base = str(group[style_key].iloc[0]) if style_key in group else str(label)
        st = book(str(label), base)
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
    slope of log y on log n over the medians); returns the paths and the slopes. Rows of a
    single map size are no curve: `distributions` draws them (no slopes)."""
    sizes = pd.to_numeric(rows["poses"], errors="coerce").dropna().unique()
    if len(sizes) == 1:
        head = title or f"{ylabel.split(' [')[0]} per method"
        paths = distributions(rows, y, ylabel, folder, name, series=series, panels=None,
                              title=f"{head} at {int(sizes[0]):,} poses")
        return paths, {}
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    slopes: dict[str, float] = {}
    book = StyleBook()
    for label, group in rows.groupby(series, sort=False):
        st = book(str(label), str(group["method_base"].iloc[0]))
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
    _finish(ax, "map size n [poses]", ylabel, title, True, True)
    return save(fig, folder, name), slopes


def fit_slope(x: FloatArray, y: FloatArray) -> float:
    """Least-squares slope of log y against log x (NaN with fewer than two points)."""
    ok = (x > 0) & (y > 0) & np.isfinite(x) & np.isfinite(y)
    if np.count_nonzero(ok) < 2 or len(np.unique(x[ok])) < 2:
        return float("nan")
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])


def trajectories(
    truth: FloatArray, estimates: dict[str, tuple[str, FloatArray]], folder: Path, name: str,
    title: str = "", reference_label: str = "truth",
) -> list[Path]:
    """`trajectory_panels`: the truth (or `reference_label`) and each estimate (already
    aligned); `estimates` maps a label to (method base name, poses)."""
    return trajectory_panels(truth, estimates, folder, name, title, reference_label)


def pose_errors(reference: FloatArray, poses: FloatArray) -> FloatArray:
    """Per-pose position error [m] of (aligned) poses against the reference's."""
    return np.hypot(poses[:, 0] - reference[:, 0], poses[:, 1] - reference[:, 1])


def trajectory_panels(
    reference: FloatArray, estimates: Mapping[str, tuple[str, FloatArray]], folder: Path,
    name: str, title: str = "", reference_label: str = "truth", columns: int = 3,
) -> list[Path]:
    """Small multiples, one panel per estimate (label -> (method base name, poses), already
    aligned to `reference`): the reference in grey, the estimate coloured by its per-pose
    position error on one colour bar shared by every panel (evo's convention); each panel's
    title gives its label and ATE (the RMSE of those errors)."""
    labels = list(estimates)
    errors = {lab: pose_errors(reference, estimates[lab][1]) for lab in labels}
    n = max(1, len(labels))
    ncols = min(columns, n)
    nrows = math.ceil(n / ncols)
    everything = np.vstack([reference[:, :2]] + [estimates[lab][1][:, :2] for lab in labels])
    everything = everything[np.isfinite(everything).all(axis=1)]
    low, high = everything.min(axis=0), everything.max(axis=0)
    pad = 0.04 * float(max(high - low)) + 1e-9
    aspect = float(np.clip((high[1] - low[1] + 2 * pad) / (high[0] - low[0] + 2 * pad), 0.4, 2.0))
    fig, axes = plt.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False,
                             figsize=(3.6 * ncols + 1.2, (3.6 * aspect + 0.7) * nrows + 0.5),
                             layout="constrained")
    norm, clipped = _error_scale([e[np.isfinite(e)] for e in errors.values()])
    cmap = plt.get_cmap("viridis")
    for k, ax in enumerate(axes.ravel()):
        if k >= len(labels):
            ax.set_visible(False)
            continue
        label = labels[k]
        poses, err = estimates[label][1], errors[label]
        ax.plot(reference[:, 0], reference[:, 1], color="0.55", linewidth=2.0, alpha=0.6,
                label=reference_label)
        points = poses[:, :2]
        segments = np.stack([points[:-1], points[1:]], axis=1)
        lines = LineCollection(list(segments), cmap=cmap, norm=norm, linewidths=1.0)
        lines.set_array(0.5 * (err[:-1] + err[1:]))
        ax.add_collection(lines)
        ate = float(np.sqrt(np.nanmean(err * err))) if len(err) else float("nan")
        ax.set_title(f"{label} (ATE {ate:.3g} m)", fontsize=9)
        ax.set_xlim(low[0] - pad, high[0] + pad)
        ax.set_ylim(low[1] - pad, high[1] + pad)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, alpha=0.25)
        if k % ncols == 0:
            ax.set_ylabel("y [m]")
        if k + ncols >= len(labels):  # no panel below it
            ax.set_xlabel("x [m]")
            ax.xaxis.set_tick_params(labelbottom=True)
        if k == 0:
            ax.legend(fontsize=7, loc="best")
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=axes.ravel().tolist(),
                 label=ERROR_LABEL, shrink=0.9,
                 extend=("both" if isinstance(norm, LogNorm) else "max") if clipped else "neither")
    if title:
        suptitle(fig, title)
    return save(fig, folder, name)


def _error_scale(errors: Sequence[FloatArray]) -> tuple[Normalize, bool]:
    """The colour scale of per-pose errors: linear from 0 to their 99th percentile, or
    logarithmic from the 1st percentile when the errors span `LOG_SPAN` (a map that failed
    beside ones that did not); and whether errors lie above its top."""
    pooled = np.concatenate([*errors, np.zeros(0)])
    if len(pooled) == 0:
        return Normalize(0.0, 1.0), False
    top = float(np.percentile(pooled, 99))
    top = top if top > 0 else 1.0
    bottom = float(np.percentile(pooled, 1))
    clipped = bool(pooled.max() > top)
    if bottom > 0 and top / bottom >= LOG_SPAN:
        return LogNorm(bottom, top), clipped
    return Normalize(0.0, top), clipped


def ate_over_trajectory(
    pose_index: FloatArray, errors: Mapping[str, FloatArray | tuple[str, FloatArray]],
    folder: Path, name: str, title: str = "", xlabel: str = "pose index [poses]",
    ylabel: str = ERROR_LABEL, log: bool | None = None, per_axis: int = 4,
) -> list[Path]:
    """Each method's per-pose error against the pose index (strictly increasing), one line per
    label (`errors`: label -> errors, or label -> (method base name, errors) to style it by its
    base); up to `per_axis` labels share one axis, more get one panel each on a shared y axis.
    The y axis is logarithmic when `log`, or (None) when the errors span `LOG_SPAN`."""
    index = np.asarray(pose_index, dtype=float)
    _strictly_increasing(index, "ate_over_trajectory")
    series: dict[str, tuple[str, FloatArray]] = {}
    for label, value in errors.items():
        base, err = value if isinstance(value, tuple) else (label, value)
        err = np.asarray(err, dtype=float)
        if err.shape != index.shape:
            raise ValueError(f"ate_over_trajectory: {label} has {err.shape[0]} errors for "
                             f"{index.shape[0]} poses")
        series[label] = (base, err)
    logy = spans_decades(np.concatenate([e for _, e in series.values()] or [np.zeros(0)])) \
        if log is None else log
    panels = 1 if len(series) <= per_axis else len(series)
    fig, axes = plt.subplots(panels, 1, figsize=(7.0, 3.6 if panels == 1 else 1.5 * panels + 1),
                             sharex=True, sharey=True, squeeze=False)
    every = max(1, len(index) // 12)
    book = StyleBook()
    for k, (label, (base, err)) in enumerate(series.items()):
        ax = axes[k if panels > 1 else 0][0]
        st = book(label, base)
        ax.plot(index, err, color=st.color, linestyle=st.linestyle, linewidth=0.9,
                marker=st.marker, markevery=every, markersize=4, label=label)
    for k, ax in enumerate(axes[:, 0]):
        _finish(ax, xlabel if k == panels - 1 else "", ylabel, "", False, logy)
    if title:
        suptitle(fig, title)
    return save(fig, folder, name)


def precision_recall(
    rows: pd.DataFrame, folder: Path, name: str, title: str = "", series: str = "method",
) -> list[Path]:
    """Each trial's (recall, precision) of its rejected edges, one marker per method."""
    fig, ax = plt.subplots(figsize=(5.6, 4.6))
    book = StyleBook()
    for label, group in rows.groupby(series, sort=False):
        st = book(str(label), str(group["method_base"].iloc[0]))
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


@dataclass(frozen=True)
class Band:
    """A curve with its spread: at each x a centre and a low and high value."""

    base: str
    """Method base name (its style)."""
    x: FloatArray
    """Strictly increasing x."""
    centre: FloatArray
    """The statistic drawn as the line (e.g. the median over seeds)."""
    low: FloatArray
    """Bottom of the band (e.g. the first quartile over seeds)."""
    high: FloatArray
    """Top of the band (e.g. the third quartile over seeds)."""


def banded_panels(
    panels: Mapping[str, Mapping[str, Band]], xlabel: str, ylabel: str, folder: Path,
    name: str, title: str = "", log: bool | None = None,
    spread: str = "inter-quartile range over seeds",
) -> list[Path]:
    """One panel per key of `panels` (e.g. per graph) on a shared y axis, each with one curve
    per label and its band (`spread` names it in the legend); a curve of one x is a point with
    its spread, not a line. The y axis is logarithmic when `log`, or (None) when the centres
    span `LOG_SPAN`."""
    for panel, curves in panels.items():
        for label, b in curves.items():
            _strictly_increasing(np.asarray(b.x, dtype=float), f"{panel}/{label}")
    centres = [np.asarray(b.centre, dtype=float) for c in panels.values() for b in c.values()]
    logy = spans_decades(np.concatenate(centres or [np.zeros(0)])) if log is None else log
    n = max(1, len(panels))
    fig, axes = plt.subplots(1, n, figsize=(min(4.6 * n + 0.6, 14.0), 4.2), sharey=True,
                             squeeze=False)
    book = StyleBook()
    for k, (ax, (panel, curves)) in enumerate(zip(axes[0], panels.items(), strict=False)):
        for label, b in curves.items():
            st = book(label, b.base)
            line = st.linestyle if len(b.x) > 1 else ""
            ax.fill_between(b.x, b.low, b.high, color=st.color, alpha=0.15, linewidth=0)
            ax.errorbar(b.x, b.centre, yerr=None if len(b.x) > 1 else
                        [np.subtract(b.centre, b.low), np.subtract(b.high, b.centre)],
                        color=st.color, marker=st.marker, linestyle=line, markersize=4,
                        label=label)
        ax.set_title(panel, fontsize=9)
        _finish(ax, xlabel, ylabel if k == 0 else "", "", False, logy)
        if k > 0 and ax.get_legend() is not None:
            ax.get_legend().remove()
    shown: dict[str, object] = {}
    for ax in axes[0]:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            shown.setdefault(label, handle)
    handles = [*shown.values(), Patch(facecolor="0.6", alpha=0.3, label=f"band: {spread}")]
    axes[0][0].legend(handles=handles, labels=[*shown, f"band: {spread}"], fontsize=7,
                      loc="best")
    if title:
        suptitle(fig, title)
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
        width = float(getattr(ax.figure, "get_figwidth", lambda: 6.4)())  # a subfigure: 6.4
        ax.set_title(_wrapped(title, width * 0.9, 10.0), fontsize=10)
    if logx:
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    ax.grid(True, which="major", alpha=0.3)
    handles, _ = ax.get_legend_handles_labels()
    if handles:
        ax.legend(fontsize=7, loc="best", ncol=1 if len(handles) <= 6 else 2)
