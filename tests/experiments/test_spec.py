"""The experiment spec: every key checked, sweeps expanded with their labels, the quick variant."""

from __future__ import annotations

import pytest

from experiments.spec import load_spec, parse_spec
from linslam.cli import main
from linslam.errors import InputError

BASE = """
name = "t"
section = "noise"
description = "a test"
seeds = [0, 1]
[quick]
seeds = [0]
graph_options = { n = 40 }
sweep = { noise_t = [0.02] }
[[graphs]]
label = "m"
kind = "manhattan"
n = 60
sweep = { noise_t = [0.01, 0.05], noise_r = [0.01, 0.02] }
[[methods]]
name = "gtsam-lm"
[[methods]]
name = "linear"
label = "lin"
set = { equation_form = "division_free" }
sweep = { axis_length = [1.0, 30.0] }
"""


def _write(tmp_path, text, name="c.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_sweep_expands_cartesian_with_labels(tmp_path):
    spec = load_spec(_write(tmp_path, BASE))
    assert spec.section == "noise" and spec.description == "a test"
    labels = [g.label for g in spec.graphs]
    assert labels == ["m/noise_t=0.01,noise_r=0.01", "m/noise_t=0.01,noise_r=0.02",
                      "m/noise_t=0.05,noise_r=0.01", "m/noise_t=0.05,noise_r=0.02"]
    assert all(g.base == "m" and g.options["n"] == 60 for g in spec.graphs)
    assert spec.graphs[2].options == {"n": 60, "noise_t": 0.05, "noise_r": 0.01}
    assert [m.label for m in spec.methods] == ["gtsam-lm", "lin/axis_length=1.0",
                                               "lin/axis_length=30.0"]
    lin = spec.methods[2]
    assert lin.base == "lin" and lin.settings == {"equation_form": "division_free",
                                                 "axis_length": 30.0}
    assert lin.overrides == {"equation_form": "division_free", "axis_length": "30.0"}
    trials = spec.trials()
    assert len(trials) == 4 * 2 * 3
    assert len({t.trial_id for t in trials}) == len(trials)
    assert {t.part for t in trials} == {"main"}


def test_quick_variant(tmp_path):
    path = _write(tmp_path, BASE)
    full, quick = load_spec(path), load_spec(path, quick=True)
    assert quick.variant == "quick" and quick.seeds == (0,)
    assert [g.label for g in quick.graphs] == ["m/noise_t=0.02,noise_r=0.01",
                                               "m/noise_t=0.02,noise_r=0.02"]
    assert all(g.options["n"] == 40 for g in quick.graphs)
    assert len(quick.trials()) == 2 * 1 * 3
    # quick trials never share an id with full ones, even where the description agrees
    assert not {t.trial_id for t in quick.trials()} & {t.trial_id for t in full.trials()}
    filtered = load_spec(_write(tmp_path, BASE.replace(
        "seeds = [0]\n", 'seeds = [0]\nmethods = ["lin"]\n', 1)), quick=True)
    assert [m.base for m in filtered.methods] == ["lin", "lin"]


def test_parts_inherit_and_carry_their_name(tmp_path):
    text = """
name = "r"
seeds = [3]
[[methods]]
name = "gtsam-lm"
[[parts]]
name = "c1"
timing = true
[[parts.graphs]]
kind = "intel"
n = 50
[[parts]]
name = "c2"
seeds = [0, 1]
[parts.quick]
seeds = [1]
[[parts.graphs]]
kind = "manhattan"
n = 50
"""
    spec = load_spec(_write(tmp_path, text))
    assert [p.name for p in spec.parts] == ["c1", "c2"]
    assert spec.parts[0].timing and not spec.parts[1].timing
    assert [(t.part, t.seed, t.timing) for t in spec.trials()] == [
        ("c1", 3, True), ("c2", 0, False), ("c2", 1, False)]
    quick = load_spec(tmp_path / "c.toml", quick=True)
    assert [(t.part, t.seed, t.timing) for t in quick.trials()] == [("c1", 3, True),
                                                                    ("c2", 1, False)]
    in_process = load_spec(_write(tmp_path, text + "[quick]\ntiming = false\n"), quick=True)
    assert not any(t.timing for t in in_process.trials())
    assert all(t.timing for t in load_spec(tmp_path / "c.toml").trials() if t.part == "c1")


def test_optimum_defaults(tmp_path):
    text = """
[[graphs]]
kind = "manhattan"
[[graphs]]
file = "intel.g2o"
[[graphs]]
label = "m2"
kind = "manhattan"
optimum = true
[[methods]]
name = "gtsam-lm"
"""
    spec = load_spec(_write(tmp_path, text))
    assert [g.optimum for g in spec.graphs] == [False, True, True]
    assert spec.name == "c" and spec.trials()[0].seed == 0


@pytest.mark.parametrize(("edit", "message"), [
    (("seeds = [0, 1]", "sedes = [0, 1]"), "unknown key 'sedes'"),
    (("seeds = [0, 1]", "seeds = []"), "empty seed list"),
    (("seeds = [0, 1]", "seeds = [1, 1]"), "repeated seed"),
    (('name = "gtsam-lm"', 'name = "gtsam-lmm"'), "unknown method 'gtsam-lmm'"),
    (('name = "gtsam-lm"', 'name = "gtsam-lm"\ntypo = 1'), "unknown key 'typo'"),
    (('kind = "manhattan"', 'kind = "manhatan"'), "unknown kind 'manhatan'"),
    (("n = 60", "nn = 60"), "unknown key 'nn'"),
    (("n = 60", 'n = "many"'), "expected an integer"),
    (("{ axis_length", "{ axis_lenght"), "no field 'axis_lenght'"),
    (('{ equation_form = "division_free" }', '{ equation_form = "x" }'), "expected one of"),
    (('label = "lin"', 'label = "gtsam-lm"'), "duplicate method label 'gtsam-lm'"),
    (("[quick]", "[quick]\ntypo = 1"), "unknown key 'typo'"),
    (("sweep = { noise_t = [0.02] }", "sweep = { noise_x = [0.02] }"), "not swept"),
    (("sweep = { noise_t = [0.02] }", 'methods = ["nope"]'), "no method labelled 'nope'"),
    (("noise_r = [0.01, 0.02]", "noise_r = []"), "non-empty list"),
    (('section = "noise"', 'section = "nose"'), "unknown section 'nose'"),
])
def test_bad_config_is_exit_2_naming_key_and_file(tmp_path, capsys, edit, message):
    old, new = edit
    assert old in BASE
    path = _write(tmp_path, BASE.replace(old, new, 1), "bad.toml")
    with pytest.raises(InputError, match=message) as err:
        load_spec(path, quick="quick" in old or "sweep = { noise" in old)
    assert "bad.toml" in str(err.value)
    code = main(["run", str(path), "-o", str(tmp_path / "out"), "--no-progress"]
                + (["--quick"] if "quick" in old or "sweep = { noise" in old else []))
    assert code == 2
    line = capsys.readouterr().err.strip()
    assert "bad.toml" in line and len(line.splitlines()) == 1
    assert not (tmp_path / "out" / "trials").exists()  # nothing ran


def test_quick_needs_a_quick_table():
    data = {"graphs": [{"kind": "intel"}], "methods": [{"name": "gtsam-lm"}]}
    with pytest.raises(InputError, match="no \\[quick\\] table"):
        parse_spec(data, "x.toml", quick=True)
    assert parse_spec(data, "x.toml").variant == "full"


def test_duplicate_graph_labels_refused():
    graphs = [{"label": "g", "kind": "manhattan"}, {"label": "g", "kind": "intel"}]
    with pytest.raises(InputError, match="duplicate graph label 'g'"):
        parse_spec({"graphs": graphs, "methods": [{"name": "gtsam-lm"}]}, "x.toml")
    with pytest.raises(InputError, match="exactly one of kind or file"):
        parse_spec({"graphs": [{"label": "x"}], "methods": [{"name": "gtsam-lm"}]})
    with pytest.raises(InputError, match="duplicate part label"):
        parse_spec({"methods": [{"name": "gtsam-lm"}], "graphs": [{"kind": "intel"}],
                    "parts": [{"name": "a"}, {"name": "a"}]})
    with pytest.raises(InputError, match="unknown key 'optional'"):
        parse_spec({"graphs": [{"kind": "intel", "optional": True}],
                    "methods": [{"name": "gtsam-lm"}]})
