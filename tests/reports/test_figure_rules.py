"""The rules every figure of `reports.figures` keeps, checked on every figure function called on
small constructed data: each drawn axis carries a unit in brackets ("[-]" never for a standard
deviation), no title names a claim (C1 ... C5), a log axis only where the values span two
decades, a single x value is no curve, and what each figure draws is its input."""

from __future__ import annotations

import inspect
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection, PathCollection
from matplotlib.figure import Figure

from reports import figures

UNIT = re.compile(r"\[[^\]]+\]")
CLAIM = re.compile(r"\bC[1-5]\b")
STANDARD_DEVIATION = re.compile(r"sigma|standard deviation|\bstd\b|spread", re.I)


def _rows() -> pd.DataFrame:
    """Trials of three methods on two graphs at three sizes, three seeds each."""
    out = []
    for graph in ("manhattan", "intel"):
        for n in (100, 200, 400):
            for k, method in enumerate(("linear-paper", "linear-best", "gtsam-lm")):
                for seed in range(3):
                    out.append({"graph": graph, "method": method, "method_base": method,
                                "seed": seed, "poses": n, "ratio": 0.05 * (1 + n // 200),
                                "time_s": 1e-3 * n * (k + 1) * (1 + 0.1 * seed),
                                "ate_rmse": 0.1 * (k + 1) + 0.01 * seed,
                                "recall": 0.5 + 0.1 * seed, "precision": 1.0 - 0.1 * k})
    return pd.DataFrame(out)


def _reference() -> np.ndarray:
    t = np.linspace(0.0, 2 * np.pi, 40)
    return np.column_stack([10 * np.cos(t), 10 * np.sin(t), t])


def _calls(tmp: Path) -> dict[str, Callable[[], Any]]:
    """One call per figure function, on constructed data."""
    rows = _rows()
    ref = _reference()
    shifted = ref + np.array([3.0, 4.0, 0.0])
    x = np.array([1.0, 2.0, 4.0])
    band = figures.Band("linear-best", x, np.array([0.1, 0.2, 0.3]), np.array([0.05, 0.1, 0.2]),
                        np.array([0.2, 0.3, 0.4]))
    table = rows.pivot_table(index="graph", columns="method", values="ate_rmse",
                             aggfunc="median")
    return {
        "metric_vs_parameter": lambda: figures.metric_vs_parameter(
            rows, "ratio", "ate_rmse", "method", "outlier ratio [-]", "ATE [m]", tmp, "mvp",
            title="ATE against the outlier ratio", logy=True),
        "time_vs_poses": lambda: figures.time_vs_poses(
            rows, "time_s", "median time of the first call [s]", tmp, "tvp",
            title="Median time against map size"),
        "trajectories": lambda: figures.trajectories(
            ref, {"linear-best": ("linear-best", shifted)}, tmp, "traj", title="Estimates"),
        "trajectory_panels": lambda: figures.trajectory_panels(
            ref, {"linear-best": ("linear-best", shifted), "gtsam-lm": ("gtsam-lm", ref)},
            tmp, "panels", title="Estimates against the truth per method"),
        "ate_over_trajectory": lambda: figures.ate_over_trajectory(
            np.arange(40.0), {"linear-best": np.full(40, 5.0), "gtsam-lm": ("gtsam-lm",
                                                                           np.ones(40))},
            tmp, "ate-index", title="Position error along the trajectory"),
        "precision_recall": lambda: figures.precision_recall(
            rows, tmp, "pr", title="Precision and recall of the rejected edges"),
        "binned_curves": lambda: figures.binned_curves(
            {"linear-best": ("linear-best", x, np.array([0.1, 0.2, 0.3]))},
            "graph distance from the anchor [edges]", "|d_est / d_truth - 1| [-]", tmp,
            "binned", title="Scale error against distance"),
        "grouped_bars": lambda: figures.grouped_bars(
            table, ["manhattan", "intel"], list(table.columns), "ATE [m]", tmp, "bars",
            title="Median ATE per graph"),
        "distributions": lambda: figures.distributions(
            rows, "ate_rmse", "ATE against the truth [m]", tmp, "dist",
            title="ATE against the truth per method"),
        "banded_panels": lambda: figures.banded_panels(
            {"manhattan": {"linear-best": band}, "intel": {"linear-best": band}},
            "graph distance from the anchor [edges]", "|d_est / d_truth - 1| [-]", tmp,
            "bands", title="Scale error against distance, per graph"),
    }


def _figure_functions() -> set[str]:
    """The public functions of `reports.figures` that draw a figure (they take a folder and
    a name to save it under)."""
    out = set()
    for name, fn in inspect.getmembers(figures, inspect.isfunction):
        if fn.__module__ == figures.__name__ and not name.startswith("_") and name != "save":
            params = inspect.signature(fn).parameters
            if "folder" in params and "name" in params:
                out.add(name)
    return out


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch) -> list[Figure]:
    """Every figure `figures.save` is given, drawn, before it is saved and closed."""
    seen: list[Figure] = []
    original = figures.save

    def keep(fig: Figure, folder: Path, name: str) -> list[Path]:
        fig.canvas.draw()
        seen.append(fig)
        return original(fig, folder, name)

    monkeypatch.setattr(figures, "save", keep)
    return seen


def _numeric(tick: str) -> bool:
    """Whether a tick label is a number (log axes write theirs as mathtext)."""
    if "mathdefault" in tick:
        return True
    try:
        float(tick.replace("\u2212", "-").replace(",", ""))
    except ValueError:
        return False
    return True


def _label_problem(ax: Axes, which: str) -> str | None:
    """Why the x or y axis of `ax` breaks the unit rule (None when it keeps it)."""
    axis = ax.xaxis if which == "x" else ax.yaxis
    label = axis.get_label().get_text()
    if not label:
        ticks = [t.get_text() for t in (ax.get_xticklabels() if which == "x"
                                         else ax.get_yticklabels()) if t.get_text()]
        if not ticks or not all(map(_numeric, ticks)):
            return None  # nothing shown, or categories (method names) on the axis
        shared = ax.get_shared_x_axes() if which == "x" else ax.get_shared_y_axes()
        siblings = [a.xaxis if which == "x" else a.yaxis for a in shared.get_siblings(ax)]
        if any(UNIT.search(s.get_label().get_text()) for s in siblings):
            return None  # a shared axis labelled on a neighbouring panel
        return f"{which} axis has values but no label"
    if not UNIT.search(label):
        return f"{which} label {label!r} has no unit in brackets"
    if "[-]" in label and STANDARD_DEVIATION.search(label):
        return f"{which} label {label!r}: a standard deviation is not unitless"
    return None


def _titles(fig: Figure) -> list[str]:
    suptitle = fig.get_suptitle() if hasattr(fig, "get_suptitle") else ""
    return [suptitle, *(ax.get_title() for ax in fig.axes)]


def test_every_figure_function_is_checked(tmp_path):
    assert _figure_functions() == set(_calls(tmp_path))


@pytest.mark.parametrize("function", sorted(_figure_functions()))
def test_every_axis_has_a_unit_and_no_title_names_a_claim(function, tmp_path, drawn):
    result = _calls(tmp_path)[function]()
    paths = result[0] if isinstance(result, tuple) else result
    assert {p.suffix for p in paths} == {".png", ".pdf"}
    assert len(drawn) == 1
    fig = drawn[0]
    problems = [p for ax in fig.axes if ax.get_visible()
                for p in (_label_problem(ax, "x"), _label_problem(ax, "y")) if p]
    assert problems == []
    assert [t for t in _titles(fig) if CLAIM.search(t)] == []
    assert any(_titles(fig)), "a figure says what it shows"


def test_the_pdf_beside_the_png_is_vector(tmp_path):
    paths = _calls(tmp_path)["ate_over_trajectory"]()
    png, pdf = sorted(paths, key=lambda p: p.suffix != ".png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = pdf.read_bytes()
    assert data[:5] == b"%PDF-" and b"/Subtype /Image" not in data
    # trajectories too are lines; only the colour bar's gradient is an image (matplotlib's)
    panels = _calls(tmp_path)["trajectory_panels"]()
    assert next(p for p in panels if p.suffix == ".pdf").read_bytes().count(b"/Subtype /Image") == 1


def test_a_log_axis_only_where_the_values_span_two_decades():
    assert figures.spans_decades([1.0, 100.0])
    assert not figures.spans_decades([1.0, 99.0])
    assert not figures.spans_decades([0.0, 1000.0])  # no log axis holds 0
    assert not figures.spans_decades([5.0])


def test_a_requested_log_axis_is_linear_when_the_values_are_close(tmp_path, drawn):
    rows = _rows()
    figures.metric_vs_parameter(rows, "poses", "ate_rmse", "method", "map size n [poses]",
                                "ATE [m]", tmp_path, "close", logy=True)
    assert drawn[0].axes[0].get_yscale() == "linear"
    wide = rows.assign(ate_rmse=rows["ate_rmse"] * 10.0 ** (rows["seed"] * 2))
    figures.metric_vs_parameter(wide, "poses", "ate_rmse", "method", "map size n [poses]",
                                "ATE [m]", tmp_path, "wide", logy=True)
    assert drawn[1].axes[0].get_yscale() == "log"


def test_a_single_x_value_is_a_box_per_method_not_a_line(tmp_path, drawn):
    rows = _rows().assign(ratio=0.1)
    figures.metric_vs_parameter(rows, "ratio", "ate_rmse", "method", "outlier ratio [-]",
                                "ATE [m]", tmp_path, "one-x", title="ATE per method")
    ax = drawn[0].axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["linear-paper", "linear-best",
                                                            "gtsam-lm"]
    assert "outlier ratio 0.1" in drawn[0].get_suptitle()


def test_distributions_draw_every_trial_and_the_median(tmp_path, drawn):
    rows = _rows()
    figures.distributions(rows, "ate_rmse", "ATE [m]", tmp_path, "d", panels="graph")
    fig = drawn[0]
    assert [ax.get_title() for ax in fig.axes] == ["manhattan", "intel"]
    ax = fig.axes[0]
    points = np.concatenate([c.get_offsets()[:, 1] for c in ax.collections
                             if isinstance(c, PathCollection)])
    expected = rows.loc[rows["graph"] == "manhattan", "ate_rmse"].to_numpy()
    assert np.allclose(np.sort(points), np.sort(expected))
    # the thick line of each box is its median
    medians = sorted(float(line.get_ydata()[0]) for line in ax.lines
                     if line.get_linewidth() == 2.0 and len(line.get_ydata()) == 2)
    want = sorted(rows[rows["graph"] == "manhattan"].groupby("method")["ate_rmse"].median())
    assert np.allclose(medians, want)


def test_trajectory_panels_colour_each_estimate_by_its_pose_errors(tmp_path, drawn):
    ref = _reference()
    shifted = ref + np.array([3.0, 4.0, 0.0])  # every pose 5 m off
    figures.trajectory_panels(ref, {"a": ("linear-best", shifted), "b": ("gtsam-lm", ref),
                                    "c": ("lago", shifted)}, tmp_path, "t", columns=2)
    fig = drawn[0]
    panels = [ax for ax in fig.axes if ax.get_visible() and ax.get_title()]
    assert [ax.get_title() for ax in panels] == ["a (ATE 5 m)", "b (ATE 0 m)", "c (ATE 5 m)"]
    for ax, error in zip(panels, (5.0, 0.0, 5.0), strict=True):
        (lines,) = [c for c in ax.collections if isinstance(c, LineCollection)]
        assert np.allclose(lines.get_array(), error)
        grey = [line for line in ax.lines if len(line.get_xdata()) == len(ref)]
        assert np.allclose(grey[0].get_xdata(), ref[:, 0])
    colour_bars = [ax for ax in fig.axes if UNIT.search(ax.get_ylabel())
                   and "error" in ax.get_ylabel()]
    assert len(colour_bars) == 1  # one scale shared by every panel
    assert sum(not ax.get_visible() for ax in fig.axes) == 1  # the fourth cell of the grid


def test_ate_over_trajectory_draws_each_error_against_the_pose_index(tmp_path, drawn):
    index = np.arange(10.0)
    errors = {"linear-best": np.linspace(0.1, 1.0, 10), "gtsam-lm": ("gtsam-lm", np.ones(10))}
    figures.ate_over_trajectory(index, errors, tmp_path, "e")
    ax = drawn[0].axes[0]
    assert [line.get_label() for line in ax.lines] == ["linear-best", "gtsam-lm"]
    assert np.allclose(ax.lines[0].get_ydata(), errors["linear-best"])
    assert ax.get_xlabel() == "pose index [poses]"
    with pytest.raises(ValueError, match="gtsam-lm has 9 errors for 10 poses"):
        figures.ate_over_trajectory(index, {"gtsam-lm": np.ones(9)}, tmp_path, "bad")
    with pytest.raises(ValueError, match="strictly increasing"):
        figures.ate_over_trajectory(index[::-1], {"a": np.ones(10)}, tmp_path, "bad")


def test_banded_panels_refuse_an_x_that_does_not_increase(tmp_path):
    back = figures.Band("linear-best", np.array([1.0, 3.0, 2.0]), np.ones(3), np.ones(3),
                        np.ones(3))
    with pytest.raises(ValueError, match="intel/linear-best: x must be strictly increasing"):
        figures.banded_panels({"intel": {"linear-best": back}}, "hops [edges]", "e [-]",
                              tmp_path, "b")


def test_distinct_points_counts_different_points_only():
    rows = pd.DataFrame({"recall": [1.0, 1.0, np.nan, 0.5], "precision": [1.0, 1.0, 1.0, 1.0]})
    assert figures.distinct_points(rows, ("recall", "precision")) == 2
    assert figures.distinct_points(rows.iloc[:2], ("recall", "precision")) == 1
    assert figures.distinct_points(rows, ("recall", "missing")) == 0


def test_two_settings_of_one_method_never_share_colour_and_marker(tmp_path, drawn):
    index = np.arange(10.0)
    errors = {"lago/diagonal=marginal": ("lago", np.ones(10)),
              "lago/diagonal=conditional": ("lago", 2.0 * np.ones(10)),
              "lago+lm/initial=lago": ("lago+lm", 3.0 * np.ones(10)),
              "lago+lm/initial=lago-conditional": ("lago+lm", 4.0 * np.ones(10))}
    figures.ate_over_trajectory(index, errors, tmp_path, "same-base")
    pairs = [(line.get_color(), line.get_marker()) for line in drawn[0].axes[0].lines]
    assert len(pairs) == 4 and len(set(pairs)) == 4
    labels = ["lago/diagonal=marginal"] * 2 + ["lago/diagonal=conditional"] * 2
    rows = pd.DataFrame({"method": labels, "method_base": ["lago"] * 4,
                         "x": [1.0, 2.0, 1.0, 2.0], "y": [1.0, 2.0, 3.0, 4.0]})
    figures.metric_vs_parameter(rows, "x", "y", "method", "x [m]", "y [m]", tmp_path, "mvp")
    curves = drawn[1].axes[0].containers  # one errorbar container per label
    assert len(curves) == 2
    assert len({(c.lines[0].get_color(), c.lines[0].get_marker()) for c in curves}) == 2
