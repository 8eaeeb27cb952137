"""The benchmark's contract: keys, units, directions, and `--compare` on synthetic results."""

from __future__ import annotations

import json

import pytest

from experiments import bench
from experiments.bench_contract import Metric, compare, load_metrics, metric_key


def write(path, metrics: dict[str, tuple[float, str, str]]):
    data = {"meta": {}, "metrics": {k: {"value": v, "unit": u, "better": b}
                                    for k, (v, u, b) in metrics.items()}}
    path.write_text(json.dumps(data))
    return path


BASE = {
    "city10000.ratio.gtsam_lm_over_linear_best": (5.0, "ratio", "higher"),
    "city10000.linear_best.f_ratio": (1.002, "ratio", "lower"),
    "city10000.linear_best.total_s": (0.2, "s", "lower"),
    "city10000.poses": (10000, "count", "none"),
}


def test_metric_keys_are_identifier_like():
    assert metric_key("city10000", "linear-best", "total_s") == "city10000.linear_best.total_s"
    assert metric_key("intel", "linear+lm") == "intel.linear_lm"
    assert metric_key("intel", "linear-best@metis") == "intel.linear_best_metis"


def test_compare_flags_ratios_worse_by_more_than_the_tolerance():
    base = {k: Metric(*v) for k, v in BASE.items()}  # type: ignore[arg-type]
    same = dict(base)
    assert compare(same, base) == []
    # a speed ratio 25 % lower (higher is better), an f/f* 0.1 % higher: only the first
    worse = dict(base)
    worse["city10000.ratio.gtsam_lm_over_linear_best"] = Metric(3.75, "ratio", "higher")
    worse["city10000.linear_best.f_ratio"] = Metric(1.003, "ratio", "lower")
    (r,) = compare(worse, base)
    assert r.key == "city10000.ratio.gtsam_lm_over_linear_best"
    assert r.change == pytest.approx(0.25)
    # 15 % is within the 20 % tolerance; improvements never count
    ok = dict(base)
    ok["city10000.ratio.gtsam_lm_over_linear_best"] = Metric(4.25, "ratio", "higher")
    ok["city10000.linear_best.f_ratio"] = Metric(0.5, "ratio", "lower")
    assert compare(ok, base) == []
    # an f/f* 30 % worse counts (lower is better)
    bad_f = dict(base)
    bad_f["city10000.linear_best.f_ratio"] = Metric(1.31, "ratio", "lower")
    assert [r.key for r in compare(bad_f, base)] == ["city10000.linear_best.f_ratio"]
    # seconds are not compared by default, but can be
    slow = dict(base)
    slow["city10000.linear_best.total_s"] = Metric(1.0, "s", "lower")
    assert compare(slow, base) == []
    assert [r.key for r in compare(slow, base, units=("s",))] == ["city10000.linear_best.total_s"]


def test_compare_cli_exit_codes(tmp_path, capsys):
    baseline = write(tmp_path / "base.json", BASE)
    same = write(tmp_path / "same.json", BASE)
    assert bench.main(["--compare", str(baseline), "--current", str(same)]) == 0
    regressed = dict(BASE)
    regressed["city10000.ratio.gtsam_lm_over_linear_best"] = (3.0, "ratio", "higher")
    cur = write(tmp_path / "cur.json", regressed)
    assert bench.main(["--compare", str(baseline), "--current", str(cur)]) == 1
    assert "REGRESSION city10000.ratio.gtsam_lm_over_linear_best" in capsys.readouterr().err
    # a key only in one of the files is not a regression
    extra = dict(BASE)
    extra["intel.ratio.new"] = (1.0, "ratio", "higher")
    cur2 = write(tmp_path / "cur2.json", extra)
    assert bench.main(["--compare", str(baseline), "--current", str(cur2)]) == 0


def test_load_metrics_rejects_other_files(tmp_path):
    p = tmp_path / "old.json"
    p.write_text(json.dumps({"intel.gtsam_lm.solve_s": 0.1}))
    with pytest.raises(ValueError, match="no 'metrics'"):
        load_metrics(p)
    q = tmp_path / "bad.json"
    q.write_text(json.dumps({"metrics": {"a": {"value": 1}}}))
    with pytest.raises(ValueError, match="'a' is malformed"):
        load_metrics(q)


def test_the_reference_is_timed_in_the_contenders_rounds(monkeypatch):
    import numpy as np

    from tests.linslam.linear.builders import tree_with_chords

    rng = np.random.default_rng(0)
    graph = tree_with_chords(12, 4, rng, noise_rng=rng)
    order: list[str] = []
    clock = iter([1.0, 2.0, 10.0, 3.0, 5.0, 20.0, 2.0, 9.0, 30.0])  # build, factor, contender

    def fake_timed(fn):
        result = fn()
        order.append(getattr(fn, "__name__", "?"))
        return next(clock), result

    monkeypatch.setattr(bench, "timed", fake_timed)
    parts = {"build": lambda: "b", "factor": lambda: "f"}
    contenders = [bench.Contender("linear-paper", "linear-paper", {})]
    runs, ref, rounds = bench.time_contenders(graph, contenders, 3, parts)
    assert len(order) == 9  # three rounds of (build, factor, contender), interleaved
    assert ref["build_s"] == 2.0 and ref["factor_s"] == 5.0
    assert ref["total_s"] == 8.0  # the median of the per-round sums 3, 8, 11, not 2 + 5
    assert rounds == [3.0, 8.0, 11.0]
    assert runs["linear-paper"]["total"] == [10.0, 20.0, 30.0]
    # ratios pair the rounds: 10/3, 20/8, 30/11 have the median 2.727..., not 20/8 = 2.5
    assert bench.paired_ratio(runs["linear-paper"]["total"], rounds) == pytest.approx(30 / 11)


def fresh_figures(total_s: float, before: float = 100.0, peak: float = 100.0) -> dict[str, float]:
    return {"total_s": total_s, "setup_s": total_s / 4, "solve_s": 3 * total_s / 4,
            "before_mb": before, "peak_mb": peak}


def test_first_call_keys_are_medians_of_the_fresh_processes():
    from experiments.measure import MEMORY_RESOLUTION_MB

    fresh = [fresh_figures(0.3, peak=110.0), fresh_figures(0.1, peak=104.0),
             fresh_figures(0.2, peak=100.0)]
    out = bench.first_call_metrics("g.linear_best", fresh, rss=True)
    assert out["g.linear_best.first_s"].value == 0.2
    assert out["g.linear_best.first_setup_s"].value == pytest.approx(0.05)
    assert out["g.linear_best.solve_rss_mb"].value == 4.0  # rises 10, 4, 0 -> resolution
    flat = bench.first_call_metrics("g.x", [fresh_figures(0.1)], rss=True)
    assert flat["g.x.solve_rss_mb"].value == MEMORY_RESOLUTION_MB > 0
    assert "g.x.solve_rss_mb" not in bench.first_call_metrics("g.x", fresh, rss=False)


def test_headline_ratios_are_on_first_calls_and_repeat_ratios_apart():
    first = {"gtsam-lm": [1.0, 3.0], "linear-best": [0.5, 1.0]}
    out = bench.ratio_metrics("intel", "ratio", first)
    assert set(out) == {"intel.ratio.gtsam_lm_over_linear_best"}
    assert out["intel.ratio.gtsam_lm_over_linear_best"].value == 2.5  # median of 2 and 3
    repeat = bench.ratio_metrics("intel", "ratio_repeat", first)
    assert set(repeat) == {"intel.ratio_repeat.gtsam_lm_over_linear_best"}


def test_compare_gates_on_first_call_ratios_not_on_repeat_ratios():
    base = {"g.ratio.a_over_b": Metric(5.0, "ratio", "higher"),
            "g.ratio_repeat.a_over_b": Metric(5.0, "ratio", "higher")}
    worse = {k: Metric(1.0, "ratio", "higher") for k in base}
    assert [r.key for r in compare(worse, base)] == ["g.ratio.a_over_b"]


@pytest.mark.slow
def test_bench_graph_key_contract_on_a_tiny_generated_graph(tmp_path):
    contenders = [bench.Contender(n, n, {}) for n in ("linear-best", "gtsam-lm")]
    out, _ = bench.bench_graph("manhattan-60", tmp_path, contenders, repeats=1, rss=True)
    for c in ("linear_best", "gtsam_lm"):
        for figure in ("first_s", "first_setup_s", "first_solve_s", "total_s", "cold_s",
                       "solve_rss_mb", "f_ratio"):
            assert f"manhattan_60.{c}.{figure}" in out, (c, figure)
        assert out[f"manhattan_60.{c}.solve_rss_mb"].value > 0
    assert "manhattan_60.ratio.gtsam_lm_over_linear_best" in out
    assert "manhattan_60.ratio_repeat.gtsam_lm_over_linear_best" in out
