"""`linslam solve GRAPH --method NAME -o OUT.g2o --json` for every registered back-end."""

from __future__ import annotations

import json

import pytest

from linslam.cli import main
from linslam.io import read_g2o, write_g2o
from linslam.methods import available_methods
from tests.linslam.cli.test_cli import small_graph

METHODS = sorted(available_methods())


def _solve(capsys, graph_path, out, name):
    code = main(["solve", str(graph_path), "--method", name, "-o", str(out), "--json"])
    text, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(text)


@pytest.mark.parametrize("name", METHODS)
def test_every_method_on_a_small_graph(capsys, tmp_path, name):
    g, _ = small_graph()
    write_g2o(tmp_path / "g.g2o", g)
    summary = _solve(capsys, tmp_path / "g.g2o", tmp_path / "out.g2o", name)
    assert summary["method"] == name and summary["poses"] == g.n_poses
    assert read_g2o(tmp_path / "out.g2o").initial.shape == (g.n_poses, 3)
    # every back-end solves this easy graph: the cost is near the noise floor (3m/2 = 49.5)
    assert summary["cost"] < 200.0, summary["cost"]


@pytest.mark.parametrize("name", METHODS)
def test_every_method_on_intel(capsys, tmp_path, shared_data, name):
    summary = _solve(capsys, shared_data / "intel.g2o", tmp_path / "out.g2o", name)
    assert summary["poses"] == 1728 and summary["edges"] == 2512
    assert summary["cost"] >= 22.50  # no estimate beats the optimum
