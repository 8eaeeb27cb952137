"""The glossary: every method label of the results, the steps it runs, and which are beyond the
paper.

Derived from the data, never from a hand-written table: each label's registered method
(`method_name`) and its `set.*` settings are resolved through the registry
(`linslam.methods.Method.config`), and each step of a linear label is marked by comparing its
resolved knobs with the paper's method (`linear-paper`'s preset, with the paper's outlier
removal of section 6 when removal is on). A baseline gets its registry description and the
settings that differ from its default.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

import pandas as pd

from linslam.config import to_dict
from linslam.errors import InputError
from linslam.outliers import OutlierOptions
from reports.data import one_line

Mark = Literal["paper", "beyond the paper", "control", "off"]
"""A step as the paper runs it; beyond it (our improvements); a control that runs less than the
paper (rho fixed at 1, GPS ignored); or a stage that does not run."""

PAPER_METHOD = "linear-paper"
"""The registered method whose default config is the paper's method as written."""

PAPER_REMOVAL = OutlierOptions(outlier_removal=True, outlier_max_length=3,
                               outlier_unsupported="keep", outlier_iqr_floor=0.0,
                               outlier_iterate=False)
"""The paper's outlier removal (section 6): paths of at most three edges, the IQR rule,
unsupported closures kept, no floor under the IQR, one pass (the defaults of `OutlierOptions`
are our improvements)."""

IMPLEMENTATION_KEYS = frozenset({"solver", "ordering", "blas_threads", "anchor", "gps_seed"})
"""Knobs that change how a step is computed, not what it computes (never beyond the paper)."""

CONTROLS = {"scale_terms": frozenset({"J1", "J2", "none"}), "gps_mode": frozenset({"none"})}
"""Values that run less than the paper (a control), per flat key."""


@dataclass(frozen=True)
class Step:
    """One step a label runs."""

    name: str
    """What the step is (e.g. "equation form")."""
    text: str
    """How this label runs it (e.g. "division-free")."""
    mark: Mark
    """The paper's, beyond it, a control, or off."""


@dataclass(frozen=True)
class Entry:
    """One method label of the glossary."""

    label: str
    """The label in tables."""
    method: str
    """The registered method behind it."""
    settings: Mapping[str, Any]
    """Its settings (the `set.*` values)."""
    description: str
    """The registry's one line (or why the label cannot be resolved)."""
    steps: tuple[Step, ...] = ()
    """The steps of a linear label (empty for a baseline)."""

    @property
    def beyond(self) -> tuple[str, ...]:
        """The names of the steps beyond the paper."""
        return tuple(s.name for s in self.steps if s.mark == "beyond the paper")


def _set_string(value: Any) -> str:
    """A stored setting as the `--set` string the config parser reads."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float) and value.is_integer():
        return str(int(value))  # an integer setting read back through a float column
    return str(value)


def _missing(value: Any) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value)) or (
        pd.api.types.is_scalar(value) and bool(pd.isna(value)))


def method_settings(rows: pd.DataFrame) -> dict[str, tuple[str, dict[str, Any]]]:
    """Label -> (registered method, settings) for every method label of `rows`, in order."""
    if rows.empty or "method" not in rows:
        return {}
    names = (rows["method_name"] if "method_name" in rows else
             pd.Series(None, index=rows.index, dtype=object))
    names = names.astype(object).where(names.notna(), rows.get("method_base", rows["method"]))
    set_cols = [c for c in rows.columns if str(c).startswith("set.")]
    out: dict[str, tuple[str, dict[str, Any]]] = {}
    for label, group in rows.groupby("method", sort=False):
        first = group.iloc[0]
        settings = {c[4:]: first[c] for c in set_cols if not _missing(first[c])}
        out[str(label)] = (str(names.loc[group.index[0]]), settings)
    return out


def _flat(config: Any) -> dict[str, Any]:
    items = getattr(config, "flat_items", None)
    return dict(items()) if callable(items) else to_dict(config)


def _mark(values: Mapping[str, Any], paper: Mapping[str, Any], keys: tuple[str, ...]) -> Mark:
    changed = [k for k in keys if values.get(k) != paper.get(k) and k not in IMPLEMENTATION_KEYS]
    if not changed:
        return "paper"
    if all(values[k] in CONTROLS.get(k, ()) for k in changed):
        return "control"
    return "beyond the paper"


_Text = Callable[[Mapping[str, Any]], str]
#: the linear back-end's steps: (name, flat keys, runs?, text); in the order they run
_LINEAR_STEPS: tuple[tuple[str, tuple[str, ...], Callable[[Mapping[str, Any]], bool], _Text],
                     ...] = (
    ("equation form", ("equation_form",), lambda v: True,
     lambda v: "division-free" if v["equation_form"] == "division_free" else "paper's ratio"),
    ("axis length L", ("axis_length",), lambda v: True, lambda v: f"L = {v['axis_length']:g}"),
    ("edge variances", ("edge_variance",), lambda v: True,
     lambda v: "mean of the covariance diagonal" if v["edge_variance"] == "paper"
     else str(v["edge_variance"])),
    ("anchor", ("anchor_choice",), lambda v: True, lambda v: str(v["anchor_choice"])),
    ("GPS", ("gps_mode", "gps_adjacent", "delta_req", "f_max", "p_thres", "gps_eps_thres",
             "gps_weighting", "gps_projection", "scale_from_gps"), lambda v: True,
     lambda v: f"{v['gps_mode']} rows" if v["gps_mode"] != "none" else "ignored"),
    ("scale fit", ("scale_terms",), lambda v: True,
     lambda v: "rho fixed at 1" if v["scale_terms"] == "none" else f"rho from {v['scale_terms']}"),
    ("rotations", ("rotation",), lambda v: True,
     lambda v: "Procedure 9 (SVD)" if v["rotation"] == "svd" else str(v["rotation"])),
    ("position solve", ("position_refinement",), lambda v: v["position_refinement"] != "none",
     lambda v: "exact at the rotations"),
    ("heading solve", ("heading_solve", "local_anchor_hops"),
     lambda v: bool(v["heading_solve"]) and v["position_refinement"] != "none",
     lambda v: "exact in the rotations' basin" + (
         f"; on a graph with a node more than {v['local_anchor_hops']} hops from the anchor, "
         "local anchors on a partition replace the paper's global virtual solve"
         if v.get("local_anchor_hops") is not None else "")),
    ("Gauss-Newton steps", ("gauss_newton_steps", "gauss_newton_update", "final_position_solve",
                            "gauss_newton_solver", "gauss_newton_cg_iterations"),
     lambda v: v["position_refinement"] == "gauss-newton",
     lambda v: f"{v['gauss_newton_steps']} {v['gauss_newton_update']} step(s)"
     + (", then the positions at the final rotations" if v["final_position_solve"] else "")),
)
#: outlier removal's steps, when it is on
_REMOVAL_STEPS: tuple[tuple[str, tuple[str, ...], _Text], ...] = (
    ("removal: path length", ("outlier_max_length",),
     lambda v: f"paths up to {v['outlier_max_length']} edges"),
    ("removal: unsupported closures", ("outlier_unsupported",),
     lambda v: {"verify": "verified by a chi-square test"}.get(v["outlier_unsupported"],
                                                              str(v["outlier_unsupported"]))),
    ("removal: IQR floor", ("outlier_iqr_floor",),
     lambda v: f"{v['outlier_iqr_floor']:g} standard deviations"),
    ("removal: passes", ("outlier_iterate",),
     lambda v: "repeated until the kept set is stable" if v["outlier_iterate"] else "one pass"),
)


def linear_steps(values: Mapping[str, Any], paper: Mapping[str, Any]) -> tuple[Step, ...]:
    """The steps of a linear config (flat knobs `values`) marked against the paper's."""
    steps = [Step(name, text(values) if runs(values) else "off",
                  _mark(values, paper, keys) if runs(values) else "off")
             for name, keys, runs, text in _LINEAR_STEPS]
    covered = {k for _, keys, _, _ in _LINEAR_STEPS for k in keys}
    covered.add("outlier_removal")
    if values.get("outlier_removal"):
        steps += [Step(name, text(values), _mark(values, paper, keys))
                  for name, keys, text in _REMOVAL_STEPS]
        covered |= {k for _, keys, _ in _REMOVAL_STEPS for k in keys}
        other_removal = tuple(k for k in values if k.startswith("outlier_") and k not in covered
                              and values[k] != paper[k])
        if other_removal:
            steps.append(Step("removal: other knobs", ", ".join(
                f"{k} = {values[k]}" for k in other_removal), "beyond the paper"))
    else:
        steps.append(Step("outlier removal", "off", "off"))
    covered |= {k for k in values if k.startswith("outlier_")}
    rest = tuple(k for k in values if k not in covered and k not in IMPLEMENTATION_KEYS
                 and values[k] != paper[k])
    if rest:  # a knob no step above names: listed, never dropped
        steps.append(Step("other knobs", ", ".join(f"{k} = {values[k]}" for k in rest),
                          "beyond the paper"))
    return tuple(steps)


def paper_values() -> dict[str, Any]:
    """The paper's method's flat knobs: linear-paper's preset, the paper's removal knobs."""
    from linslam.methods import get_method

    return {**_flat(get_method(PAPER_METHOD).config()),
            **{k: v for k, v in to_dict(PAPER_REMOVAL).items() if k != "outlier_removal"}}


def entry(label: str, name: str, settings: Mapping[str, Any]) -> Entry:
    """The glossary entry of one label (registered method `name` with `settings`)."""
    from linslam.linear.config import LinearConfig
    from linslam.methods import get_method

    try:
        method = get_method(name)
        config = method.config({k: _set_string(v) for k, v in settings.items()})
    except InputError as err:
        why = str(err).split(";", 1)[0]
        return Entry(label, name, dict(settings), f"not resolvable by this registry ({why})")
    backend = getattr(config, "backend", config)
    if isinstance(backend, LinearConfig):
        return Entry(label, name, dict(settings), method.description,
                     linear_steps(_flat(config), paper_values()))
    default = _flat(method.config())
    changed = {k: v for k, v in _flat(config).items() if default.get(k) != v}
    described = method.description + ("; " + ", ".join(f"{k} = {v}" for k, v in changed.items())
                                      if changed else "")
    return Entry(label, name, dict(settings), described)


def glossary(frames: list[pd.DataFrame]) -> list[Entry]:
    """An entry per method label of the rows, first appearance first (a label run with
    different settings in different results gets one entry per settings)."""
    seen: dict[tuple[str, str, str], Entry] = {}
    for rows in frames:
        for label, (name, settings) in method_settings(rows).items():
            key = (label, name, repr(sorted(settings.items())))
            if key not in seen:
                seen[key] = entry(label, name, settings)
    return list(seen.values())


def _steps_text(steps: tuple[Step, ...], marks: tuple[Mark, ...]) -> str:
    chosen = [s for s in steps if s.mark in marks]
    return "; ".join(f"{s.name}: {s.text}" + (" (control)" if s.mark == "control" else "")
                     for s in chosen) or "—"


def glossary_block(entries: list[Entry]) -> str:
    """The glossary as Markdown: one list item per label."""
    lines = ["Every method label of these results: the registered method behind it, the steps "
             "it runs as the paper writes them (controls and steps that are off included), and "
             f"the steps beyond the paper (compared with `{PAPER_METHOD}`'s preset and, with "
             "outlier removal on, the paper's removal: paths of at most "
             f"{PAPER_REMOVAL.outlier_max_length} edges, unsupported closures kept, no IQR "
             "floor, one pass). A baseline has its registry line and its settings.", ""]
    for e in entries:
        head = f"- **{one_line(e.label)}** (method {one_line(e.method)}"
        if e.steps:
            runs = _steps_text(e.steps, ("paper", "control", "off"))
            beyond = _steps_text(e.steps, ("beyond the paper",))
            lines.append(f"{head}). Runs: {one_line(runs)}. Beyond the paper: "
                         f"{one_line(beyond)}.")
        else:
            lines.append(f"{head}, a baseline): {one_line(e.description)}.")
    return "\n".join(lines)
