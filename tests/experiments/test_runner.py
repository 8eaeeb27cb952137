"""Experiment specs, the resumable runner, failed trials as rows, and the report."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from experiments.runner import run_experiment
from experiments.spec import load_spec, parse_spec
from linslam.errors import InputError
from reports.build import build_report

SPEC = {
    "name": "t",
    "seeds": [0, 1],
    "graphs": [{"label": "m", "kind": "manhattan", "n": 60}],
    "methods": [
        {"name": "gtsam-lm"},
        {"name": "ekf", "label": "ekf-tiny", "set": {"memory_limit_gb": 1e-12}},
    ],
}


def test_spec_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [unclosed\n")
    with pytest.raises(InputError, match="bad.toml: invalid TOML"):
        load_spec(bad)
    with pytest.raises(InputError, match="exactly one of kind or file"):
        parse_spec({"graphs": [{"label": "x"}], "methods": [{"name": "gtsam-lm"}]})
    with pytest.raises(InputError, match="duplicate method label"):
        parse_spec({"graphs": [{"kind": "manhattan"}],
                    "methods": [{"name": "gtsam-lm"}, {"name": "gtsam-lm"}]})


def test_run_resume_failed_rows_and_report(tmp_path):
    spec = parse_spec(SPEC, "t.toml")
    assert len(spec.trials()) == 4
    out = tmp_path / "res"
    csv = run_experiment(spec, out, progress=False)
    frame = pd.read_csv(csv)
    assert len(frame) == 4
    lm = frame[frame.method == "gtsam-lm"]
    assert (lm.status != "failed").all() and (lm.ate_rmse < 1.0).all()
    tiny = frame[frame.method == "ekf-tiny"]
    assert (tiny.status == "failed").all() and tiny.error.str.contains("SolverError").all()
    # resume: a removed trial is run again, the others are not touched
    trials = sorted((out / "trials").glob("*.json"))
    keep_mtime = trials[1].stat().st_mtime_ns
    trials[0].unlink()
    run_experiment(spec, out, progress=False)
    assert len(list((out / "trials").glob("*.json"))) == 4
    assert trials[1].stat().st_mtime_ns == keep_mtime
    assert json.loads((out / "spec.json").read_text())["name"] == "t"
    rows = [json.loads(p.read_text()) for p in (out / "trials").glob("*.json")]
    lm_rows = [r for r in rows if r["method"] == "gtsam-lm"]
    assert len(lm_rows) == 2  # the resolved config travels with each row
    assert all(r["config"]["max_iterations"] == 100 for r in lm_rows)
    paths = build_report(out, tmp_path / "report")
    names = {p.name for p in paths}
    assert {"summary.md", "summary.csv", "summary.tex", "ate_rmse.png", "solve_s.pdf"} <= names
    summary = pd.read_csv(tmp_path / "report" / "summary.csv")
    assert set(summary.method) == {"gtsam-lm", "ekf-tiny"}
    assert int(summary[summary.method == "ekf-tiny"].failed.iloc[0]) == 2
