"""Every shipped config's quick variant, end to end through `linslam run` and `linslam report`.

One report over the nine results folders: each config gets its section, the reproduce section
judges C1-C5 (each verdict one of the four words), every table exists as Markdown, CSV and
LaTeX, every figure as PNG and PDF, and report.html renders every table of report.md.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from linslam.cli import main

CONFIGS = sorted((Path(__file__).resolve().parents[2] / "experiments" / "configs").glob("*.toml"))
NEEDS_DATA = {"real"}


def test_every_quick_config_runs_and_reports(tmp_path, capsys):
    from datasets.registry import data_dir

    have_data = (data_dir() / "intel.g2o").exists()
    ran = []
    for config in CONFIGS:
        if config.stem in NEEDS_DATA and not have_data:
            continue
        out = tmp_path / "results" / config.stem
        code = main(["run", str(config), "--quick", "-o", str(out), "--no-progress",
                     "--optimum-cache", str(tmp_path / "optima")])
        assert code == 0, config.name
        ran.append(config.stem)
    assert {"reproduce", "knobs", "noise", "outliers", "scaling", "initialization"} <= set(ran)
    capsys.readouterr()
    assert main(["report", str(tmp_path / "results"), "-o", str(tmp_path / "report")]) == 0
    printed = capsys.readouterr().out.strip().splitlines()
    report = tmp_path / "report" / "report.md"
    assert printed[-1] == str(report)
    text = report.read_text(encoding="utf-8")
    for title in ("## Claims", "## Reproducing the paper's claims", "## Knobs of the linear",
                  "## Accuracy against noise", "## Outliers", "## Scaling", "## Initialization"):
        assert title in text, title
    # the quick variants are untimed: their time captions say so
    assert "untimed run: times are single in-process calls, not evidence" in text
    verdicts = re.findall(r"^\| (C[1-5]) \| .*? \| \*\*(.+?)\*\* \|", text, flags=re.M)
    assert [k for k, _ in verdicts] == ["C1", "C2", "C3", "C4", "C5"]
    assert {v for _, v in verdicts} <= {"supported", "not supported", "inconclusive", "no data"}
    # the table is rendered from claims.json; the quick variant's is labelled a smoke test
    assert "a smoke test, not evidence" in text
    data = json.loads((tmp_path / "report" / "claims.json").read_text(encoding="utf-8"))
    assert list(data) == ["C1", "C2", "C3", "C4", "C5"]
    assert [v for _, v in verdicts] == [data[k]["paper"]["verdict"] for k in data]
    assert "policies" in data["C4"]["improved"]
    tables = sorted((tmp_path / "report" / "tables").glob("*.md"))
    assert len(tables) >= 9
    for md in tables:
        assert md.with_suffix(".csv").exists() and md.with_suffix(".tex").exists()
    pngs = re.findall(r"!\[[^\]]*\]\((figures/[^)]+\.png)\)", text)
    assert len(pngs) >= 20
    for png in pngs:
        path = tmp_path / "report" / png
        assert path.stat().st_size > 5000 and path.with_suffix(".pdf").exists()
    html = (tmp_path / "report" / "report.html").read_text(encoding="utf-8")
    assert html.count("<table>") == len(re.findall(r"^\|---", text, flags=re.M))
    assert html.count("<img ") == len(pngs)
