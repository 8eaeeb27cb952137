"""Trajectory files: CSV and TUM round trips, the quaternion convention, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from linslam.errors import InputError
from linslam.io import (
    read_g2o,
    read_trajectory,
    read_trajectory_csv,
    read_tum,
    write_trajectory_csv,
    write_tum,
)
from linslam.se2 import wrap_angle
from tests.linslam.io._helpers import expect_error, write_bytes

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@st.composite
def trajectories(draw, elements=finite):
    n = draw(st.integers(0, 20))
    ids = draw(st.lists(st.integers(-(2**63), 2**63 - 1), min_size=n, max_size=n, unique=True))
    poses = draw(hnp.arrays(np.float64, (n, 3), elements=elements))
    return np.array(ids, dtype=np.int64), poses


@settings(max_examples=60, deadline=None)
@given(trajectories())
def test_csv_round_trip_is_exact(tmp_path_factory, traj):
    ids, poses = traj
    path = tmp_path_factory.mktemp("csv") / "t.csv"
    write_trajectory_csv(path, ids, poses)
    ids2, poses2 = read_trajectory_csv(path)
    assert ids2.dtype == np.int64 and ids2.tolist() == ids.tolist()
    assert poses2.shape == (len(ids), 3) and poses2.tobytes() == poses.tobytes()


@settings(max_examples=60, deadline=None)
@given(trajectories(st.floats(-100, 100)), st.booleans())
def test_tum_round_trip(tmp_path_factory, traj, with_stamps):
    ids, poses = traj
    stamps = np.linspace(0.5, 7.25, len(ids)) if with_stamps else None
    path = tmp_path_factory.mktemp("tum") / "t.tum"
    write_tum(path, ids, poses, stamps)
    t, poses2 = read_tum(path)
    assert t.tolist() == (stamps.tolist() if with_stamps else ids.astype(float).tolist())
    assert poses2[:, :2].tobytes() == poses[:, :2].tobytes()
    assert np.all(np.abs(wrap_angle(poses2[:, 2] - poses[:, 2])) <= 1e-13)
    assert np.all((poses2[:, 2] > -np.pi - 1e-15) & (poses2[:, 2] <= np.pi + 1e-15))


def test_tum_line_format_and_quaternion(tmp_path):
    write_tum(tmp_path / "t.tum", [3], [[1.5, -2.0, np.pi / 2]])
    lines = (tmp_path / "t.tum").read_text().splitlines()
    assert lines[0].startswith("#")
    t, x, y, z, qx, qy, qz, qw = map(float, lines[1].split())
    assert (t, x, y, z, qx, qy) == (3.0, 1.5, -2.0, 0.0, 0.0, 0.0)
    # pi / 2 is not exactly representable, so allow the 1-ulp difference of sin and cos
    assert qz == pytest.approx(np.sqrt(0.5), abs=2.3e-16)
    assert qw == pytest.approx(np.sqrt(0.5), abs=2.3e-16)


def test_tum_yaw_of_a_3d_rotation_and_unnormalised_quaternion(tmp_path):
    # yaw 0.3 then a small roll: q = q_z(0.3) * q_x(0.1); and a quaternion scaled by 2
    cz, sz, cx, sx = (float(f(a)) for a in (0.15, 0.05) for f in (np.cos, np.sin))
    q = (cz * sx, sz * sx, sz * cx, cz * cx)  # (qx, qy, qz, qw)
    scaled = (2 * float(np.sin(-1.0)), 2 * float(np.cos(-1.0)))
    text = f"0 1 2 3 {q[0]!r} {q[1]!r} {q[2]!r} {q[3]!r}\n1 0 0 0 0 0 {scaled[0]!r} {scaled[1]!r}\n"
    _, poses = read_tum(write_bytes(tmp_path / "q.tum", text))
    assert poses[0, 2] == pytest.approx(0.3, abs=1e-15)
    assert poses[1, 2] == pytest.approx(-2.0, abs=1e-15)


def test_read_trajectory_dispatches_on_suffix(tmp_path):
    ids, poses = np.array([4, 9]), np.array([[0.0, 1, 0.5], [2, 3, -0.5]])
    write_trajectory_csv(tmp_path / "t.csv", ids, poses)
    write_tum(tmp_path / "t.tum", ids, poses)
    (tmp_path / "t.g2o").write_text("VERTEX_SE2 4 0.0 1 0.5\nVERTEX_SE2 9 2 3 -0.5\n")
    for name in ("t.csv", "t.tum", "t.g2o"):
        got_ids, got = read_trajectory(tmp_path / name)
        assert got_ids.tolist() == [4, 9], name
        np.testing.assert_allclose(got, poses, rtol=0, atol=1e-15)
    assert np.array_equal(read_g2o(tmp_path / "t.g2o").initial, poses)


def test_read_trajectory_of_an_edges_only_graph_is_refused(tmp_path):
    path = write_bytes(tmp_path / "e.g2o", "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n")
    expect_error(read_trajectory, path, None, "no vertex poses")


def test_header_only_is_an_empty_trajectory(tmp_path):
    ids, poses = read_trajectory_csv(write_bytes(tmp_path / "t.csv", "id,x,y,theta\n"))
    assert ids.shape == (0,) and poses.shape == (0, 3)


def test_writer_refuses_mismatched_or_non_finite(tmp_path):
    with pytest.raises(InputError, match="shape"):
        write_trajectory_csv(tmp_path / "t.csv", [0, 1], np.zeros((3, 3)))
    with pytest.raises(InputError, match="non-finite pose 7"):
        write_tum(tmp_path / "t.tum", [7], [[np.inf, 0, 0]])
    assert list(tmp_path.iterdir()) == []


CSV_BAD = [
    ("empty", "", 1, ("empty file",)),
    ("no header", "0,1,2,3\n", 1, ("expected the header line 'id,x,y,theta'",)),
    ("short row", "id,x,y,theta\n0,1,2,3\n1,2,3\n", 3, ("expects 4 fields, got 3",)),
    ("word", "id,x,y,theta\n0,1,two,3\n", 2, ("'two'", "field 3")),
    ("nan", "id,x,y,theta\n\n0,1,2,nan\n", 3, ("non-finite value nan",)),
    ("float id", "id,x,y,theta\n0.5,1,2,3\n", 2, ("'0.5' is not an integer",)),
    ("duplicate id", "id,x,y,theta\n0,1,2,3\n0,1,2,3\n", 3, ("duplicate id 0",)),
]


@pytest.mark.parametrize(
    ("content", "line", "needles"), [b[1:] for b in CSV_BAD], ids=[b[0] for b in CSV_BAD]
)
def test_csv_bad_input(tmp_path, content, line, needles):
    expect_error(read_trajectory_csv, write_bytes(tmp_path / "t.csv", content), line, *needles)


TUM_BAD = [
    ("empty", "", 1, ("empty file",)),
    ("short", "# c\n0 1 2 0 0 0 0\n", 2, ("expects 8 fields, got 7",)),
    ("word", "0 1 2 0 0 0 x 1\n", 1, ("'x'",)),
    ("inf", "0 1 2 0 0 0 0 1\n1 inf 2 0 0 0 0 1\n", 2, ("non-finite value inf",)),
    ("zero quaternion", "0 1 2 0 0 0 0 0\n", 1, ("zero quaternion",)),
]


@pytest.mark.parametrize(
    ("content", "line", "needles"), [b[1:] for b in TUM_BAD], ids=[b[0] for b in TUM_BAD]
)
def test_tum_bad_input(tmp_path, content, line, needles):
    expect_error(read_tum, write_bytes(tmp_path / "t.tum", content), line, *needles)
