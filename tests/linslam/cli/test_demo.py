"""`linslam demo` (the main job): the quick reproduce experiment and its report."""

from __future__ import annotations

import re

import pytest

from linslam.cli import main


@pytest.mark.slow
def test_demo_writes_the_report_with_verdicts_tables_and_figures(tmp_path, capsys):
    assert main(["demo", "-o", str(tmp_path / "d")]) == 0
    report = tmp_path / "d" / "report" / "report.md"
    assert capsys.readouterr().out.strip().splitlines()[-1] == str(report)
    text = report.read_text(encoding="utf-8")
    verdicts = re.findall(r"^\| (C[1-5]) \| .*? \| \*\*(.+?)\*\* \|", text, flags=re.M)
    assert [k for k, _ in verdicts] == ["C1", "C2", "C3", "C4", "C5"]
    assert len(re.findall(r"^\|---", text, flags=re.M)) >= 2
    figures = re.findall(r"!\[[^\]]*\]\((figures/[^)]+\.png)\)", text)
    assert len(figures) >= 3
    assert all((tmp_path / "d" / "report" / f).exists() for f in figures)
    # a second run resumes: nothing to run again, the same report
    assert main(["demo", "-o", str(tmp_path / "d")]) == 0
    assert re.search(r"0 of \d+ trials to run", capsys.readouterr().err)


def test_demo_refuses_bad_jobs(capsys):
    assert main(["demo", "--jobs", "0"]) == 2
    assert "--jobs 0" in capsys.readouterr().err
