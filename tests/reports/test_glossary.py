"""The glossary: every label of the reproduce config gets an entry resolved through the
registry; the paper's method has no step beyond the paper, linear-best has exactly its
improvements; a knob no step names is still listed."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from experiments.spec import load_spec
from reports.glossary import PAPER_REMOVAL, entry, glossary, glossary_block, method_settings

REPRODUCE = Path(__file__).resolve().parents[2] / "experiments" / "configs" / "reproduce.toml"
BEST_BEYOND = {"equation form", "axis length L", "edge variances", "position solve",
               "heading solve", "Gauss-Newton steps"}


def spec_rows(quick: bool) -> pd.DataFrame:
    """One row per method label of the reproduce config, as a results table holds it."""
    spec = load_spec(REPRODUCE, quick=quick)
    return pd.DataFrame([{"method": m.label, "method_base": m.base or m.label,
                          "method_name": m.name, **{f"set.{k}": v for k, v in m.settings.items()}}
                         for m in spec.methods])


@pytest.mark.parametrize("quick", [False, True], ids=["full", "quick"])
def test_every_label_of_the_reproduce_config_has_an_entry(quick):
    rows = spec_rows(quick)
    entries = glossary([rows])
    assert [e.label for e in entries] == list(dict.fromkeys(rows["method"]))
    assert all(e.description and "not resolvable" not in e.description for e in entries)
    by_label = {e.label: e for e in entries}
    if "linear-paper" in by_label:
        assert by_label["linear-paper"].beyond == ()
    if "linear-best" in by_label:
        assert set(by_label["linear-best"].beyond) == BEST_BEYOND  # each knob named by a step
    block = glossary_block(entries)
    assert all(f"- **{e.label}** (method {e.method}" in block for e in entries)


def test_the_paper_level_labels_run_nothing_beyond_the_paper():
    rows = spec_rows(False)
    paper_labels = rows[rows["method_name"] == "linear-paper"]
    for label, (name, settings) in method_settings(paper_labels).items():
        e = entry(label, name, settings)
        assert e.beyond == (), (label, e.beyond)
        assert e.steps, label


def test_removal_is_marked_against_the_papers_removal():
    paper = entry("paper-removal", "linear-paper",
                  {k: v for k, v in PAPER_REMOVAL.__dict__.items()})
    assert paper.beyond == ()
    assert any(s.name == "removal: path length" and s.mark == "paper" for s in paper.steps)
    ours = entry("removal", "linear-paper", {"outlier_removal": True})
    assert set(ours.beyond) == {"removal: path length", "removal: unsupported closures",
                                "removal: IQR floor", "removal: passes"}
    off = entry("plain", "linear-paper", {})
    assert [s.mark for s in off.steps if s.name == "outlier removal"] == ["off"]


def test_controls_and_unnamed_knobs():
    rho1 = entry("rho1", "linear-paper", {"scale_terms": "none"})
    assert rho1.beyond == ()
    assert [s.mark for s in rho1.steps if s.name == "scale fit"] == ["control"]
    odd = entry("odd", "linear-paper", {"eps_thres": 1e-6, "solver": "scipy"})
    assert odd.beyond == ("other knobs",)  # eps_thres; the solver is an implementation choice
    assert "eps_thres" in odd.steps[-1].text and "solver" not in odd.steps[-1].text


def test_baselines_get_their_registry_line_and_settings():
    lm = entry("gtsam-lm-lago", "gtsam-lm", {"initial": "lago-conditional"})
    assert lm.steps == () and "Levenberg-Marquardt" in lm.description
    assert "initial = lago-conditional" in lm.description
    assert "not resolvable" in entry("x", "no-such-method", {}).description


def test_a_float_column_setting_resolves():
    rows = pd.DataFrame({"method": ["a", "b"], "method_name": ["linear-paper"] * 2,
                         "set.outlier_max_length": [3.0, float("nan")],
                         "set.outlier_removal": [True, None]})
    entries = {e.label: e for e in glossary([rows])}
    assert "paths up to 3 edges" in glossary_block(list(entries.values()))
    assert entries["b"].settings == {}
