"""An empty or blank `-o` is refused before anything is written (issue 20, item 4): it would
otherwise write into the current folder and replace same-named files there."""

from __future__ import annotations

from pathlib import Path

import pytest

from linslam.cli import main

CONFIG = Path(__file__).parents[3] / "experiments" / "configs" / "noise.toml"


@pytest.mark.parametrize("blank", ["", " ", "\t"])
@pytest.mark.parametrize(
    "argv",
    [
        ["run", str(CONFIG)],
        ["report", "RESULTS"],
        ["generate", "manhattan", "--n", "10", "--seed", "0"],
        ["demo"],
    ],
    ids=["run", "report", "generate", "demo"],
)
def test_blank_output_is_refused(tmp_path, monkeypatch, capsys, argv, blank):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "RESULTS").mkdir()
    code = main([*argv, "-o", blank])
    out, err = capsys.readouterr()
    assert code == 2
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("linslam: error: "), err
    assert "output path is empty" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["RESULTS"]
    assert not any((tmp_path / "RESULTS").iterdir())
