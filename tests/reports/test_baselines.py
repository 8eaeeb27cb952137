"""Each baseline's best setting beside its default (`reports.baselines`), on constructed rows
whose pick, default and optimum verdict are known by construction."""

from __future__ import annotations

import math
from collections.abc import Mapping

import pandas as pd
import pytest

from reports.baselines import (
    OPTIMUM_RTOL,
    default_label,
    knob_sentence,
    knob_table,
    knobs,
    label_overrides,
    optimum_lines,
    registry_is_default,
    set_text,
)

GRAPHS = ("g1", "g2")


def row(method: str, graph: str, f_ratio: float, time_s: float, *, part: str = "p",
        name: str = "m", status: str = "ok", seed: int = 0, file: str | None = None,
        **settings: object) -> dict[str, object]:
    """One trial row as the results table has it (scored against the optimum, untimed)."""
    out: dict[str, object] = {
        "part": part, "graph": graph, "seed": seed, "method": method, "method_name": name,
        "status": status, "reference": "optimum", "file": file,
        "f_ratio": math.nan if status == "failed" else f_ratio,
        "ate_rmse": math.nan if status == "failed" else 10.0 * (f_ratio - 1.0),
        "total_s": math.nan if status == "failed" else time_s,
    }
    out.update({f"set.{k}": v for k, v in settings.items()})
    return out


def frame(records: list[dict[str, object]]) -> pd.DataFrame:
    return pd.DataFrame(records)


def only_default(default: Mapping[str, str]):
    """An `is_default` for method "m" whose default config has the settings `default`."""
    def is_default(method: str, overrides: Mapping[str, str]) -> bool:
        return method == "m" and all(default.get(k) == v for k, v in overrides.items())
    return is_default


def sweep(settings: dict[str, tuple[float, float]], failed: tuple[tuple[str, str], ...] = ()
          ) -> pd.DataFrame:
    """Every label on every graph with its (f/f*, time), `failed` (label, graph) excepted;
    labels are m/k=<label>."""
    return frame([row(f"m/k={lab}", g, f, t, k=lab,
                      status="failed" if (lab, g) in failed else "ok")
                  for lab, (f, t) in settings.items() for g in GRAPHS])


def test_the_rule_picks_the_fastest_accurate_setting():
    rows = sweep({"a": (1.0, 3.0), "b": (1.001, 1.0), "c": (1.5, 0.1)})
    (knob,) = knobs(rows, only_default({"k": "a"}))
    assert knob.default == "m/k=a"
    # c is fastest but its f/f* is above 1.01; b is the fastest of the accurate ones
    assert knob.pick == "m/k=b"
    assert knob.keys == ("k",)
    assert knob.settings["m/k=b"].median_time_s == pytest.approx(1.0)
    assert knob.settings["m/k=c"].median_f_ratio == pytest.approx(1.5)
    # the ATE column is the row's own ATE: it was scored against the optimum
    assert knob.settings["m/k=a"].median_ate_optimum_m == pytest.approx(0.0)


def test_without_an_accurate_setting_the_lowest_f_ratio_is_picked():
    rows = sweep({"a": (1.3, 1.0), "b": (1.2, 5.0), "c": (1.9, 0.1)})
    (knob,) = knobs(rows, only_default({"k": "a"}))
    assert knob.pick == "m/k=b"
    sentence = knob_sentence(knob)
    assert sentence.startswith("On these graphs the rule picks m/k=b for m (k) (default m/k=a)")


def test_a_setting_that_failed_on_a_graph_cannot_be_picked():
    rows = sweep({"a": (1.0, 3.0), "b": (1.0, 1.0)}, failed=(("b", "g2"),))
    (knob,) = knobs(rows, only_default({"k": "a"}))
    assert knob.pick == "m/k=a"
    assert (knob.settings["m/k=b"].graphs_solved, knob.settings["m/k=b"].graphs_asked) == (1, 2)
    assert not knob.settings["m/k=b"].complete
    assert (knob.settings["m/k=a"].graphs_solved, knob.settings["m/k=a"].complete) == (2, True)


def test_one_row_when_the_pick_is_the_default_and_two_otherwise():
    same = knobs(sweep({"a": (1.0, 1.0), "b": (1.0, 2.0)}), only_default({"k": "a"}))
    other = knobs(sweep({"a": (1.0, 2.0), "b": (1.0, 1.0)}), only_default({"k": "a"}))
    table = knob_table(same + other, "t", "caption")
    assert [c[3:5] for c in table.cells] == [("m/k=a", "default, rule's pick"),
                                             ("m/k=a", "default"), ("m/k=b", "rule's pick")]
    assert table.block_starts == (1,)
    assert list(table.frame["pick"]) == [True, False, True]
    assert knob_sentence(same[0]).startswith("On these graphs the rule picks the default m/k=a")


def test_knobs_are_one_method_within_one_part_and_need_two_settings():
    rows = frame([row("m/k=a", "g1", 1.0, 1.0, part="p", k="a"),
                  row("m/k=b", "g1", 1.0, 1.0, part="p", k="b"),
                  row("m/k=a", "g1", 1.0, 1.0, part="q", k="a"),
                  row("m/k=b", "g1", 1.0, 1.0, part="q", k="b"),
                  row("single", "g1", 1.0, 1.0, part="p", name="other")])
    found = knobs(rows, only_default({"k": "a"}))
    assert [(k.part, k.method) for k in found] == [("p", "m"), ("q", "m")]
    every = knobs(rows, only_default({"k": "a"}), min_settings=1)
    assert [(k.part, k.method) for k in every] == [("p", "m"), ("q", "m"), ("p", "other")]


def test_without_the_default_run_there_is_no_default():
    (knob,) = knobs(sweep({"b": (1.0, 1.0), "c": (1.0, 2.0)}), only_default({"k": "a"}))
    assert knob.default is None and knob.pick == "m/k=b"
    assert "its registry default was not run" in knob_sentence(knob)


def test_set_cells_become_set_text():
    # a column of mixed types holds JSON ("none" quoted); a column of one type the value
    assert set_text('"none"') == "none"
    assert set_text("marginal") == "marginal"
    assert set_text(1.0) == "1.0"
    assert set_text(True) == "true"
    rows = frame([row("a", "g1", 1.0, 1.0, k="x"), row("b", "g1", 1.0, 1.0)])
    assert label_overrides(rows) == {"a": {"k": "x"}, "b": {}}


@pytest.mark.parametrize(("method", "default", "others"), [
    ("lago", {"diagonal": "marginal"}, [{"diagonal": "conditional"}]),
    ("fastsync", {"translation_scale": set_text(1.0)},
     [{"translation_scale": set_text('"none"')}, {"translation_scale": "0.3"}]),
    ("gtsam-lm", {"initial": "spanning-tree"}, [{"initial": "odometry"}, {"initial": "shonan"}]),
    ("gtsam-lm", {}, [{"relative_error_tol": "1e-10", "absolute_error_tol": "1e-10"}]),
    ("lago+lm", {"initial": "lago"}, [{"initial": "lago-conditional"}]),
    ("shonan", {"rotation_sigma": "marginal"}, [{"rotation_sigma": "conditional"}]),
])
def test_the_default_is_the_registry_default(method, default, others):
    overrides = {f"other-{k}": o for k, o in enumerate(others)} | {"the-default": default}
    assert default_label(method, overrides, registry_is_default) == "the-default"
    assert not registry_is_default(method, {"no_such_setting": "1"})
    assert not registry_is_default("no-such-method", {})


def test_optimum_lines_say_whether_every_trial_reached_the_optimum():
    rows = frame([
        row("shonan+lm", "gen", 1.0 + 10 * OPTIMUM_RTOL, 1.0, name="shonan+lm"),
        row("shonan+lm", "real.g2o", 1.0 + OPTIMUM_RTOL / 2, 1.0, name="shonan+lm",
            file="real.g2o"),
        row("shonan+lm", "gone.g2o", 1.0, 1.0, name="shonan+lm", file="gone.g2o",
            status="failed"),
        row("gtsam-lm", "gen", 1.0, 1.0, name="gtsam-lm"),
    ])
    lines = optimum_lines(rows)
    assert len(lines) == 3
    assert lines[0].startswith("- real.g2o (real file): shonan+lm reached")
    assert lines[1].startswith("- gone.g2o (real file): shonan+lm has no f/f* for")
    assert lines[2].startswith("- gen (generated): shonan+lm did not reach")
    assert optimum_lines(rows[rows["method"] == "gtsam-lm"]) == []
