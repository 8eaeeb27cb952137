"""The time-to-accuracy figure and table, from a summary built of constructed records."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from experiments import time_to_accuracy as tta
from linslam.errors import InputError
from reports import time_to_accuracy as report


def _record(pipeline: str, poses: int, seed: int, seconds: list[float], f: list[float],
            stop: str = "converged", status: str = "ok") -> dict[str, Any]:
    record = tta._settings(tta.TraceRequest(poses, seed, pipeline))
    record.update(status=status, edges=2 * poses, load_before=1.5)
    if status == "ok":
        record.update(stop=stop, seconds=seconds, f=f, iterations=len(f) - 1,
                      start_s=seconds[0], build_s=0.1)
    else:
        record["error"] = "shonan: above max_poses"
    return record


@pytest.fixture
def summary() -> dict[str, Any]:
    records = [
        _record("linear+lm", 100, 0, [1.0, 2.0], [1.0002, 1.0]),
        _record("linear+lm", 100, 1, [3.0, 4.0], [1.1, 1.0]),
        _record("linear+lm", 100, 2, [1.0, 2.0], [1.1, 1.05], stop="max_iterations"),
        _record(tta.REFERENCE, 100, 2, [0.1, 1.0], [1.2, 1.0]),  # f* of seed 2 is 1
        _record("lago+lm", 100, 0, [1.0, 5.0], [3.0, 1.0]),
        _record("shonan+lm", 1000, 0, [], [], status="refused"),
        _record("linear+lm", 1000, 0, [1.0, 9.0], [2.0, 1.0]),
        _record("lago+lm", 1000, 0, [1.0, 2.0], [2.0, 1.5], stop="budget"),
    ]
    plan = tta.PlanConfig(sizes=(100, 1000), seeds=(0, 1, 2),
                          pipelines=("linear+lm", "lago+lm", "shonan+lm"))
    return tta.summarize(plan, records)


def test_median_over_the_seeds_that_reached_it(summary: dict[str, Any]) -> None:
    # seed 0 reaches at 1 s, seed 1 at 4 s, seed 2 never: the median of (1, 4)
    assert report.medians(summary, "linear+lm") == [(100, 2.5), (1000, 9.0)]
    assert report.medians(summary, "lago+lm") == [(100, 5.0)]
    (missed,) = report.not_reached(summary, "lago+lm")
    assert (missed["poses"], missed["not_reached"]) == (1000, "budget")
    assert [r["pipeline"] for r in report.refused(summary)] == ["shonan+lm"]


def test_figures_and_table(summary: dict[str, Any], tmp_path: Path) -> None:
    paths = report.figures(summary, tmp_path)
    assert sorted(p.name for p in paths) == sorted(
        f"{name}.{ext}" for name in ("time_to_accuracy", "time_to_accuracy_traces")
        for ext in ("png", "pdf"))
    assert all(p.stat().st_size > 0 for p in paths)
    rows = report.table_csv(summary).strip().splitlines()
    assert len(rows) == 1 + len(summary["rows"])
    text = report.markdown(summary)
    assert "not reached (budget)" in text and "not reached (refused)" in text
    assert "not reached (iteration cap)" in text
    # 5 runs of 100 poses and 3 graphs of 100 poses
    assert text.count("\n| 100 | ") == 5 + 3


def test_each_run_shows_its_own_commit(summary: dict[str, Any]) -> None:
    summary["rows"][0]["commit"] = "0123456789abcdef0123456789abcdef01234567+dirty"
    summary["rows"][1]["commit"] = "fedcba9876543210fedcba9876543210fedcba98"
    cells = report.table_rows(summary)
    at = report.TABLE_COLUMNS.index("commit")
    assert [c[at] for c in cells[:3]] == ["0123456+dirty", "fedcba9", ""]  # "": not recorded


def test_cli(summary: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "summary.json"
    path.write_text(json.dumps(summary))
    md = tmp_path / "evidence.md"
    assert report.main([str(path), "--out", str(tmp_path / "fig"), "--md", str(md)]) == 0
    assert md.read_text() == (tmp_path / "fig" / "time_to_accuracy.md").read_text()
    capsys.readouterr()
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2]")
    assert report.main([str(bad), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0]


def test_load_summary_names_the_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="missing.json"):
        report.load_summary(tmp_path / "missing.json")
