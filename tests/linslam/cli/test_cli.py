"""The command-line contract: counts, JSON keys, exit codes and one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from linslam import se2
from linslam.cli import main
from linslam.graph import PoseGraph
from linslam.io import read_g2o, write_g2o, write_trajectory_csv

EXPECTED_COUNTS = {
    "intel.g2o": (1728, 2512),
    "manhattan.g2o": (3500, 5453),
    "city10000.g2o": (10000, 20687),
    "intel_toro.graph": (1228, 1505),
}


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def small_graph(n: int = 30, seed: int = 0) -> tuple[PoseGraph, np.ndarray]:
    """A noisy square-ish loop with a few loop closures, and its truth."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    truth = np.column_stack([5 * np.cos(t), 5 * np.sin(t), se2.wrap_angle(t + np.pi / 2)])
    i = np.r_[np.arange(n - 1), [0, 5, 10]]
    j = np.r_[np.arange(1, n), [n - 1, n - 5, 20]]
    z = se2.compose(se2.between(truth[i], truth[j]), rng.normal(scale=0.01, size=(len(i), 3)))
    info = np.tile(np.diag([1e4, 1e4, 1e4]), (len(i), 1, 1))
    return PoseGraph(n, i, j, z, info, initial=truth), truth


@pytest.mark.parametrize("name", sorted(EXPECTED_COUNTS))
def test_info_counts_on_shared_files(capsys, shared_data, name):
    code, out, _ = run_cli(capsys, "info", str(shared_data / name), "--json")
    assert code == 0
    facts = json.loads(out)
    assert (facts["poses"], facts["edges"]) == EXPECTED_COUNTS[name]
    assert facts["components"] == 1
    assert facts["loop_closures"] + facts["odometry_edges"] == facts["edges"]


def test_info_text(capsys, shared_data):
    code, out, _ = run_cli(capsys, "info", str(shared_data / "intel_toro.graph"))
    assert code == 0 and "poses:        1228" in out and "duplicate edges: 22" in out


@pytest.mark.parametrize(
    "content, expect",
    [
        ("", "empty"),
        ("EDGE_SE2 0 1 1 0 0 1 0 0 1 0\n", ":1"),
        ("EDGE_SE2 0 1 1 0 zero 1 0 0 1 0 1\n", ":1"),
        ("VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 1 nan 0 0 1 0 0 1 0 1\n", ":2"),
        ("EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nBOGUS 1 2\n", ":2"),
        ("EDGE_SE2 0 1 1 0 0 1 0 0 1 0 -1\n", ":1"),
        ("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 0 0 0\nEDGE_SE2 0 7 1 0 0 1 0 0 1 0 1\n", ":3"),
    ],
)
def test_bad_graph_files_exit_2_one_line(capsys, tmp_path, content, expect):
    p = tmp_path / "bad.g2o"
    p.write_text(content)
    code, out, err = run_cli(capsys, "info", str(p))
    assert code == 2
    assert "bad.g2o" in err and expect in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_not_utf8_exit_2(capsys, tmp_path):
    p = tmp_path / "latin.g2o"
    p.write_bytes(b"VERTEX_SE2 0 0 0 0\n# caf\xe9\n")
    code, _, err = run_cli(capsys, "info", str(p))
    assert code == 2 and "latin.g2o:2" in err and "UTF-8" in err


def test_missing_file_and_bad_method(capsys, tmp_path):
    code, _, err = run_cli(capsys, "info", str(tmp_path / "nope.g2o"))
    assert code == 2 and "nope.g2o" in err
    g, _ = small_graph()
    write_g2o(tmp_path / "g.g2o", g)
    code, _, err = run_cli(capsys, "solve", str(tmp_path / "g.g2o"), "--method", "nonesuch")
    assert code == 2 and "unknown method 'nonesuch'" in err
    code, _, err = run_cli(capsys, "solve", str(tmp_path / "g.g2o"), "--method", "gtsam-lm",
                           "--set", "max_iterations=many")
    assert code == 2 and "max_iterations" in err and err.count("\n") == 1


def test_solve_json_contract_and_eval(capsys, tmp_path):
    g, truth = small_graph()
    write_g2o(tmp_path / "g.g2o", g)
    write_trajectory_csv(tmp_path / "truth.csv", g.ids, truth)
    out = tmp_path / "est.g2o"
    code, text, _ = run_cli(capsys, "solve", str(tmp_path / "g.g2o"), "--method", "gtsam-lm",
                            "-o", str(out), "--json")
    assert code == 0
    summary = json.loads(text)
    for key in ("method", "poses", "edges", "setup_s", "solve_s", "total_s", "cost",
                "iterations", "status", "config"):
        assert key in summary
    assert summary["method"] == "gtsam-lm" and summary["poses"] == 30
    written = read_g2o(out)
    assert written.n_edges == g.n_edges and written.initial is not None
    assert json.loads((tmp_path / "est.json").read_text())["method"] == "gtsam-lm"
    code, text, _ = run_cli(capsys, "eval", str(out), "--truth", str(tmp_path / "truth.csv"),
                            "--json")
    assert code == 0
    assert json.loads(text)["ate_rmse"] < 0.05


def test_duplicates_kept_refused_or_dropped(capsys, shared_data, tmp_path):
    toro = str(shared_data / "intel_toro.graph")
    code, _, err = run_cli(capsys, "solve", toro, "--method", "linear-best")
    assert code == 0 and "22 exact duplicate edge(s)" in err and "warning" in err
    code, _, err = run_cli(capsys, "solve", toro, "--method", "gtsam-lm", "--duplicates",
                           "error")
    assert code == 2 and "22 exact duplicate edge(s)" in err
    code, text, _ = run_cli(capsys, "solve", toro, "--method", "gtsam-lm", "--duplicates",
                            "drop", "--json")
    assert code == 0 and json.loads(text)["edges"] == 1505 - 22


def test_disconnected_graph_exit_2(capsys, tmp_path):
    p = tmp_path / "two.g2o"
    p.write_text("EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2 2 3 1 0 0 1 0 0 1 0 1\n")
    code, _, err = run_cli(capsys, "solve", str(p), "--method", "gtsam-lm")
    assert code == 2 and "2 components" in err


def test_ekf_memory_limit_exit_2(capsys, tmp_path):
    g, _ = small_graph()
    write_g2o(tmp_path / "g.g2o", g)
    code, _, err = run_cli(capsys, "solve", str(tmp_path / "g.g2o"), "--method", "ekf",
                           "--set", "memory_limit_gb=1e-9")
    assert code == 2 and err.count("\n") == 1


def test_console_script_exit_codes(tmp_path):
    p = tmp_path / "bad.g2o"
    p.write_text("EDGE_SE2 0 1 1 0 0\n")
    exe = Path(sys.executable).parent / "linslam"
    res = subprocess.run([str(exe), "info", str(p)], capture_output=True, text=True)
    assert res.returncode == 2 and "bad.g2o:1" in res.stderr and "Traceback" not in res.stderr
    res = subprocess.run([str(exe), "solve"], capture_output=True, text=True)
    assert res.returncode == 2


def test_info_counts_coincident_virtual_points(capsys, tmp_path):
    p = tmp_path / "revisit.g2o"
    # edge 1-2 is a zero-length edge (2_x on 1_x); edge 2-3 is a 3 cm step (3_x 3 cm from 2_x)
    p.write_text("EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2 1 2 0 0 0 1 0 0 1 0 1\n"
                 "EDGE_SE2 0 2 0.98 0.02 0 1 0 0 1 0 1\nEDGE_SE2 2 3 0.03 0 0 1 0 0 1 0 1\n")
    code, out, _ = run_cli(capsys, "info", str(p), "--json")
    assert code == 0 and json.loads(out)["coincident_virtual_points"] == 1
    code, out, _ = run_cli(capsys, "info", str(p), "--json", "--eps", "0.05")
    assert json.loads(out)["coincident_virtual_points"] == 2
