"""TORO reading and writing: the shared file, the information order, exact round trips."""

from __future__ import annotations

import numpy as np
import pytest

from linslam.io import read_g2o, read_graph, read_toro, write_g2o, write_graph, write_toro
from tests.linslam.io._helpers import assert_same_graph, expect_error, write_bytes

V01 = "VERTEX2 0 0 0 0\nVERTEX2 1 1 0 0\n"


def test_shared_file_counts_keep_exact_duplicates(shared_data):
    graph = read_graph(shared_data / "intel_toro.graph")
    assert (graph.n_poses, graph.n_edges) == (1228, 1505)
    assert len(graph.duplicate_edges()) == 22
    assert graph.initial is not None and graph.vertex_ids is None


def test_information_order_is_i11_i12_i22_i33_i13_i23(tmp_path):
    path = write_bytes(tmp_path / "a.graph", V01 + "EDGE2 0 1 1 2 3 10 1 20 30 2 3\n")
    graph = read_toro(path)
    expected = np.array([[10.0, 1, 2], [1, 20, 3], [2, 3, 30]])
    assert np.array_equal(graph.information[0], expected)
    assert np.array_equal(graph.measurement[0], [1.0, 2, 3])
    write_g2o(tmp_path / "a.g2o", graph)
    assert (
        "EDGE_SE2 0 1 1.0 2.0 3.0 10.0 1.0 2.0 20.0 3.0 30.0\n" in (tmp_path / "a.g2o").read_text()
    )
    write_toro(tmp_path / "b.graph", read_g2o(tmp_path / "a.g2o"))
    assert (
        "EDGE2 0 1 1.0 2.0 3.0 10.0 1.0 20.0 30.0 2.0 3.0\n" in (tmp_path / "b.graph").read_text()
    )


def test_shared_file_round_trips_through_both_formats(shared_data, tmp_path):
    graph = read_toro(shared_data / "intel_toro.graph")
    write_graph(tmp_path / "a.graph", graph)
    assert_same_graph(graph, read_graph(tmp_path / "a.graph"))
    write_graph(tmp_path / "a.g2o", graph)
    as_g2o = read_graph(tmp_path / "a.g2o")
    assert_same_graph(graph, as_g2o)
    write_graph(tmp_path / "b.graph", as_g2o)
    assert (tmp_path / "a.graph").read_bytes() == (tmp_path / "b.graph").read_bytes()


@pytest.mark.parametrize("name", ["intel.g2o", "manhattan.g2o", "city10000.g2o"])
def test_g2o_files_through_toro_keep_the_information(shared_data, tmp_path, name):
    graph = read_g2o(shared_data / name)
    write_toro(tmp_path / "x.graph", graph)
    assert_same_graph(graph, read_toro(tmp_path / "x.graph"))


BAD = [
    ("truncated", V01 + "EDGE2 0 1 1 0 0 1 0 1\n", 3, ("EDGE2 expects 11 fields, got 8",)),
    ("g2o tag", V01 + "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n", 3, ("unknown tag 'EDGE_SE2'",)),
    ("not pd", V01 + "EDGE2 0 1 1 0 0 1 0 1 1 2 0\n", 3, ("not positive definite",)),
    ("missing vertex", V01 + "EDGE2 0 3 1 0 0 1 0 1 1 0 0\n", 3, ("names vertex 3",)),
    ("nan", V01 + "EDGE2 0 1 1 0 0 1 0 1 NaN 0 0\n", 3, ("non-finite value nan",)),
    ("word", "VERTEX2 0 zero 0 0\n", 1, ("'zero'", "field 2 of VERTEX2")),
]


@pytest.mark.parametrize(
    ("content", "line", "needles"), [b[1:] for b in BAD], ids=[b[0] for b in BAD]
)
def test_bad_input(tmp_path, content, line, needles):
    expect_error(read_toro, write_bytes(tmp_path / "bad.graph", content), line, *needles)
