"""`linslam solve --gps` bad input, warnings and `--latlon` output, through the CLI."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from linslam import se2
from linslam.cli import main
from linslam.geo import LocalProjection, geodesic_distance, projection_from_crs
from linslam.graph import PoseGraph
from linslam.io import read_gps_csv, write_g2o, write_gps_csv

N = 40


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def files(tmp_path) -> tuple[Path, Path, np.ndarray]:
    """A noise-free chain with vertex ids 100.., its GPS fixes every 4 poses, and its truth."""
    rng = np.random.default_rng(0)
    truth = np.zeros((N, 3))
    for k in range(1, N):
        truth[k] = se2.compose(truth[k - 1], [1.0, 0.0, rng.normal(0, 0.3)])
    i = np.arange(N - 1)
    z = se2.between(truth[i], truth[i + 1])
    info = np.tile(np.diag([100.0, 100.0, 1000.0]), (N - 1, 1, 1))
    g = PoseGraph(N, i, i + 1, z, info, vertex_ids=np.arange(100, 100 + N), initial=truth)
    gpath = tmp_path / "g.g2o"
    write_g2o(gpath, g, truth)
    node = np.arange(0, N, 4)
    lat, lon = LocalProjection(30.0, 120.0).to_geodetic(truth[node, :2])
    fpath = tmp_path / "g.gps.csv"
    write_gps_csv(fpath, 100 + node, lat, lon, np.full(len(node), 2.0))
    return gpath, fpath, truth


def rewrite(path: Path, rows: list[str]) -> Path:
    out = path.with_name("bad.csv")
    out.write_text("node,lat,lon,sigma_m\n" + "".join(r + "\n" for r in rows))
    return out


def one_line_error(code: int, err: str, *needles: str) -> None:
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err
    for n in needles:
        assert n in err, err


@pytest.mark.parametrize(
    "rows, needles",
    [
        (["100,30,120,2", "104,91,120,2"], ("bad.csv:3", "latitude outside [-90, 90]")),
        (["100,30,120,2", "104,30,180.5,2"], ("bad.csv:3", "longitude outside [-180, 180]")),
        (["100,30,120,2", "104,nan,120,2"], ("bad.csv:3", "non-finite value nan")),
        (["100,30,120,2", "104,30,120,2", "999,30,120,2"],
         ("bad.csv:4", "node 999, which is not a pose")),
        (["100,30,120,2", "104,30,120,2", "108,30,120,2"], ("bad.csv", "lie at one point")),
    ],
    ids=["latitude", "longitude", "nan", "no-pose", "one-point"],
)
@pytest.mark.parametrize("method", ["linear-best", "gtsam-lm"])
def test_bad_gps_files_are_one_line_errors(capsys, files, rows, needles, method):
    gpath, fpath, _ = files
    code, _, err = run_cli(capsys, "solve", str(gpath), "--method", method, "--gps",
                           str(rewrite(fpath, rows)))
    one_line_error(code, err, *needles)


def test_fewer_than_three_fixes_warn_and_the_solve_goes_on(capsys, files, tmp_path):
    gpath, fpath, _ = files
    bad = rewrite(fpath, ["100,30,120,2", "108,30.0001,120,2"])
    code, out, err = run_cli(capsys, "solve", str(gpath), "--method", "linear-best", "--gps",
                             str(bad), "-o", str(tmp_path / "o.g2o"))
    assert code == 0 and "status ok" in out
    assert err.count("\n") == 1 and "warning" in err and "fewer than 3" in err


def test_several_fixes_of_one_pose_are_averaged(capsys, files, tmp_path):
    gpath, fpath, _ = files
    from linslam.io import read_graph
    from linslam.io.gps import gps_fixes_from_csv

    ids, lat_a, lon_a, sigma = read_gps_csv(fpath)
    lat, lon, sigma = lat_a.tolist(), lon_a.tolist(), sigma.tolist()
    rows = [f"{a},{b!r},{c!r},{d!r}" for a, b, c, d in zip(ids, lat, lon, sigma, strict=True)]
    rows += [f"104,{lat[1] + 1e-5!r},{lon[1]!r},1.0", f"104,{lat[1] - 2e-5!r},{lon[1]!r},4.0"]
    bad = rewrite(fpath, rows)
    code, out, err = run_cli(capsys, "solve", str(gpath), "--method", "linear-best", "--gps",
                             str(bad))
    assert code == 0, err
    assert err.count("\n") == 1 and "1 pose(s) have several GPS fixes" in err
    fixes, _ = gps_fixes_from_csv(read_graph(gpath), bad)
    assert len(fixes) == len(ids) and fixes.node[1] == 4
    # inverse-variance weights 1/4, 1, 1/16 on offsets 0, +1e-5, -2e-5 degrees of latitude
    w = np.array([1 / 4, 1.0, 1 / 16])
    expect = lat[1] + (w @ np.array([0.0, 1e-5, -2e-5])) / w.sum()
    assert geodesic_distance(fixes.lat[1], fixes.lon[1], expect, lon[1]) < 1e-4
    assert abs(fixes.sigma_m[1] - 1 / np.sqrt(w.sum())) < 1e-12


def test_averaging_is_right_across_the_antimeridian(tmp_path, files):
    from linslam.io import read_graph
    from linslam.io.gps import gps_fixes_from_csv

    gpath, fpath, _ = files
    bad = rewrite(fpath, ["100,10,179.99999,1", "100,10,-179.99999,1", "104,10.001,180,1",
                          "108,10,-179.999,1"])
    fixes, _ = gps_fixes_from_csv(read_graph(gpath), bad)
    assert abs(abs(fixes.lon[0]) - 180.0) < 1e-9 and abs(fixes.lat[0] - 10.0) < 1e-9


@pytest.mark.parametrize("mode", ["triangles", "absolute", "both"])
def test_latlon_output_is_the_estimate_in_the_gps_frame(capsys, files, tmp_path, mode):
    gpath, fpath, truth = files
    out = tmp_path / "est.csv"
    code, _, err = run_cli(capsys, "solve", str(gpath), "--method", "linear-best", "--gps",
                           str(fpath), "--set", f"gps_mode={mode}", "-o", str(out), "--latlon")
    assert code == 0, err
    with open(out) as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["id", "lat", "lon", "heading"] and len(rows) == N + 1
    data = np.array(rows[1:], dtype=float)
    assert data[:, 0].tolist() == list(range(100, 100 + N))
    # noise-free: the georeferenced positions are the truth's (the truth was georeferenced
    # with the local frame at 30 N 120 E, where pose 0 is)
    lat, lon = LocalProjection(30.0, 120.0).to_geodetic(truth[:, :2])
    assert geodesic_distance(data[:, 1], data[:, 2], lat, lon).max() < 1e-5
    north = LocalProjection(30.0, 120.0).north_angle(lat, lon)
    expect = np.degrees(north - truth[:, 2]) % 360
    dh = (data[:, 3] - expect + 180) % 360 - 180
    assert np.abs(dh).max() < 1e-6 and (data[:, 3] >= 0).all() and (data[:, 3] < 360).all()


def test_latlon_for_other_methods_and_without_gps(capsys, files, tmp_path):
    gpath, fpath, truth = files
    out = tmp_path / "lm.csv"
    code, _, err = run_cli(capsys, "solve", str(gpath), "--method", "gtsam-lm", "--gps",
                           str(fpath), "-o", str(out), "--latlon")
    assert code == 0, err
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    lat, lon = LocalProjection(30.0, 120.0).to_geodetic(truth[:, :2])
    assert geodesic_distance(data[:, 1], data[:, 2], lat, lon).max() < 1e-4
    code, _, err = run_cli(capsys, "solve", str(gpath), "--method", "linear-best", "-o",
                           str(out), "--latlon")
    one_line_error(code, err, "--latlon needs --gps")


def test_frame_names_round_trip():
    p = LocalProjection(30.0, 120.0)
    assert projection_from_crs(p.crs) == p


def test_generate_writes_gauss_markov_gps(capsys, tmp_path):
    prefix = tmp_path / "m"
    code, _, err = run_cli(capsys, "generate", "manhattan", "--n", "300", "--gps-every", "5",
                           "--gps-sigma", "0.5", "--gps-error", "gauss-markov",
                           "--gps-bias-sigma", "1.5", "--gps-tau", "30", "-o", str(prefix))
    assert code == 0, err
    _, _, _, sigma = read_gps_csv(str(prefix) + ".gps.csv")
    np.testing.assert_allclose(sigma, np.hypot(0.5, 1.5))
    code, _, err = run_cli(capsys, "generate", "manhattan", "--n", "50", "--gps-every", "5",
                           "--gps-error", "pink", "-o", str(prefix))
    assert code == 2 and err.count("\n") == 1
    code, _, err = run_cli(capsys, "generate", "manhattan", "--n", "50", "--gps-every", "5",
                           "--gps-error", "gauss-markov", "--gps-tau", "0", "-o", str(prefix))
    one_line_error(code, err, "tau")
