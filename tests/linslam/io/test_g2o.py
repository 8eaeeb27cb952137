"""g2o reading and writing: the shared files, exact round trips, remapped ids, bad input."""

from __future__ import annotations

import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from linslam.errors import GraphError, InputError
from linslam.graph import PoseGraph
from linslam.io import read_g2o, read_graph, write_g2o, write_graph
from tests.linslam.io._helpers import assert_same_graph, expect_error, write_bytes

V01 = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\n"
INFO = "1 0 0 1 0 1"

SHARED_G2O = [
    ("intel.g2o", 1728, 2512),
    ("manhattan.g2o", 3500, 5453),
    ("city10000.g2o", 10000, 20687),
]


@pytest.mark.parametrize(("name", "n", "m"), SHARED_G2O)
def test_shared_file_counts(shared_data, name, n, m):
    graph = read_graph(shared_data / name)
    assert (graph.n_poses, graph.n_edges) == (n, m)
    assert graph.vertex_ids is None
    assert (graph.initial is None) == (name == "manhattan.g2o")
    assert graph.name == name


@pytest.mark.parametrize(("name", "n", "m"), SHARED_G2O)
def test_shared_file_round_trip_is_bit_identical(shared_data, tmp_path, name, n, m):
    graph = read_g2o(shared_data / name)
    write_g2o(tmp_path / name, graph)
    again = read_g2o(tmp_path / name)
    assert_same_graph(graph, again)
    write_g2o(tmp_path / "twice.g2o", again)
    assert (tmp_path / name).read_bytes() == (tmp_path / "twice.g2o").read_bytes()


def test_first_intel_edge_matches_the_file_text(shared_data):
    with open(shared_data / "intel.g2o") as fh:
        first = next(line for line in fh if line.startswith("EDGE_SE2")).split()
    graph = read_g2o(shared_data / "intel.g2o")
    i11, i12, i13, i22, i23, i33 = map(float, first[6:])
    expected = np.array([[i11, i12, i13], [i12, i22, i23], [i13, i23, i33]])
    assert np.array_equal(graph.information[0], expected)
    assert np.array_equal(graph.measurement[0], np.array(first[3:6], dtype=float))
    assert (graph.i[0], graph.j[0]) == (int(first[1]), int(first[2]))


def test_read_city10000_is_fast(shared_data):
    read_g2o(shared_data / "city10000.g2o")  # warm the page cache
    start = time.perf_counter()
    read_g2o(shared_data / "city10000.g2o")
    assert time.perf_counter() - start < 1.0


def test_estimate_is_written_as_vertices_before_the_edges(shared_data, tmp_path):
    graph = read_g2o(shared_data / "manhattan.g2o")
    poses = np.random.default_rng(0).normal(size=(graph.n_poses, 3))
    write_graph(tmp_path / "out.g2o", graph, poses)
    lines = (tmp_path / "out.g2o").read_text().splitlines()
    assert all(x.startswith("VERTEX_SE2") for x in lines[: graph.n_poses])
    assert all(x.startswith("EDGE_SE2") for x in lines[graph.n_poses :])
    out = read_g2o(tmp_path / "out.g2o")
    assert np.array_equal(out.initial, poses)
    assert_same_graph(graph.replace(initial=poses), out)


def test_non_contiguous_ids_are_remapped_and_written_back(tmp_path):
    text = (
        "VERTEX_SE2 20 2 0 0.5\nVERTEX_SE2 -3 0 0 0\nVERTEX_SE2 7 1 0 0.25\n"
        f"FIX 7\nEDGE_SE2 -3 7 1 0 0.25 {INFO}\nEDGE_SE2 7 20 1 0 0.25 {INFO}\n"
        f"EDGE_SE2 20 -3 -2 0 -0.5 {INFO}\n"
    )
    graph = read_g2o(write_bytes(tmp_path / "ids.g2o", text))
    assert graph.vertex_ids.tolist() == [-3, 7, 20]
    assert graph.i.tolist() == [0, 1, 2] and graph.j.tolist() == [1, 2, 0]
    assert graph.initial.tolist() == [[0, 0, 0], [1, 0, 0.25], [2, 0, 0.5]]
    assert graph.fixed.tolist() == [1] and graph.anchor == 1
    write_g2o(tmp_path / "out.g2o", graph)
    written = (tmp_path / "out.g2o").read_text()
    assert "VERTEX_SE2 -3 0.0 0.0 0.0\n" in written and "FIX 7\n" in written
    assert "EDGE_SE2 20 -3 -2.0 0.0 -0.5 " in written
    assert_same_graph(graph, read_g2o(tmp_path / "out.g2o"))


def test_edges_only_with_gaps_uses_the_ids_seen(tmp_path):
    graph = read_g2o(write_bytes(tmp_path / "e.g2o", f"EDGE_SE2 5 9 1 0 0 {INFO}\n"))
    assert graph.n_poses == 2 and graph.vertex_ids.tolist() == [5, 9] and graph.initial is None
    write_g2o(tmp_path / "out.g2o", graph)
    assert (tmp_path / "out.g2o").read_text().startswith("EDGE_SE2 5 9 1.0")


def test_vertices_only_file_is_a_trajectory(tmp_path):
    graph = read_g2o(write_bytes(tmp_path / "v.g2o", V01))
    assert graph.n_edges == 0 and graph.initial.tolist() == [[0, 0, 0], [1, 0, 0]]


def test_comments_blank_lines_and_crlf(tmp_path):
    text = f"# header\r\n\r\n{V01}   \n  # indented comment\nEDGE_SE2 0 1 1 0 0 {INFO}\r\n"
    graph = read_g2o(write_bytes(tmp_path / "c.g2o", text))
    assert graph.n_edges == 1 and np.array_equal(graph.information[0], np.eye(3))


def test_no_newline_at_end(tmp_path):
    graph = read_g2o(write_bytes(tmp_path / "c.g2o", V01 + f"EDGE_SE2 0 1 1 0 0 {INFO}"))
    assert graph.n_edges == 1


# ----- bad input: each gives one InputError line naming the file and the line -------------

BAD = [
    ("empty", "", 1, ("empty file",)),
    ("comments only", "# nothing\n\n", 1, ("no VERTEX_SE2 or EDGE_SE2 lines",)),
    ("truncated", V01 + "EDGE_SE2 0 1 1 0 0 1 0\n", 3, ("EDGE_SE2 expects 11 fields, got 7",)),
    ("too many", V01 + f"EDGE_SE2 0 1 1 0 0 {INFO} 7\n", 3, ("expects 11 fields, got 12",)),
    ("short vertex", "VERTEX_SE2 0 0 0\n", 1, ("VERTEX_SE2 expects 4 fields, got 3",)),
    ("non-numeric", V01 + "EDGE_SE2 0 1 1 0 abc 1 0 0 1 0 1\n", 3, ("'abc'", "field 5")),
    ("non-numeric vertex", "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0,5 0\n", 2, ("'0,5'",)),
    ("float id", V01 + f"EDGE_SE2 0 1.0 1 0 0 {INFO}\n", 3, ("'1.0' is not an integer",)),
    ("huge id", f"EDGE_SE2 0 {2**64} 1 0 0 {INFO}\n", 1, ("out of range",)),
    ("nan", V01 + f"\nEDGE_SE2 0 1 nan 0 0 {INFO}\n", 4, ("non-finite value nan",)),
    ("inf info", V01 + "EDGE_SE2 0 1 1 0 0 inf 0 0 1 0 1\n", 3, ("non-finite value inf",)),
    ("inf vertex", "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 -inf 0 0\n", 2, ("non-finite value -inf",)),
    ("unknown tag", V01 + "FOO 1 2\n", 3, ("unknown tag 'FOO'",)),
    ("toro tag in g2o", V01 + "VERTEX2 2 0 0 0\n", 3, ("unknown tag 'VERTEX2'",)),
    ("not pd", V01 + "EDGE_SE2 0 1 1 0 0 1 0 0 -1 0 1\n", 3, ("not positive definite",)),
    ("singular", V01 + "EDGE_SE2 0 1 1 0 0 1 1 0 1 0 1\n", 3, ("not positive definite",)),
    (
        "missing vertex",
        V01 + f"EDGE_SE2 0 1 1 0 0 {INFO}\nEDGE_SE2 1 2 1 0 0 {INFO}\n",
        4,
        ("names vertex 2", "no VERTEX_SE2 line"),
    ),
    (
        "self loop",
        V01 + f"EDGE_SE2 0 1 1 0 0 {INFO}\n#\nEDGE_SE2 1 1 1 0 0 {INFO}\n",
        5,
        ("self-loop",),
    ),
    ("duplicate vertex", V01 + "VERTEX_SE2 0 5 5 5\n", 3, ("duplicate VERTEX_SE2 id 0", "line 1")),
    ("fix missing", V01 + "FIX 0 4\n", 3, ("FIX names vertex 4",)),
    ("fix empty", V01 + "FIX\n", 3, ("FIX expects at least 1 field",)),
]


@pytest.mark.parametrize(
    ("content", "line", "needles"), [b[1:] for b in BAD], ids=[b[0] for b in BAD]
)
def test_bad_input(tmp_path, content, line, needles):
    expect_error(read_g2o, write_bytes(tmp_path / "bad.g2o", content), line, *needles)


def test_graph_errors_keep_their_type_and_edge(tmp_path):
    path = write_bytes(tmp_path / "bad.g2o", V01 + "EDGE_SE2 0 1 1 0 0 1 0 0 -1 0 1\n")
    err = expect_error(read_g2o, path, 3)
    assert isinstance(err, GraphError) and err.edge == 0


def test_graph_error_of_remapped_ids_names_the_file_ids(tmp_path):
    text = "VERTEX_SE2 10 0 0 0\nVERTEX_SE2 20 1 0 0\nEDGE_SE2 20 10 1 0 0 1 0 0 0 0 1\n"
    path = write_bytes(tmp_path / "bad.g2o", text)
    expect_error(read_g2o, path, 3, "edge 1-0", "not positive definite", "ids 20 10 in the file")


def test_writing_non_finite_poses_is_refused(tmp_path):
    graph = read_g2o(write_bytes(tmp_path / "a.g2o", V01 + f"EDGE_SE2 0 1 1 0 0 {INFO}\n"))
    with pytest.raises(InputError, match="non-finite pose 1"):
        write_g2o(tmp_path / "b.g2o", graph, np.array([[0.0, 0, 0], [np.nan, 0, 0]]))
    with pytest.raises(InputError, match="shape"):
        write_g2o(tmp_path / "b.g2o", graph, np.zeros((3, 3)))
    assert not (tmp_path / "b.g2o").exists()


# ----- property: random graphs round-trip exactly ------------------------------------------

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@st.composite
def graphs(draw) -> PoseGraph:
    n = draw(st.integers(2, 8))
    ids = draw(st.lists(st.integers(-(2**63), 2**63 - 1), min_size=n, max_size=n, unique=True))
    m = draw(st.integers(0, 10))
    i = np.array(draw(st.lists(st.integers(0, n - 1), min_size=m, max_size=m)), dtype=np.int64)
    step = np.array(draw(st.lists(st.integers(1, n - 1), min_size=m, max_size=m)), dtype=np.int64)
    j = (i + step) % n
    meas = np.array(draw(st.lists(finite, min_size=3 * m, max_size=3 * m))).reshape(m, 3)
    diag = draw(st.lists(st.floats(1e-3, 1e6), min_size=3 * m, max_size=3 * m))
    off = draw(st.lists(st.floats(-1e-4, 1e-4), min_size=3 * m, max_size=3 * m))
    info = np.zeros((m, 3, 3))
    info[:, [0, 1, 2], [0, 1, 2]] = np.reshape(diag, (m, 3))
    off_arr = np.reshape(off, (m, 3))
    for k, (r, c) in enumerate(((0, 1), (0, 2), (1, 2))):
        info[:, r, c] = info[:, c, r] = off_arr[:, k]
    with_initial = draw(st.booleans()) or m == 0
    initial = (
        np.array(draw(st.lists(finite, min_size=3 * n, max_size=3 * n))).reshape(n, 3)
        if with_initial
        else None
    )
    return PoseGraph(
        n, i, j, meas, info, vertex_ids=np.array(sorted(ids)), initial=initial, name="h"
    )


@settings(max_examples=60, deadline=None)
@given(graphs())
def test_random_graph_round_trip(tmp_path_factory, graph):
    path = tmp_path_factory.mktemp("rt") / "g.g2o"
    write_g2o(path, graph)
    again = read_g2o(path)
    if graph.initial is None:
        # without vertex lines, the poses are the ids the edges use
        used = np.unique(np.concatenate([graph.i, graph.j]))
        graph = graph.replace(
            n_poses=len(used),
            vertex_ids=graph.ids[used],
            i=np.searchsorted(used, graph.i),
            j=np.searchsorted(used, graph.j),
        )
    if again.vertex_ids is None:
        again = again.replace(vertex_ids=np.arange(again.n_poses))
    assert_same_graph(graph, again.replace(name="h"))
