"""The CLI on real-world and hostile inputs: duplicate edges, exit codes, strict JSON, output
paths, values that cannot mean anything, full disks, file modes and links.

Each test runs the command (in process through `linslam.cli.main`, or as the console script
where the process matters: resource limits, warnings) and checks the exit code, that stderr is
one line naming the file, line or value, that no traceback is printed and that what was printed
before the error is still there.
"""

from __future__ import annotations

import json
import os
import re
import resource
import stat
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from linslam.cli import build_parser, main
from linslam.graph import PoseGraph
from linslam.io import read_g2o, write_g2o, write_gps_csv, write_trajectory_csv
from tests.linslam.cli.test_cli import small_graph

EXE = Path(sys.executable).parent / "linslam"


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_error_line(err: str, *needles: str) -> str:
    """stderr holds exactly one line, `linslam: error: ...`, with every needle in it."""
    assert "Traceback" not in err and "RuntimeWarning" not in err, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("linslam: error: "), err
    for needle in needles:
        assert needle in lines[0], (needle, err)
    return lines[0]


def strict_json(text: str) -> dict:
    """Parse JSON refusing NaN and Infinity (what strict readers do)."""
    def refuse(name: str) -> None:
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def loop_graph(n: int = 30, seed: int = 0, ids: np.ndarray | None = None) -> PoseGraph:
    """A noisy circle with odometry and three loop closures (test_cli's `small_graph`)."""
    return small_graph(n, seed)[0].replace(vertex_ids=ids)


def graph_file(tmp_path: Path, graph: PoseGraph | None = None, name: str = "g.g2o") -> Path:
    path = tmp_path / name
    write_g2o(path, graph if graph is not None else loop_graph())
    return path


def with_duplicate(tmp_path: Path, edge: int = 12) -> tuple[Path, int, int]:
    """g.g2o with edge `edge` repeated as the last line: (path, its line, the repeat's line)."""
    path = graph_file(tmp_path)
    lines = path.read_text().splitlines(keepends=True)
    edge_lines = [k for k, text in enumerate(lines, 1) if text.startswith("EDGE_SE2")]
    first = edge_lines[edge]
    path.write_text("".join(lines) + lines[first - 1])
    return path, first, len(lines) + 1


# ----- item 3: duplicate edges as the field writes them ---------------------------------------


def test_duplicates_kept_by_default_each_one_measurement(capsys, tmp_path):
    path, first, repeat = with_duplicate(tmp_path)
    code, out, err = run_cli(capsys, "solve", path, "--method", "gtsam-lm", "--json")
    assert code == 0
    summary = strict_json(out)
    assert summary["edges"] == loop_graph().n_edges + 1
    (warning,) = err.splitlines()
    assert warning.startswith("linslam: warning: ") and str(path) in warning
    assert "1 exact duplicate edge(s)" in warning
    assert f"line {repeat} repeats line {first}" in warning
    # a repeated measurement is one more measurement: the same optimum as doubling that edge's
    # information (two identical Gaussian factors multiply to one of twice the information)
    g = loop_graph()
    info = g.information.copy()
    info[12] *= 2.0
    write_g2o(tmp_path / "doubled.g2o", g.replace(information=info))
    code, out2, _ = run_cli(capsys, "solve", tmp_path / "doubled.g2o", "--method", "gtsam-lm",
                            "--json")
    assert code == 0
    assert strict_json(out2)["cost"] == pytest.approx(summary["cost"], rel=1e-6)


def test_duplicates_drop_error_keep_and_info(capsys, tmp_path):
    path, first, repeat = with_duplicate(tmp_path)
    m = loop_graph().n_edges
    code, out, err = run_cli(capsys, "solve", path, "--method", "linear-best", "--duplicates",
                             "drop", "--json")
    assert code == 0 and strict_json(out)["edges"] == m and err == ""
    code, out, err = run_cli(capsys, "solve", path, "--method", "linear-best", "--duplicates",
                             "keep", "--json")
    assert code == 0 and strict_json(out)["edges"] == m + 1 and err == ""
    code, out, err = run_cli(capsys, "solve", path, "--method", "linear-best", "--duplicates",
                             "error")
    assert code == 2 and out == ""
    one_error_line(err, str(path), f"line {repeat} repeats line {first}", "1 exact duplicate")
    assert "edge #" not in err
    code, out, _ = run_cli(capsys, "info", path, "--json")
    assert code == 0 and strict_json(out)["duplicate_edges"] == 1


def test_duplicates_of_the_toro_intel_file(capsys, shared_data):
    toro = shared_data / "intel_toro.graph"
    code, out, err = run_cli(capsys, "solve", toro, "--method", "linear-best", "--json")
    assert code == 0 and strict_json(out)["edges"] == 1505
    assert "22 exact duplicate edge(s) (first: line 2548 repeats line 2474)" in err
    assert len(err.splitlines()) == 1
    lines = toro.read_text().splitlines()
    assert lines[2547] == lines[2473]  # the lines named are the same record


# ----- item 4: exit codes that mean what they say ---------------------------------------------


@pytest.fixture()
def overflowing(tmp_path) -> Path:
    """A graph with a measurement of 1e308 m: finite, but every back-end overflows on it."""
    path = tmp_path / "huge.g2o"
    path.write_text("EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2 1 2 1e308 0 0 1 0 0 1 0 1\n"
                    "EDGE_SE2 0 2 2 0 0 1 0 0 1 0 1\n")
    return path


def test_failed_backend_exits_1_with_valid_json_and_no_files(capsys, tmp_path, overflowing):
    out = tmp_path / "out.g2o"
    code, text, err = run_cli(capsys, "solve", overflowing, "--method", "gtsam-lm", "-o", out,
                              "--json")
    assert code == 1
    summary = strict_json(text)  # the summary printed before the error is kept, and valid
    assert summary["status"] == "failed" and summary["cost"] is None
    one_error_line(err, "gtsam-lm failed")
    assert not out.exists() and not out.with_suffix(".json").exists()


@pytest.mark.parametrize(
    "method, exit_code, needle",
    [
        ("linear", 1, "linear failed"),  # the scale polynomial overflows (t^2)
        ("lago", 1, "lago (mst tree) failed"),
        ("ekf", 1, "ekf returned non-finite poses"),
        ("gtsam-gn", 1, "gtsam-gn failed: GTSAM raised"),
        ("fastsync", 1, "fastsync failed"),
        # the division-free equations' weighted squares overflow: refused naming the edge
        ("linear-best", 2, "edge 1-2 (line 2) gives non-finite equation coefficients"),
    ],
)
def test_numerical_failures_exit_1_in_one_line(capsys, overflowing, method, exit_code, needle):
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # a numpy warning would be a crash
        code, _, err = run_cli(capsys, "solve", overflowing, "--method", method)
    assert code == exit_code
    one_error_line(err, needle)


def test_failed_solve_as_a_process(tmp_path, overflowing):
    res = subprocess.run([str(EXE), "solve", str(overflowing), "--method", "ekf"],
                         capture_output=True, text=True)
    assert res.returncode == 1
    assert res.stdout.startswith("ekf: 3 poses, 3 edges, status ok, cost nan")
    one_error_line(res.stderr, "ekf returned non-finite poses")


def test_summary_json_is_strict(capsys, tmp_path):
    path = graph_file(tmp_path)
    out = tmp_path / "est.g2o"
    code, text, _ = run_cli(capsys, "solve", path, "--method", "linear-best", "-o", out,
                            "--json")
    assert code == 0
    assert strict_json(text)["method"] == "linear-best"
    assert strict_json(out.with_suffix(".json").read_text())["poses"] == 30


# ----- hardening: outputs ---------------------------------------------------------------------


def test_output_named_json_is_refused_before_solving(capsys, tmp_path):
    path = graph_file(tmp_path)
    target = tmp_path / "x.json"
    code, out, err = run_cli(capsys, "solve", path, "--method", "linear-best", "-o", target)
    assert code == 2 and out == ""
    one_error_line(err, str(target), "same file")
    assert not target.exists()


def test_output_parent_is_a_file(capsys, tmp_path):
    path = graph_file(tmp_path)
    (tmp_path / "afile").write_text("x")
    target = tmp_path / "afile" / "out.g2o"
    code, out, err = run_cli(capsys, "solve", path, "--method", "linear-best", "-o", target)
    assert code == 2 and out == ""
    one_error_line(err, str(target), "not a directory")


def test_full_disk_names_the_target_and_removes_the_temporary(tmp_path):
    path = graph_file(tmp_path, loop_graph(n=400))
    target = tmp_path / "o.g2o"
    target.write_text("previous result\n")
    limit = 20_000  # bytes: the estimate (about 75 kB) does not fit

    def small_files() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    res = subprocess.run([str(EXE), "solve", str(path), "--method", "linear-best", "-o",
                          str(target)], capture_output=True, text=True, preexec_fn=small_files)
    assert res.returncode == 2
    line = one_error_line(res.stderr, f"{target}: cannot write: File too large")
    assert ".tmp" not in line
    assert target.read_text() == "previous result\n"  # the old file is intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.g2o", "o.g2o"]  # no temporary


def test_outputs_keep_the_umask_mode_and_the_replaced_mode(capsys, tmp_path):
    path = graph_file(tmp_path)
    old = os.umask(0o027)
    try:
        code, _, _ = run_cli(capsys, "solve", path, "--method", "linear-best", "-o",
                             tmp_path / "a.g2o")
    finally:
        os.umask(old)
    assert code == 0
    assert stat.S_IMODE((tmp_path / "a.g2o").stat().st_mode) == 0o640
    assert stat.S_IMODE((tmp_path / "a.json").stat().st_mode) == 0o640
    (tmp_path / "a.g2o").chmod(0o604)
    code, _, _ = run_cli(capsys, "solve", path, "--method", "linear-best", "-o",
                         tmp_path / "a.g2o")
    assert code == 0 and stat.S_IMODE((tmp_path / "a.g2o").stat().st_mode) == 0o604


def test_output_that_is_a_symlink_is_replaced_not_followed(capsys, tmp_path):
    path = graph_file(tmp_path)
    (tmp_path / "real").mkdir()
    real = tmp_path / "real" / "est.g2o"
    real.write_text("old\n")
    link = tmp_path / "link.g2o"
    link.symlink_to(real)
    code, _, _ = run_cli(capsys, "solve", path, "--method", "linear-best", "-o", link)
    assert code == 0
    # issue 20: a link in the place of a file linslam writes is replaced, never followed
    assert not link.is_symlink() and read_g2o(link).initial.shape == (30, 3)
    assert real.read_text() == "old\n"
    assert sorted(p.name for p in (tmp_path / "real").iterdir()) == ["est.g2o"]


# ----- hardening: values that cannot mean anything --------------------------------------------


@pytest.mark.parametrize(
    "method, setting, needle",
    [
        ("linear", "axis_length=1e308", "axis_length must be at most 1e+12, got 1e+308"),
        ("linear", "axis_length=inf", "axis_length must be a finite number > 0, got inf"),
        ("linear", "axis_length=nan", "axis_length=nan: NaN is not allowed"),
        ("linear-best", "eps_thres=inf", "eps_thres must be a finite number >= 0, got inf"),
        ("gtsam-lm", "max_iterations=-1", "max_iterations must be an integer >= 0, got -1"),
        ("gtsam-dogleg", "max_iterations=-1", "max_iterations must be an integer >= 0"),
        ("gtsam-lm", "lambda_factor=1", "lambda_factor must be a finite number > 1"),
        ("gtsam-gnc", "inlier_probability=1", "inlier_probability must be a number in (0, 1)"),
        ("gtsam-gnc", "gnc_max_iterations=-1", "gnc_max_iterations must be an integer >= 0"),
        ("lago", "prior_sigma=inf", "prior_sigma must be a finite number > 0, got inf"),
        ("fastsync", "translation_scale=-1", "translation_scale must be a finite number > 0"),
        ("ekf", "prior_sigma=0", "prior_sigma must be a finite number > 0, got 0.0"),
    ],
)
def test_meaningless_settings_are_refused(capsys, tmp_path, method, setting, needle):
    path = graph_file(tmp_path)
    code, out, err = run_cli(capsys, "solve", path, "--method", method, "--set", setting)
    assert code == 2 and out == ""
    one_error_line(err, needle)


def test_non_finite_equations_name_the_edge(capsys, tmp_path):
    """eps_thres = 0 and an exactly coincident virtual point: the paper form divides 0 by 0."""
    path = tmp_path / "revisit.g2o"
    path.write_text("EDGE_SE2 10 11 1 0 0 1 0 0 1 0 1\nEDGE_SE2 11 12 0 0 0 1 0 0 1 0 1\n"
                    "EDGE_SE2 10 12 0.98 0.02 0 1 0 0 1 0 1\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        code, out, err = run_cli(capsys, "solve", path, "--method", "linear", "--set",
                                 "eps_thres=0")
    assert code == 2 and out == ""
    one_error_line(err, "edge 11-12 (line 2)", "non-finite", "eps_thres=0.0")
    code, _, _ = run_cli(capsys, "solve", path, "--method", "linear")  # the default eps: fine
    assert code == 0


def test_no_numpy_warning_reaches_the_terminal(tmp_path, overflowing):
    res = subprocess.run([str(EXE), "solve", str(overflowing), "--method", "linear"],
                         capture_output=True, text=True)
    assert res.returncode == 1
    one_error_line(res.stderr, "linear failed")


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--seed", "-1"], "--seed must be an integer >= 0, got -1"),
        (["--n", "100000000000"], "needs about 6e+05 GB of memory"),
        (["--outlier-policy", "nope"], "--outlier-policy 'nope': expected one of random"),
        (["--outliers", "0.1", "--outlier-policy", "nope"], "expected one of random"),
        (["--noise-r", "1e308"], "--noise-r must be at most pi"),
        (["--gps-every", "5", "--gps-sigma", "inf"], "--gps-sigma must be a finite number > 0"),
    ],
)
def test_generate_refuses_meaningless_values(capsys, tmp_path, args, needle):
    code, out, err = run_cli(capsys, "generate", "manhattan", *args, "-o", tmp_path / "g")
    assert code == 2 and out == ""
    one_error_line(err, needle)
    assert list(tmp_path.iterdir()) == []


def test_run_jobs_zero(capsys, tmp_path):
    code, out, err = run_cli(capsys, "run", tmp_path / "none.toml", "-o", tmp_path / "r",
                             "--jobs", "0")
    assert code == 2 and out == ""
    one_error_line(err, "--jobs", "expected an integer >= 1, got 0")


# ----- hardening: information matrices --------------------------------------------------------


def _one_edge_file(tmp_path: Path, info_upper: str) -> Path:
    path = tmp_path / "info.g2o"
    path.write_text("EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\nEDGE_SE2 1 2 1 0 0 1 0 0 1 0 1\n"
                    f"EDGE_SE2 0 2 2 0 0 {info_upper}\n")
    return path


def test_ill_conditioned_information_says_so(capsys, tmp_path):
    path = _one_edge_file(tmp_path, "1e12 0 0 1 0 1")
    code, _, err = run_cli(capsys, "solve", path, "--method", "gtsam-lm")
    assert code == 2
    one_error_line(err, f"{path}:3:", "ill-conditioned", "condition number 1e+12")
    assert "not positive definite" not in err
    path = _one_edge_file(tmp_path, "1 2 0 1 0 1")  # eigenvalues -1, 1, 3
    code, _, err = run_cli(capsys, "info", path)
    assert code == 2
    one_error_line(err, f"{path}:3:", "not positive definite", "smallest eigenvalue -1")


@pytest.mark.parametrize("method", ["gtsam-lm", "linear-best", "ekf"])
def test_information_below_the_condition_limit_is_solved(capsys, tmp_path, method):
    """Condition number 1e11 is accepted: a triangle with one stiff edge is solved exactly."""
    path = _one_edge_file(tmp_path, "1e11 0 0 1 0 1")
    code, out, err = run_cli(capsys, "solve", path, "--method", method, "--json")
    assert code == 0, err
    assert strict_json(out)["cost"] < 1e-12  # consistent measurements: zero cost


# ----- hardening: messages with a line --------------------------------------------------------


def test_gps_row_naming_no_pose_names_file_and_line(capsys, tmp_path):
    path = graph_file(tmp_path)
    gps = tmp_path / "gps.csv"
    write_gps_csv(gps, [0, 5, 99], [30.0, 30.0001, 30.0002], [120.0, 120.0, 120.0],
                  [1.0, 1.0, 1.0])
    code, out, err = run_cli(capsys, "solve", path, "--method", "linear-best", "--gps", gps)
    assert code == 2 and out == ""
    one_error_line(err, f"{gps}:4:", "node 99, which is not a pose")


def test_truth_row_naming_no_pose_names_file_and_line(capsys, tmp_path):
    g = loop_graph()
    est = graph_file(tmp_path, g, "est.g2o")
    truth = tmp_path / "truth.csv"
    ids = np.arange(30)
    ids[3] = 77  # the row of pose 3 (line 5, after the header) names no pose
    write_trajectory_csv(truth, ids, g.initial)
    code, _, err = run_cli(capsys, "eval", est, "--truth", truth)
    assert code == 2
    one_error_line(err, f"{truth}:5:", "names pose 77, which")


# ----- hardening: generate writes its whole set or nothing ------------------------------------


def test_generate_leaves_nothing_when_a_later_file_fails(capsys, tmp_path):
    (tmp_path / "g.labels.csv").mkdir()  # the third file of the set cannot be written
    code, out, err = run_cli(capsys, "generate", "manhattan", "--n", "50", "-o", tmp_path / "g")
    assert code == 2 and out == ""
    one_error_line(err, "g.labels.csv", "is a directory")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.labels.csv"]


def test_generate_leaves_nothing_when_the_disk_fills(capsys, tmp_path, monkeypatch):
    import linslam.io

    real = linslam.io.write_labels_csv

    def full_disk(path, kind):
        with linslam.io.atomic_write(path) as fh:
            fh.write("edge,kind\n")
            raise OSError(28, "No space left on device")

    monkeypatch.setattr(linslam.io, "write_labels_csv", full_disk)
    code, out, err = run_cli(capsys, "generate", "manhattan", "--n", "50", "--gps-every", "5",
                             "-o", tmp_path / "g")
    assert code == 2 and out == ""
    one_error_line(err, f"{tmp_path / 'g.labels.csv'}: cannot write: No space left on device")
    assert list(tmp_path.iterdir()) == []
    monkeypatch.setattr(linslam.io, "write_labels_csv", real)
    code, out, _ = run_cli(capsys, "generate", "manhattan", "--n", "50", "--gps-every", "5",
                           "-o", tmp_path / "g")
    assert code == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "g.g2o", "g.gps.csv", "g.labels.csv", "g.truth.csv"]


# ----- hardening: the help ------------------------------------------------------------------


def test_help_names_only_options_that_exist():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, p in sub.choices.items():
        options = {s for a in p._actions for s in a.option_strings}
        texts = [p.description or "", p.epilog or ""] + [a.help or "" for a in p._actions]
        for text in texts:
            for opt in re.findall(r"(?<![\w-])--[a-z][a-z-]*", text):
                assert opt in options, f"`linslam {name}` help mentions {opt}"
    assert "solve --method list" in sub.choices["solve"].format_help()


def test_method_list_needs_no_graph(capsys):
    code, out, err = run_cli(capsys, "solve", "--method", "list")
    assert code == 0 and err == ""
    assert re.search(r"^gtsam-lm\s", out, re.M) and re.search(r"^linear-best\s", out, re.M)
    code, out, err = run_cli(capsys, "solve", "--method", "gtsam-lm")
    assert code == 2
    one_error_line(err, "graph file is missing", "solve --method list")


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--axis-length", "inf"], "--axis-length must be a finite number > 0, got inf"),
        (["--axis-length", "0"], "--axis-length must be a finite number > 0, got 0.0"),
        (["--eps", "nan"], "--eps must be a finite number >= 0, got nan"),
    ],
)
def test_info_refuses_meaningless_values(capsys, tmp_path, args, needle):
    code, out, err = run_cli(capsys, "info", graph_file(tmp_path), *args)
    assert code == 2 and out == ""
    one_error_line(err, needle)


@pytest.mark.parametrize(
    "output, needle",
    [("", "-o: the output path is empty"), (".", "-o .: not a file name"),
     ("/", "-o /: not a file name"), ("..", "..: cannot write: is a directory")],
)
def test_output_paths_that_name_no_file_are_refused(capsys, tmp_path, output, needle):
    code, out, err = run_cli(capsys, "solve", graph_file(tmp_path), "--method", "linear", "-o",
                             output)
    assert code == 2 and out == ""
    one_error_line(err, needle)
