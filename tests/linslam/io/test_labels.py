"""Edge label CSV files: round trip and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from linslam.errors import InputError
from linslam.graph import EdgeKind
from linslam.io import read_labels_csv, write_labels_csv
from tests.linslam.io._helpers import expect_error, write_bytes


@settings(max_examples=40, deadline=None)
@given(st.lists(st.sampled_from(list(EdgeKind)), max_size=50))
def test_round_trip(tmp_path_factory, kinds):
    codes = np.array(kinds, dtype=np.int8)
    path = tmp_path_factory.mktemp("labels") / "l.csv"
    write_labels_csv(path, codes)
    edges, got = read_labels_csv(path)
    assert edges.tolist() == list(range(len(kinds)))
    assert got.dtype == np.int8 and got.tolist() == codes.tolist()


def test_file_text_and_case_insensitive_kinds(tmp_path):
    write_labels_csv(tmp_path / "l.csv", np.array([0, 1, 2], dtype=np.int8))
    assert (tmp_path / "l.csv").read_text() == "edge,kind\n0,odometry\n1,loop\n2,outlier\n"
    edges, kinds = read_labels_csv(
        write_bytes(tmp_path / "m.csv", "edge,kind\n5, LOOP\n2,Outlier\n")
    )
    assert edges.tolist() == [5, 2] and kinds.tolist() == [EdgeKind.LOOP, EdgeKind.OUTLIER]


BAD = [
    ("empty", "", 1, ("empty file",)),
    ("kind", "edge,kind\n0,odometry\n1,closure\n", 3, ("unknown edge kind 'closure'",)),
    ("fields", "edge,kind\n0\n", 2, ("expects 2 fields, got 1",)),
    ("negative", "edge,kind\n-1,loop\n", 2, ("negative",)),
    ("twice", "edge,kind\n0,loop\n\n0,loop\n", 4, ("edge 0 is labelled twice",)),
    ("index", "edge,kind\nfirst,loop\n", 2, ("'first' is not an integer",)),
]


@pytest.mark.parametrize(
    ("content", "line", "needles"), [b[1:] for b in BAD], ids=[b[0] for b in BAD]
)
def test_bad_input(tmp_path, content, line, needles):
    expect_error(read_labels_csv, write_bytes(tmp_path / "l.csv", content), line, *needles)


def test_writer_refuses_unknown_codes(tmp_path):
    with pytest.raises(InputError, match="codes must be"):
        write_labels_csv(tmp_path / "l.csv", np.array([0, 3]))
