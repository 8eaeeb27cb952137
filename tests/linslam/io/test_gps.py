"""GPS CSV files: exact round trip and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from linslam.errors import InputError
from linslam.io import read_gps_csv, write_gps_csv
from tests.linslam.io._helpers import expect_error, write_bytes

HEADER = "node,lat,lon,sigma_m\n"


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(-(2**63), 2**63 - 1),
            st.floats(-90, 90),
            st.floats(-180, 180),
            st.floats(min_value=5e-324, allow_infinity=False),
        ),
        max_size=20,
    )
)
def test_round_trip_is_exact(tmp_path_factory, fixes):
    ids = np.array([f[0] for f in fixes], dtype=np.int64)
    lat, lon, sigma = (np.array([f[k] for f in fixes], dtype=np.float64) for k in (1, 2, 3))
    path = tmp_path_factory.mktemp("gps") / "g.csv"
    write_gps_csv(path, ids, lat, lon, sigma)
    got = read_gps_csv(path)
    for a, b in zip(got, (ids, lat, lon, sigma), strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def test_repeated_nodes_are_kept(tmp_path):
    nodes, lat, _, _ = read_gps_csv(
        write_bytes(tmp_path / "g.csv", HEADER + "3,30,120,2\n3,30.1,120,2\n")
    )
    assert nodes.tolist() == [3, 3] and lat.tolist() == [30.0, 30.1]


BAD = [
    ("empty", "", 1, ("empty file",)),
    ("header", "node,lat,lon\n", 1, ("expected the header line 'node,lat,lon,sigma_m'",)),
    ("fields", HEADER + "1,30,120\n", 2, ("expects 4 fields, got 3",)),
    ("word", HEADER + "1,30,east,2\n", 2, ("'east'",)),
    ("nan", HEADER + "1,30,120,2\n2,nan,120,2\n", 3, ("non-finite value nan",)),
    ("sigma", HEADER + "1,30,120,2\n2,30,120,0\n", 3, ("sigma_m must be > 0",)),
    ("lat", HEADER + "1,91,120,2\n", 2, ("latitude outside",)),
    ("lon", HEADER + "1,30,-181,2\n", 2, ("longitude outside",)),
    ("node", HEADER + "a,30,120,2\n", 2, ("node 'a' is not an integer",)),
]


@pytest.mark.parametrize(
    ("content", "line", "needles"), [b[1:] for b in BAD], ids=[b[0] for b in BAD]
)
def test_bad_input(tmp_path, content, line, needles):
    expect_error(read_gps_csv, write_bytes(tmp_path / "g.csv", content), line, *needles)


def test_writer_refuses_mismatched_lengths(tmp_path):
    with pytest.raises(InputError, match="2 nodes"):
        write_gps_csv(tmp_path / "g.csv", [1, 2], [30.0], [120.0, 120.0], [1.0, 1.0])
