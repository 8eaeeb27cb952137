"""`linslam report --compare A B -o OUT`: the command line and its refusals (exit 2, one line)."""

from __future__ import annotations

from pathlib import Path

from linslam.cli import main

CONFIG = """name = "{name}"
section = "noise"
seeds = [0]
[[graphs]]
label = "m"
kind = "manhattan"
n = 30
[[methods]]
name = "linear-best"
"""


def run(tmp_path: Path, folder: str, name: str) -> Path:
    config = tmp_path / f"{folder}.toml"
    config.write_text(CONFIG.format(name=name), encoding="utf-8")
    assert main(["run", str(config), "-o", str(tmp_path / folder), "--no-progress"]) == 0
    return tmp_path / folder


def test_compare_writes_the_table_and_refuses_other_configs(tmp_path, capsys):
    a, b = run(tmp_path, "A", "tiny"), run(tmp_path, "B", "tiny")
    other = run(tmp_path, "C", "other")
    capsys.readouterr()
    out = tmp_path / "cmp"
    assert main(["report", "--compare", str(a), str(b), "-o", str(out)]) == 0
    printed = capsys.readouterr()
    assert printed.out.strip() == str(out / "compare.md") and printed.err == ""
    assert "| main | m | linear-best | 1 | 1 |" in (out / "compare.md").read_text(
        encoding="utf-8")
    assert main(["report", "--compare", str(a), str(other), "-o", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("linslam: error: ")
    assert "different configs" in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()


def test_report_needs_results_or_compare_but_not_both(tmp_path, capsys):
    for argv in (["report", "-o", str(tmp_path / "r")],
                 ["report", str(tmp_path), "--compare", "a", "b", "-o", str(tmp_path / "r")]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "either RESULTS or --compare" in err


def test_compare_of_a_folder_without_trials_is_one_line(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["report", "--compare", str(tmp_path / "empty"), str(tmp_path / "empty"),
                 "-o", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not a results folder" in err
