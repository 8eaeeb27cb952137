"""`linslam report` on a `real` section: the benchmark table and evo's statistics agree with
the trial rows they come from (one generated graph scored against its best-known optimum)."""

from __future__ import annotations

import pandas as pd
import pytest

from linslam.cli import main

CONFIG = """name = "tiny-real"
section = "real"
seeds = [0]
[[graphs]]
label = "m"
kind = "manhattan"
n = 40
optimum = true
[[methods]]
name = "linear-best"
[[methods]]
name = "gtsam-lm"
"""


def test_benchmark_and_statistics_come_from_the_rows(tmp_path, capsys):
    config = tmp_path / "c.toml"
    config.write_text(CONFIG, encoding="utf-8")
    results, out = tmp_path / "results", tmp_path / "report"
    assert main(["run", str(config), "-o", str(results), "--no-progress",
                 "--optimum-cache", str(tmp_path / "optima")]) == 0
    assert main(["report", str(results), "-o", str(out)]) == 0
    capsys.readouterr()
    rows = pd.read_csv(results / "results.csv").set_index("method")
    bench = pd.read_csv(out / "tables" / "tiny-real-main-benchmark.csv").set_index("method")
    stats = pd.read_csv(out / "tables" / "tiny-real-main-evo-statistics.csv")
    for method in ("linear-best", "gtsam-lm"):
        row, b = rows.loc[method], bench.loc[method]
        # the graph has a truth, so the figures against the optimum are the opt_* columns
        assert b["ate_vs_optimum_m"] == pytest.approx(row["opt_ate_rmse"], rel=1e-12)
        assert b["rpe_10_m"] == pytest.approx(row["opt_rpe_10"], rel=1e-12)
        assert b["f_ratio"] == pytest.approx(row["f_ratio"], rel=1e-12)
        assert b["time_first_ms"] == pytest.approx(1000 * row["total_s"], rel=1e-12)
        # a chain of odometry edges j = i + 1 and the rest loop closures
        assert b["loop_closures"] == row["edges"] - (row["poses"] - 1)
        of = stats[stats["method"] == method].set_index("metric")
        assert of.loc["ape", "rmse"] == pytest.approx(row["opt_ate_rmse"], rel=1e-9)
        assert of.loc["rpe_1", "rmse"] == pytest.approx(row["opt_rpe_1"], rel=1e-9)
        assert of.loc["ape", "count"] == row["poses"]
        assert of.loc["ape", "min"] <= of.loc["ape", "median"] <= of.loc["ape", "max"]
    text = (out / "report.md").read_text(encoding="utf-8")
    assert "| data set | poses | edges | loop closures | f* | method |" in text
    assert "figures/tiny-real-main-ate-pose-m.png" in text
    assert (out / "tables" / "tiny-real-main-benchmark.tex").read_text(
        encoding="utf-8").count(r"\toprule") == 1
