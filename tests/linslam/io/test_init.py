"""The package API (`read_graph`/`write_graph` dispatch) and every reader against garbage."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from linslam.errors import InputError
from linslam.graph import PoseGraph
from linslam.io import (
    read_g2o,
    read_gps_csv,
    read_graph,
    read_labels_csv,
    read_toro,
    read_trajectory,
    read_trajectory_csv,
    read_tum,
    write_graph,
)
from tests.linslam.io._helpers import assert_same_graph, expect_error, write_bytes

G2O_TEXT = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n"
TORO_TEXT = "VERTEX2 0 0 0 0\nVERTEX2 1 1 0 0\nEDGE2 0 1 1 0 0 1 0 1 1 0 0\n"


@pytest.mark.parametrize("text", [G2O_TEXT, TORO_TEXT], ids=["g2o", "toro"])
def test_unknown_suffix_is_sniffed_from_the_first_tag(tmp_path, text):
    graph = read_graph(write_bytes(tmp_path / "graph.txt", "# comment\n\n" + text))
    assert (graph.n_poses, graph.n_edges) == (2, 1)
    assert np.array_equal(graph.information[0], np.eye(3))


def test_suffix_wins_over_content(tmp_path):
    expect_error(
        read_graph, write_bytes(tmp_path / "a.graph", G2O_TEXT), 1, "unknown tag 'VERTEX_SE2'"
    )
    expect_error(read_graph, write_bytes(tmp_path / "a.g2o", TORO_TEXT), 1, "unknown tag 'VERTEX2'")


def test_unknown_first_tag(tmp_path):
    expect_error(
        read_graph, write_bytes(tmp_path / "a.dat", "\nPOINT 1 2\n"), 2, "unknown tag 'POINT'"
    )


def test_write_graph_picks_the_format_by_suffix(tmp_path):
    graph = read_graph(write_bytes(tmp_path / "in.g2o", G2O_TEXT))
    write_graph(tmp_path / "out.graph", graph)
    write_graph(tmp_path / "out.g2o", graph)
    assert (tmp_path / "out.graph").read_text().startswith("VERTEX2 0 ")
    assert (tmp_path / "out.g2o").read_text().startswith("VERTEX_SE2 0 ")
    assert_same_graph(read_toro(tmp_path / "out.graph"), read_g2o(tmp_path / "out.g2o"))


def test_failed_write_keeps_the_old_file(tmp_path):
    graph = read_graph(write_bytes(tmp_path / "in.g2o", G2O_TEXT))
    write_graph(tmp_path / "out.g2o", graph)
    before = (tmp_path / "out.g2o").read_bytes()
    with pytest.raises(InputError):
        write_graph(tmp_path / "out.g2o", graph, np.full((2, 3), np.nan))
    assert (tmp_path / "out.g2o").read_bytes() == before


# ----- garbage: every reader either parses or raises InputError, nothing else ---------------

TAGS = [
    "VERTEX_SE2",
    "EDGE_SE2",
    "FIX",
    "VERTEX2",
    "EDGE2",
    "id,x,y,theta",
    "node,lat,lon,sigma_m",
    "edge,kind",
    "#",
    "loop",
    "odometry",
    "outlier",
]
numbers = st.one_of(
    st.integers(-3, 5).map(str),
    st.integers().map(str),
    st.floats().map(repr),
    st.sampled_from(["nan", "inf", "-inf", "1e308", "-1e308", "1e-320", "0x10", "1_0", "+1", "٣"]),
)
tokens = st.one_of(st.sampled_from(TAGS), numbers, st.text(max_size=6))
separators = st.sampled_from([" ", ",", "\t", ", ", "  "])


@st.composite
def garbage_line(draw) -> str:
    words = draw(st.lists(tokens, max_size=13))
    sep = draw(separators)
    return sep.join(words)


@st.composite
def near_valid_line(draw, vertex: str, edge: str) -> str:
    """A well-formed record with random ids and numbers: reaches the graph validation."""
    tag = draw(st.sampled_from([vertex, edge, edge, "FIX"]))
    n_ids, n_values = {vertex: (1, 3), edge: (2, 9), "FIX": (1, 0)}[tag]
    ids = [str(draw(st.integers(-1, 4))) for _ in range(n_ids)]
    values = [
        draw(st.one_of(st.sampled_from(["0", "1", "0.5", "-1"]), numbers)) for _ in range(n_values)
    ]
    return " ".join([tag, *ids, *values])


def _encode(lines: list[str]) -> bytes:
    return "\n".join(lines).encode("utf-8", "surrogatepass")


text_files = st.lists(garbage_line(), max_size=12).map(_encode)
byte_files = st.lists(st.binary(max_size=40), max_size=8).map(b"\n".join)


def graph_files(vertex: str, edge: str) -> st.SearchStrategy[bytes]:
    """Mostly well-formed records of one format, now and then a garbage line."""
    line = st.one_of(*[near_valid_line(vertex, edge)] * 15, garbage_line())
    return st.lists(line, max_size=10).map(_encode)


csv_rows = st.lists(st.one_of(numbers, st.sampled_from(["loop", "odometry", "x"])), max_size=5)
csv_files = st.tuples(
    st.sampled_from(["id,x,y,theta", "node,lat,lon,sigma_m", "edge,kind"]),
    st.lists(st.one_of(csv_rows.map(",".join), garbage_line()), max_size=10),
).map(lambda f: _encode([f[0], *f[1]]))
tum_files = st.lists(
    st.one_of(st.lists(numbers, min_size=8, max_size=8).map(" ".join), garbage_line()),
    max_size=10,
).map(_encode)

READERS = {
    ".g2o": ([read_g2o, read_graph, read_trajectory], graph_files("VERTEX_SE2", "EDGE_SE2")),
    ".graph": ([read_toro, read_graph], graph_files("VERTEX2", "EDGE2")),
    ".csv": ([read_trajectory_csv, read_gps_csv, read_labels_csv, read_trajectory], csv_files),
    ".tum": ([read_tum, read_trajectory], tum_files),
}


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp("garbage")


@pytest.mark.parametrize("suffix", list(READERS))
@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_readers_parse_or_raise_input_error(scratch, suffix, data):
    readers, shaped = READERS[suffix]
    content = data.draw(st.one_of(shaped, text_files, byte_files))
    path = scratch / f"garbage{suffix}"
    path.write_bytes(content)
    for reader in readers:
        try:
            result = reader(path)
        except InputError as err:
            assert "\n" not in str(err) and str(err).startswith(str(path))
            continue
        if isinstance(result, PoseGraph):
            assert result.n_poses >= 1
