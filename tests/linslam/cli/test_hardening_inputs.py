"""The CLI on numerical and parsed inputs at their limits (issue 20, items 9, 11, 14, 15).

- information of 1e300 or 1e-300 for FAST-Sync, graphs of one pose or of poses without edges
  for every back-end, noise options of `generate` beyond any physical sense;
- numbers in g2o, TORO and CSV files read exactly as a C program in the C locale reads them
  (`1_0`, Arabic-Indic or full-width digits and Unicode spaces are refused at their line);
- `solve --latlon` with fixes that cannot orient the map (one fix, or all at one point);
- GPS sigmas whose weight 1/sigma^2 cannot be formed.

Each test runs `linslam.cli.main` in process and checks the exit code, that stderr is one line
naming the file, line or value, and that nothing else was written or changed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from linslam.graph import PoseGraph
from linslam.io import read_g2o, write_g2o, write_gps_csv, write_toro, write_trajectory_csv
from linslam.methods import available_methods
from tests.linslam.cli.test_hardening import loop_graph, one_error_line, run_cli

METHODS = sorted(available_methods())


def weighted_loop(factor: float = 1.0) -> PoseGraph:
    """`loop_graph` with information that differs per edge (so relative weights matter),
    all of it multiplied by `factor`."""
    graph = loop_graph()
    per_edge = np.random.default_rng(5).uniform(0.2, 5.0, graph.n_edges)
    return graph.replace(information=graph.information * (per_edge * factor)[:, None, None])


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under `folder` with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


# ----- item 9: FAST-Sync on information near the limits of a double -------------------------


@pytest.mark.parametrize("factor", [1e300, 1e-300])
def test_fastsync_gives_the_same_estimate_on_rescaled_information(capsys, tmp_path, factor):
    plain, scaled = tmp_path / "plain.g2o", tmp_path / "scaled.g2o"
    write_g2o(plain, weighted_loop())
    write_g2o(scaled, weighted_loop(factor))
    for graph in (plain, scaled):
        code, _, err = run_cli(capsys, "solve", graph, "--method", "fastsync",
                               "-o", graph.with_suffix(".out.g2o"))
        assert code == 0 and err == "", err
    expected = read_g2o(plain.with_suffix(".out.g2o")).initial
    got = read_g2o(scaled.with_suffix(".out.g2o")).initial
    assert expected is not None and got is not None
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


def test_fastsync_refuses_sigmas_no_double_can_weigh_together(capsys, tmp_path):
    graph = loop_graph()
    info = graph.information.copy()
    info[:5] *= 1e-300
    info[5:] *= 1e300
    path = tmp_path / "g.g2o"
    write_g2o(path, graph.replace(information=info))
    code, out, err = run_cli(capsys, "solve", path, "--method", "fastsync",
                             "-o", tmp_path / "o.g2o")
    assert code == 2 and out == ""
    one_error_line(err, "fastsync", "(line ", "differ by a factor")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.g2o"]


@pytest.mark.parametrize("factor", ["1e300", "1e-300"])
def test_no_back_end_prints_a_traceback_on_extreme_information(capsys, tmp_path, factor):
    path = tmp_path / "g.g2o"
    path.write_text("".join(f"VERTEX_SE2 {k} {k} 0 0\n" for k in range(3))
                    + "".join(f"EDGE_SE2 {a} {b} {b - a} 0.01 0.02 {factor} 0 0 {factor} 0 "
                              f"{factor}\n" for a, b in ((0, 1), (1, 2), (0, 2))))
    for method in METHODS:
        code, _, err = run_cli(capsys, "solve", path, "--method", method)
        assert code in (0, 1, 2), (method, err)
        if code == 0:
            assert "Traceback" not in err, (method, err)
        else:
            one_error_line(err, method.split("+")[0].split("-")[0])
        if method == "fastsync":
            assert code == 0, err


@pytest.mark.parametrize("method", METHODS)
def test_every_back_end_solves_a_graph_of_one_pose(capsys, tmp_path, method):
    path = tmp_path / "one.g2o"
    path.write_text("VERTEX_SE2 7 1.5 -2 0.25\n")
    out = tmp_path / "out.g2o"
    code, _, err = run_cli(capsys, "solve", path, "--method", method, "-o", out)
    assert code == 0, err
    assert "Traceback" not in err
    assert out.read_text() == "VERTEX_SE2 7 1.5 -2.0 0.25\n"


@pytest.mark.parametrize("method", METHODS)
def test_every_back_end_refuses_two_poses_without_an_edge(capsys, tmp_path, method):
    path = tmp_path / "two.g2o"
    path.write_text("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\n")
    code, out, err = run_cli(capsys, "solve", path, "--method", method, "-o", tmp_path / "o.g2o")
    assert code == 2 and out == ""
    one_error_line(err, "two.g2o is disconnected: 2 components")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["two.g2o"]


# ----- item 9: generate's noise options within physical ranges ------------------------------


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--noise-t", "1e308"], "--noise-t 1e+308 is out of range"),
        (["--noise-t", "1e-200"], "--noise-t 1e-200 is out of range"),
        (["--noise-t-y", "1e308"], "--noise-t-y 1e+308 is out of range"),
        (["--noise-r", "1e-308"], "--noise-r 1e-308 is out of range"),
        (["--noise-spread", "1e308"], "--noise-spread 1e+308 is out of range"),
        (["--noise-spread", "1000"], "--noise-spread 1000.0 is out of range"),
        (["--noise-dof", "1e-300"], "--noise-dof 1e-300 is out of range"),
        (["--gps-every", "5", "--gps-sigma", "1e308"], "--gps-sigma 1e+308 is out of range"),
        (["--gps-every", "5", "--gps-sigma", "1e-300"], "--gps-sigma 1e-300 is out of range"),
        (["--gps-every", "5", "--gps-error", "gauss-markov", "--gps-bias-sigma", "1e308"],
         "--gps-bias-sigma 1e+308 is out of range"),
        (["--gps-every", "5", "--gps-error", "gauss-markov", "--gps-tau", "1e-308"],
         "--gps-tau 1e-308 is out of range"),
        (["--noise-t", "1e-9"], "condition number up to 5.02e+14"),
    ],
)
def test_generate_refuses_noise_beyond_physical_ranges(capsys, tmp_path, args, needle):
    code, out, err = run_cli(capsys, "generate", "manhattan", "--n", "40", *args,
                             "-o", tmp_path / "g")
    assert code == 2 and out == ""
    one_error_line(err, needle)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args", [["--noise-spread", "100"], ["--noise-t", "1e-6"],
                                  ["--noise-t", "1000"], ["--noise-dof", "1"]])
def test_generate_accepts_the_ends_of_the_ranges(capsys, tmp_path, args):
    code, _, err = run_cli(capsys, "generate", "manhattan", "--n", "40", *args,
                           "-o", tmp_path / "g")
    assert code == 0 and err == "", err
    assert read_g2o(tmp_path / "g.g2o").n_poses == 40


# ----- item 11: numbers as the C locale reads them ------------------------------------------

V01 = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\n"
INFO = "1 0 0 1 0 1"


@pytest.mark.parametrize(
    "text, shown",
    [
        ("1_0", "'1_0'"),
        ("\u0661", "'\u0661'"),  # Arabic-Indic digit one
        ("\uff11", "'\uff11'"),  # full-width digit one
        ("1\u2003", "'1\\u2003'"),  # an em space glued to the number
        ("0x10", "'0x10'"),
    ],
)
def test_g2o_refuses_numbers_the_c_locale_does_not_read(capsys, tmp_path, text, shown):
    path = tmp_path / "g.g2o"
    path.write_text(V01 + f"EDGE_SE2 0 1 {text} 0 0 {INFO}\n", encoding="utf-8")
    code, out, err = run_cli(capsys, "info", path)
    assert code == 2 and out == ""
    one_error_line(err, "g.g2o:3:", "non-numeric field", shown, "field 3 of EDGE_SE2")


def test_g2o_refuses_a_unicode_space_between_fields(capsys, tmp_path):
    path = tmp_path / "g.g2o"
    path.write_text(V01 + f"EDGE_SE2 0 1 1\u00a00 0 {INFO}\n", encoding="utf-8")
    code, _, err = run_cli(capsys, "info", path)
    assert code == 2
    one_error_line(err, "g.g2o:3:", "EDGE_SE2 expects 11 fields, got 10")


@pytest.mark.parametrize("vertex_id", ["1_0", "\u0661", "\uff11"])
def test_g2o_refuses_ids_the_c_locale_does_not_read(capsys, tmp_path, vertex_id):
    path = tmp_path / "g.g2o"
    path.write_text(f"VERTEX_SE2 0 0 0 0\nVERTEX_SE2 {vertex_id} 1 0 0\n", encoding="utf-8")
    code, _, err = run_cli(capsys, "info", path)
    assert code == 2
    one_error_line(err, "g.g2o:2:", f"VERTEX_SE2 id {vertex_id!r} is not an integer")


def test_toro_refuses_an_underscore_in_a_number(capsys, tmp_path):
    path = tmp_path / "g.graph"
    write_toro(path, loop_graph())
    lines = path.read_text().splitlines(keepends=True)
    edge = next(k for k, text in enumerate(lines) if text.startswith("EDGE2"))
    lines[edge] = lines[edge].replace("EDGE2 0 1 ", "EDGE2 0 1 1_0 ", 1).rsplit(" ", 1)[0] + "\n"
    path.write_text("".join(lines))
    code, _, err = run_cli(capsys, "info", path)
    assert code == 2
    one_error_line(err, f"g.graph:{edge + 1}:", "'1_0'")


@pytest.mark.parametrize("text, value", [("1.", 1.0), (".5", 0.5), ("+1e-3", 1e-3),
                                         ("-2E2", -200.0), ("007", 7.0)])
def test_g2o_reads_every_c_locale_number_form(tmp_path, text, value):
    path = tmp_path / "g.g2o"
    path.write_text(V01 + f"EDGE_SE2 0 1 {text} 0 0 {INFO}\n")
    assert read_g2o(path).measurement[0, 0] == value


@pytest.mark.parametrize("text", ["inf", "-Infinity", "nan"])
def test_g2o_still_refuses_inf_and_nan_as_non_finite(capsys, tmp_path, text):
    path = tmp_path / "g.g2o"
    path.write_text(V01 + f"EDGE_SE2 0 1 {text} 0 0 {INFO}\n")
    code, _, err = run_cli(capsys, "info", path)
    assert code == 2
    one_error_line(err, "g.g2o:3:", "non-finite value")


def test_gps_csv_refuses_an_underscore_in_a_number(capsys, tmp_path):
    graph = tmp_path / "g.g2o"
    write_g2o(graph, loop_graph())
    fixes = tmp_path / "f.csv"
    fixes.write_text("node,lat,lon,sigma_m\n0,30,120,2\n5,30.001,120,1_0\n")
    code, _, err = run_cli(capsys, "solve", graph, "--method", "linear", "--gps", fixes,
                           "-o", tmp_path / "o.g2o")
    assert code == 2
    one_error_line(err, "f.csv:3:", "'1_0'")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.csv", "g.g2o"]


def test_truth_csv_refuses_full_width_digits(capsys, tmp_path):
    graph = loop_graph()
    est = tmp_path / "est.g2o"
    write_g2o(est, graph)
    truth = tmp_path / "truth.csv"
    assert graph.initial is not None
    write_trajectory_csv(truth, graph.ids, graph.initial)
    lines = truth.read_text(encoding="utf-8").splitlines(keepends=True)
    lines[2] = "1,\uff15,0,0\n"
    truth.write_text("".join(lines), encoding="utf-8")
    code, _, err = run_cli(capsys, "eval", est, "--truth", truth)
    assert code == 2
    one_error_line(err, "truth.csv:3:", "'\uff15'")


# ----- item 14: --latlon needs fixes at two distinct points ---------------------------------


def gps_files(tmp_path: Path, lat: list[float], lon: list[float]) -> tuple[Path, Path]:
    graph = tmp_path / "g.g2o"
    write_g2o(graph, loop_graph())
    fixes = tmp_path / "f.csv"
    write_gps_csv(fixes, np.arange(0, 5 * len(lat), 5), lat, lon, np.full(len(lat), 2.0))
    return graph, fixes


@pytest.mark.parametrize("method", ["linear", "gtsam-lm"])
@pytest.mark.parametrize(
    "lat, lon, needle",
    [
        ([30.0], [120.0], "one GPS fix fixes the map's position but not its orientation"),
        ([30.0, 30.0], [120.0, 120.0], "all 2 GPS fixes lie within 0.001 m of one point"),
    ],
)
def test_latlon_refuses_fixes_that_cannot_orient_the_map(capsys, tmp_path, method, lat, lon,
                                                          needle):
    graph, fixes = gps_files(tmp_path, lat, lon)
    out = tmp_path / "out.csv"
    out.write_text("kept\n")
    before = snapshot(tmp_path)
    code, stdout, err = run_cli(capsys, "solve", graph, "--method", method, "--gps", fixes,
                                "--latlon", "-o", out)
    assert code == 2 and stdout == ""
    one_error_line(err, "f.csv", needle, "two distinct points")
    assert snapshot(tmp_path) == before


def test_latlon_with_two_distinct_fixes_is_written(capsys, tmp_path):
    graph, fixes = gps_files(tmp_path, [30.0, 30.0001], [120.0, 120.0])
    out = tmp_path / "out.csv"
    code, _, err = run_cli(capsys, "solve", graph, "--method", "gtsam-lm", "--gps", fixes,
                           "--latlon", "-o", out)
    assert code == 0, err
    assert out.read_text().startswith("id,lat,lon,heading\n")


# ----- item 15: GPS sigmas whose weight cannot be formed ------------------------------------


@pytest.mark.parametrize("sigma", ["1e-200", "1e101"])
@pytest.mark.parametrize("repeated", [False, True])
def test_gps_sigma_outside_the_usable_range_is_refused_at_its_line(capsys, tmp_path, sigma,
                                                                    repeated):
    graph = tmp_path / "g.g2o"
    write_g2o(graph, loop_graph())
    rows = ["0,30,120,2", "5,30.001,120,2", "10,30.001,120.001,2"]
    rows.append(f"{0 if repeated else 15},30,120.001,{sigma}")
    fixes = tmp_path / "f.csv"
    fixes.write_text("node,lat,lon,sigma_m\n" + "".join(r + "\n" for r in rows))
    code, out, err = run_cli(capsys, "solve", graph, "--method", "linear", "--gps", fixes,
                             "-o", tmp_path / "o.g2o")
    assert code == 2 and out == ""
    one_error_line(err, "f.csv:5:", f"sigma_m {float(sigma)!r}", "[1e-100, 1e+100] m")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.csv", "g.g2o"]


@pytest.mark.parametrize("method", ["linear", "fastsync"])  # neither uses two fixes
def test_latlon_refuses_an_estimate_that_puts_the_fixed_poses_at_one_point(capsys, tmp_path,
                                                                           method):
    # pose 1 is pose 0 turned on the spot: two distinct fixes cannot say how the map is turned
    graph = tmp_path / "g.g2o"
    graph.write_text("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 0 0 1\nEDGE_SE2 0 1 0 0 1 1 0 0 1 0 1\n")
    fixes = tmp_path / "f.csv"
    write_gps_csv(fixes, [0, 1], [30.0, 30.0001], [120.0, 120.0], [2.0, 2.0])
    before = snapshot(tmp_path)
    code, _, err = run_cli(capsys, "solve", graph, "--method", method, "--gps", fixes,
                           "--latlon", "-o", tmp_path / "out.csv")
    assert code == 2
    lines = err.splitlines()
    if method == "linear":  # first the warning that the two fixes are skipped
        assert len(lines) == 2 and lines[0].startswith("linslam: warning: linear: 2 GPS fix")
    one_error_line(lines[-1], "estimate puts all 2 poses with GPS fixes within 0.001 m")
    assert snapshot(tmp_path) == before
