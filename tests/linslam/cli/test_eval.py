"""`linslam eval`: against the best-known optimum, the truth and a reference file; JSON always
valid; bad input one line, exit 2."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from datasets.generate import generate
from linslam import se2
from linslam.cli import main
from linslam.cost import graph_cost
from linslam.io import write_g2o, write_trajectory_csv

OPTIMUM_KEYS = ("f", "f_star", "f_ratio", "optimum_start", "ate_rmse", "rot_rmse", "rpe_1",
                "rpe_10", "flat_optimum")


def _strict_json(text: str) -> dict:
    """Parse refusing NaN and Infinity, which are not JSON."""
    def refuse(token: str) -> None:
        raise ValueError(f"invalid JSON token {token}")

    return json.loads(text, parse_constant=refuse)


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def trap(tmp_path_factory):
    """The 300-pose Manhattan-like graph on which LM from the spanning tree stops at a cost
    more than twice the best-known optimum's (see tests/linslam/test_optimum.py), written as
    g2o with its truth, and gtsam-lm's estimate."""
    folder = tmp_path_factory.mktemp("trap")
    g = generate("manhattan", n=300, seed=2, noise_r=0.2)
    write_g2o(folder / "g.g2o", g.replace(initial=None))
    write_trajectory_csv(folder / "truth.csv", g.ids, g.truth)
    code = main(["solve", str(folder / "g.g2o"), "--method", "gtsam-lm",
                 "-o", str(folder / "lm.g2o")])
    assert code == 0
    return folder, g


def test_eval_against_best_known_optimum(capsys, trap, tmp_path, monkeypatch):
    monkeypatch.setenv("LINSLAM_CACHE", str(tmp_path))
    folder, g = trap
    argv = ("eval", str(folder / "lm.g2o"), "--graph", str(folder / "g.g2o"),
            "--reference", "best", "--json")
    code, text, _ = run_cli(capsys, *argv)
    assert code == 0
    out = _strict_json(text)
    for key in OPTIMUM_KEYS:
        assert key in out, key
    # gtsam-lm from the spanning tree sits in a worse minimum than the best-known optimum
    assert out["optimum_start"] != "spanning-tree"
    assert out["f_ratio"] > 2.0
    assert out["f_ratio"] == pytest.approx(out["f"] / out["f_star"])
    # the same minimum as the optimum's spanning-tree run, up to gtsam-lm's default 1e-5
    # stopping tolerances (the optimum runs LM to 1e-10)
    assert out["f"] == pytest.approx(out["optimum_costs"]["spanning-tree"], rel=1e-4)
    assert out["ate_rmse"] > 0.5 and out["flat_optimum"] is False
    assert not out["optimum_from_cache"]
    code, text, _ = run_cli(capsys, *argv)
    again = _strict_json(text)
    assert code == 0 and again["optimum_from_cache"]
    assert again["f_star"] == out["f_star"] and again["ate_rmse"] == out["ate_rmse"]
    code, text, _ = run_cli(capsys, *argv[:-1])  # the text form: one line
    assert code == 0 and text.count("\n") == 1 and "f/f*" in text


def test_eval_truth_with_graph_gives_f_ratios(capsys, trap):
    folder, g = trap
    code, text, _ = run_cli(capsys, "eval", str(folder / "lm.g2o"), "--truth",
                            str(folder / "truth.csv"), "--graph", str(folder / "g.g2o"),
                            "--json")
    assert code == 0
    out = _strict_json(text)
    assert out["f_truth"] == pytest.approx(graph_cost(g, g.truth))
    assert out["f_ratio_truth"] == pytest.approx(out["f"] / out["f_truth"])
    assert out["f_ratio"] == pytest.approx(out["f"] / out["f_star"]) and out["f_ratio"] > 2.0
    for key in ("ate_rmse", "rot_rmse", "rpe_1", "rpe_10", "scale_error", "optimum_start"):
        assert key in out
    # without --graph: trajectory errors only, as before
    code, text, _ = run_cli(capsys, "eval", str(folder / "lm.g2o"), "--truth",
                            str(folder / "truth.csv"), "--json")
    plain = _strict_json(text)
    assert code == 0 and "f" not in plain and plain["ate_rmse"] == out["ate_rmse"]


def test_eval_reference_file_with_graph(capsys, trap, tmp_path):
    folder, g = trap
    moved = se2.compose([2.0, -1.0, 0.5], g.truth)  # the truth in another gauge
    write_g2o(tmp_path / "ref.g2o", g.replace(initial=None), moved)
    code, text, _ = run_cli(capsys, "eval", str(tmp_path / "ref.g2o"), "--reference",
                            str(folder / "lm.g2o"), "--graph", str(folder / "g.g2o"), "--json")
    assert code == 0
    out = _strict_json(text)
    assert out["f"] == pytest.approx(graph_cost(g, g.truth))  # cost is gauge invariant
    assert out["f_ratio_reference"] == pytest.approx(out["f"] / out["f_reference"])
    code, text, _ = run_cli(capsys, "eval", str(tmp_path / "ref.g2o"), "--truth",
                            str(folder / "truth.csv"), "--json")
    assert _strict_json(text)["ate_rmse"] == pytest.approx(0.0, abs=1e-9)


def test_eval_json_has_null_for_undefined_values(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("LINSLAM_CACHE", str(tmp_path / "cache"))
    g = generate("manhattan", n=8, seed=0)  # fewer than 11 poses: no RPE over 10 steps
    write_g2o(tmp_path / "g.g2o", g.replace(initial=None), g.truth)
    code, text, _ = run_cli(capsys, "eval", str(tmp_path / "g.g2o"), "--graph",
                            str(tmp_path / "g.g2o"), "--reference", "best", "--json")
    assert code == 0
    out = _strict_json(text)
    assert out["rpe_10"] is None and math.isfinite(out["rpe_1"])


@pytest.mark.parametrize("case", ["best_without_graph", "pose_count", "missing_pose",
                                  "no_vertices", "no_file"])
def test_eval_bad_input_one_line_exit_2(capsys, trap, tmp_path, case):
    folder, g = trap
    graph = str(folder / "g.g2o")
    if case == "best_without_graph":
        argv = ["eval", str(folder / "lm.g2o"), "--reference", "best"]
    elif case == "pose_count":
        small = generate("manhattan", n=20, seed=0)
        write_g2o(tmp_path / "s.g2o", small.replace(initial=None), small.truth)
        argv = ["eval", str(tmp_path / "s.g2o"), "--graph", graph, "--reference", "best"]
    elif case == "missing_pose":
        shifted = g.replace(initial=None, vertex_ids=np.arange(300) + 1)
        write_g2o(tmp_path / "x.g2o", shifted, g.truth)
        argv = ["eval", str(tmp_path / "x.g2o"), "--graph", graph, "--reference", "best"]
    elif case == "no_vertices":
        argv = ["eval", graph, "--graph", graph, "--reference", "best"]
    else:
        argv = ["eval", str(tmp_path / "nope.g2o"), "--graph", graph, "--reference", "best"]
    code, text, err = run_cli(capsys, *argv)
    assert code == 2 and text == "" and err.count("\n") == 1 and "Traceback" not in err
