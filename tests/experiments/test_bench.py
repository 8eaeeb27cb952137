"""The benchmark's contract: keys, units, directions, and `--compare` on synthetic results."""

from __future__ import annotations

import json

import pytest

from experiments import bench, bench_contract
from experiments.bench_contract import Metric, compare, load_metrics, metric_key
from linslam.errors import SolverError
from linslam.linear.sparse_solve import cholmod_available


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
    contenders = [bench.Contender(n, n, {}) for n in ("linear-best", "gtsam-lm", "linear-paper")]
    out, _ = bench.bench_graph("manhattan-60", tmp_path, contenders, repeats=1, rss=True)
    for c in ("linear_best", "gtsam_lm"):
        for figure in ("first_s", "first_setup_s", "first_solve_s", "total_s", "cold_s",
                       "solve_rss_mb", "f_ratio"):
            assert f"manhattan_60.{c}.{figure}" in out, (c, figure)
        assert out[f"manhattan_60.{c}.solve_rss_mb"].value > 0
    assert "manhattan_60.ratio.gtsam_lm_over_linear_best" in out
    assert "manhattan_60.ratio_repeat.gtsam_lm_over_linear_best" in out
    # the reference's first call, from its own fresh process (one round: the ratio is the
    # round's own)
    ref = "manhattan_60.reference"
    assert out[f"{ref}.first_build_s"].value > 0
    if cholmod_available():
        assert out[f"{ref}.first_factor_s"].value > 0
        assert out[f"{ref}.first_s"].value == pytest.approx(
            out[f"{ref}.first_build_s"].value + out[f"{ref}.first_factor_s"].value)
        ratio = out["manhattan_60.ratio.linear_paper_over_reference"]
        assert (ratio.unit, ratio.better) == ("ratio", "lower")
        assert ratio.value == pytest.approx(out["manhattan_60.linear_paper.first_s"].value
                                            / out[f"{ref}.first_s"].value)
        assert "manhattan_60.ratio_repeat.linear_paper_over_reference" in out


def reference_figures(build_s: float, factor_s: float | None) -> dict[str, object]:
    """A fresh reference process's answer (no "factor" part when `factor_s` is None)."""
    out: dict[str, object] = {"status": "ok", "build_s": build_s, "warmup": "intel-200"}
    if factor_s is not None:
        out.update(factor_s=factor_s, total_s=build_s + factor_s)
    return out


def fake_fresh_processes(monkeypatch, reference: list[dict[str, object]],
                         totals: dict[str, list[float]]) -> list[str]:
    """`fresh_reference` and `fresh_solve` answering the given figures in turn; the order in
    which they were called (the reference as "reference", a contender as its method)."""
    order: list[str] = []
    answers = iter(reference)
    by_method = {m: iter(ts) for m, ts in totals.items()}

    def fake_reference(graph_name, data, timeout=None):
        order.append("reference")
        return next(answers)

    def fake_solve(request, timeout=None):
        assert request.warmup
        order.append(request.method)
        return {"status": "ok", **fresh_figures(next(by_method[request.method]))}

    monkeypatch.setattr(bench, "fresh_reference", fake_reference)
    monkeypatch.setattr(bench, "fresh_solve", fake_solve)
    return order


# per round: reference build + factor 0.25 + 0.75, 1.5 + 0.5, 1 + 3 (totals 1, 2, 4), and
# linear-paper 3, 2, 10: the per-round ratios 3, 1, 2.5 have the median 2.5, where the ratio of
# the medians would be 3 / 2 = 1.5 and the medians' sum 1 + 0.75 = 1.75, not the total's 2
REFERENCE_ROUNDS = [reference_figures(0.25, 0.75), reference_figures(1.5, 0.5),
                    reference_figures(1.0, 3.0)]
PAPER_ROUNDS = [3.0, 2.0, 10.0]


def test_the_reference_first_call_ratio_is_the_paired_median_of_the_rounds(monkeypatch,
                                                                            tmp_path):
    order = fake_fresh_processes(monkeypatch, REFERENCE_ROUNDS,
                                 {"linear-paper": PAPER_ROUNDS, "gtsam-lm": [9.0, 9.0, 9.0]})
    contenders = [bench.Contender(n, n, {}) for n in ("linear-paper", "gtsam-lm")]
    fresh = bench.first_calls("manhattan-30", tmp_path, contenders, 3, reference=True)
    # interleaved round-robin: a slow spell weighs on the reference and the contenders alike
    assert order == ["reference", "linear-paper", "gtsam-lm"] * 3
    assert fresh[bench.REFERENCE] == REFERENCE_ROUNDS
    out = bench.reference_first_call_metrics("manhattan-30", fresh[bench.REFERENCE],
                                             fresh["linear-paper"])
    assert out == {
        "manhattan_30.reference.first_build_s": Metric(1.0, "s", "lower"),
        "manhattan_30.reference.first_factor_s": Metric(0.75, "s", "lower"),
        "manhattan_30.reference.first_s": Metric(2.0, "s", "lower"),
        "manhattan_30.ratio.linear_paper_over_reference": Metric(2.5, "ratio", "lower"),
    }
    # without the contenders' first calls asked for, no reference process runs
    order.clear()
    fake_fresh_processes(monkeypatch, [], {"linear-paper": [1.0]})
    assert bench.REFERENCE not in bench.first_calls("manhattan-30", tmp_path, contenders[:1], 1)


def test_without_a_factor_part_the_reference_first_call_has_no_total_and_no_ratio():
    rounds = [reference_figures(0.5, None), reference_figures(0.25, None),
              reference_figures(1.0, None)]
    out = bench.reference_first_call_metrics("intel", rounds,
                                             [fresh_figures(t) for t in PAPER_ROUNDS])
    assert out == {"intel.reference.first_build_s": Metric(0.5, "s", "lower")}


def test_a_failed_reference_process_names_the_reference(monkeypatch, tmp_path):
    fake_fresh_processes(monkeypatch, [{"status": "failed", "error": "MemoryError: no"}],
                         {"linear-paper": [1.0]})
    contenders = [bench.Contender("linear-paper", "linear-paper", {})]
    with pytest.raises(SolverError, match="physical reference on intel.*MemoryError: no"):
        bench.first_calls("intel", tmp_path, contenders, 1, reference=True)


def test_bench_graph_emits_the_reference_first_call_keys(monkeypatch, tmp_path):
    """The new keys, units and directions from `bench_graph` on a tiny generated graph, its
    fresh processes replaced by known figures (the in-process repeats run for real)."""
    fake_fresh_processes(monkeypatch, REFERENCE_ROUNDS, {"linear-paper": PAPER_ROUNDS})
    contenders = [bench.Contender("linear-paper", "linear-paper", {})]
    out, _ = bench.bench_graph("manhattan-30", tmp_path, contenders, repeats=1, rss=False,
                               fresh_rounds=3)
    ref = "manhattan_30.reference"
    assert out[f"{ref}.first_build_s"] == Metric(1.0, "s", "lower")
    assert out["manhattan_30.linear_paper.first_s"] == Metric(3.0, "s", "lower")
    # the repeat figures stay as they were, beside the first calls
    assert out[f"{ref}.build_s"].unit == "s" and out[f"{ref}.build_s"].value > 0
    if cholmod_available():
        assert out[f"{ref}.first_factor_s"] == Metric(0.75, "s", "lower")
        assert out[f"{ref}.first_s"] == Metric(2.0, "s", "lower")
        assert out["manhattan_30.ratio.linear_paper_over_reference"] == Metric(2.5, "ratio",
                                                                               "lower")
        repeat = out["manhattan_30.ratio_repeat.linear_paper_over_reference"]
        assert (repeat.unit, repeat.better) == ("ratio", "lower") and repeat.value > 0
        assert out[f"{ref}.total_s"].value > 0
    else:
        assert "manhattan_30.ratio.linear_paper_over_reference" not in out


def test_the_reference_task_times_build_and_factor_after_a_warm_up(tmp_path):
    out = bench.reference_once("manhattan-40", str(tmp_path))
    assert out["status"] == "ok" and out["poses"] == 40
    assert out["warmup"] == "intel-200"  # the other structure's warm-up, as the contenders'
    assert out["build_s"] > 0
    if cholmod_available():
        assert out["factor_s"] > 0
        assert out["total_s"] == out["build_s"] + out["factor_s"]
    else:
        assert "factor_s" not in out and "total_s" not in out


def test_the_reference_task_without_cholmod_times_the_build_alone(monkeypatch, tmp_path):
    monkeypatch.setattr(bench, "cholmod_available", lambda: False)
    out = bench.reference_once("intel-40", str(tmp_path))
    assert out["status"] == "ok" and out["warmup"] == "manhattan-200"
    assert out["build_s"] > 0 and "factor_s" not in out and "total_s" not in out


def test_compare_gates_the_first_call_reference_ratio_and_skips_it_when_the_baseline_lacks_it(
        tmp_path, capsys):
    key = "intel.ratio.linear_paper_over_reference"
    assert bench_contract.gated(key)
    assert not bench_contract.gated("intel.ratio_repeat.linear_paper_over_reference")
    with_key = dict(BASE, **{key: (1.2, "ratio", "lower")})
    baseline = write(tmp_path / "base.json", with_key)
    worse = write(tmp_path / "worse.json", dict(BASE, **{key: (1.5, "ratio", "lower")}))
    assert bench.main(["--compare", str(baseline), "--current", str(worse)]) == 1
    assert f"REGRESSION {key}: 1.2 -> 1.5 (+25.0 % worse)" in capsys.readouterr().err
    within = write(tmp_path / "within.json", dict(BASE, **{key: (1.4, "ratio", "lower")}))
    assert bench.main(["--compare", str(baseline), "--current", str(within)]) == 0
    # a baseline taken before the key existed: the current figure is not compared
    old = write(tmp_path / "old.json", BASE)
    assert bench.main(["--compare", str(old), "--current", str(worse)]) == 0
    assert compare(load_metrics(worse), load_metrics(old)) == []


# -- linear-best from the command line ----------------------------------------------------

def fake_cli(monkeypatch, totals: list[float], order: list[str] | None = None) -> list[object]:
    """`cli_solve` answering `linslam solve --json` summaries with the given `total_s` in turn
    (appending "cli" to `order`); the paths it was called with."""
    answers = iter(totals)
    paths: list[object] = []

    def fake(graph_name, path, timeout=bench.CLI_TIMEOUT_S):
        paths.append(path)
        if order is not None:
            order.append("cli")
        return {"method": "linear-best", "total_s": next(answers)}

    monkeypatch.setattr(bench, "cli_solve", fake)
    return paths


# per round linear-best's `linslam solve` total 0.375, 0.25, 0.3125: the median 0.3125, over a
# repeat median of 0.25 in this process, is 1.25 (the ratio of the medians, no pairing)
CLI_ROUNDS = [0.375, 0.25, 0.3125]


def test_the_cli_runs_once_per_round_in_the_contenders_round_robin(monkeypatch, tmp_path):
    order = fake_fresh_processes(monkeypatch, REFERENCE_ROUNDS,
                                 {"linear-best": [1.0, 2.0, 3.0], "gtsam-lm": [9.0, 9.0, 9.0]})
    paths = fake_cli(monkeypatch, CLI_ROUNDS, order)
    contenders = [bench.Contender(n, n, {}) for n in ("linear-best", "gtsam-lm")]
    file = tmp_path / "intel.g2o"
    fresh = bench.first_calls("intel", tmp_path, contenders, 3, reference=True, cli=file)
    assert order == ["reference", "linear-best", "gtsam-lm", "cli"] * 3
    assert paths == [file] * 3
    assert [s["total_s"] for s in fresh[bench.CLI_LABEL]] == CLI_ROUNDS
    # without linear-best among the contenders (a variant of it is not it), or without a file,
    # no command line runs
    order.clear()
    fake_fresh_processes(monkeypatch, [], {"linear-best": [1.0, 1.0], "gtsam-lm": [9.0]})
    fake_cli(monkeypatch, [], order)
    variant = [bench.Contender("linear-best@metis", "linear-best", {"ordering": "metis"})]
    assert bench.CLI_LABEL not in bench.first_calls("intel", tmp_path, variant, 1, cli=file)
    assert bench.CLI_LABEL not in bench.first_calls("intel", tmp_path, contenders, 1)
    assert "cli" not in order


def test_the_cli_keys_are_its_median_and_the_ratio_of_the_medians():
    out = bench.cli_metrics("city10000", [{"total_s": t} for t in CLI_ROUNDS], repeat_s=0.25)
    assert out == {
        "city10000.linear_best.cli_total_s": Metric(0.3125, "s", "lower"),
        "city10000.ratio.linear_best_cli_over_repeat": Metric(1.25, "ratio", "lower"),
    }


def test_only_graphs_that_are_files_have_a_file_for_the_cli(tmp_path):
    from pathlib import Path

    from linslam.errors import InputError

    (tmp_path / "city10000.g2o").write_text("")
    assert bench.graph_path("city10000", tmp_path) == tmp_path / "city10000.g2o"
    assert bench.graph_path("mine.g2o", tmp_path) == tmp_path / "mine.g2o"
    assert bench.graph_path("maps/mine.g2o", tmp_path) == Path("maps/mine.g2o")
    assert bench.graph_path("manhattan-500", tmp_path) is None
    assert bench.graph_path("intel-2000", tmp_path) is None
    with pytest.raises(InputError, match="'intel' not found"):  # as load_graph would
        bench.graph_path("intel", tmp_path)


def test_bench_graph_emits_the_cli_keys_on_a_file_and_not_on_a_generated_graph(monkeypatch,
                                                                               tmp_path):
    """`bench_graph` with its fresh processes and command line replaced by known figures (the
    in-process repeats run for real, on a tiny graph saved as the data set `intel`)."""
    from experiments.measure import load_graph
    from linslam.io import write_g2o

    graph = load_graph("manhattan-30")
    write_g2o(tmp_path / "intel.g2o", graph, graph.truth)
    contenders = [bench.Contender("linear-best", "linear-best", {})]
    fake_fresh_processes(monkeypatch, REFERENCE_ROUNDS, {"linear-best": PAPER_ROUNDS})
    paths = fake_cli(monkeypatch, CLI_ROUNDS)
    out, _ = bench.bench_graph("intel", tmp_path, contenders, repeats=1, rss=False,
                               fresh_rounds=3)
    assert paths == [tmp_path / "intel.g2o"] * 3
    assert out["intel.linear_best.cli_total_s"] == Metric(0.3125, "s", "lower")
    # one repeat: its setup + solve (the estimate's total_s, as the command line's JSON)
    repeat = out["intel.linear_best.setup_s"].value + out["intel.linear_best.solve_s"].value
    assert 0 < repeat <= out["intel.linear_best.total_s"].value  # within the call's wall time
    assert out["intel.ratio.linear_best_cli_over_repeat"] == Metric(0.3125 / repeat, "ratio",
                                                                    "lower")
    # a generated graph has no file: no command line, no key
    fake_fresh_processes(monkeypatch, REFERENCE_ROUNDS, {"linear-best": PAPER_ROUNDS})
    paths = fake_cli(monkeypatch, CLI_ROUNDS)
    out, _ = bench.bench_graph("manhattan-30", tmp_path, contenders, repeats=1, rss=False,
                               fresh_rounds=3)
    assert paths == []
    assert [k for k in out if "cli" in k] == []
    assert out["manhattan_30.linear_best.first_s"] == Metric(3.0, "s", "lower")


def completed(code: int, stdout: str = "", stderr: str = ""):
    import subprocess

    return lambda argv, **kw: subprocess.CompletedProcess(argv, code, stdout, stderr)


def test_a_failing_cli_is_a_solver_error_naming_the_graph_and_stderrs_first_line(monkeypatch,
                                                                                 tmp_path):
    import subprocess

    monkeypatch.setattr(bench.subprocess, "run", completed(
        1, stderr="linslam: warning: 2 exact duplicate edge(s)\nlinslam: error: failed\n"))
    with pytest.raises(SolverError) as err:
        bench.cli_solve("city10000", tmp_path / "city10000.g2o")
    assert str(err.value) == (f"linear-best on city10000, `linslam solve "
                              f"{tmp_path / 'city10000.g2o'}`: exit 1: "
                              "linslam: warning: 2 exact duplicate edge(s)")
    # exit 0 but no JSON object with a number for total_s
    for stdout in ("not json", "[1, 2]", '{"method": "linear-best"}', '{"total_s": null}'):
        monkeypatch.setattr(bench.subprocess, "run", completed(0, stdout, "a warning\n"))
        with pytest.raises(SolverError, match=r"^linear-best on intel, .*unparsable output "
                                              r".*; stderr: a warning$"):
            bench.cli_solve("intel", tmp_path / "intel.g2o")

    def too_slow(argv, **kw):
        raise subprocess.TimeoutExpired(argv, kw["timeout"])

    monkeypatch.setattr(bench.subprocess, "run", too_slow)
    with pytest.raises(SolverError, match="linear-best on intel, .*no answer after 5 s"):
        bench.cli_solve("intel", tmp_path / "intel.g2o", timeout=5)
    # in the rounds, the failure stops the bench with the same one line
    fake_fresh_processes(monkeypatch, [], {"linear-best": [1.0]})
    monkeypatch.setattr(bench.subprocess, "run", completed(2, stderr="linslam: error: no\n"))
    contenders = [bench.Contender("linear-best", "linear-best", {})]
    with pytest.raises(SolverError, match=r"linear-best on intel, .*exit 2: linslam: error: no$"):
        bench.first_calls("intel", tmp_path, contenders, 1, cli=tmp_path / "intel.g2o")


def test_the_cli_runs_the_real_command_line_on_a_tiny_file(tmp_path):
    from experiments.measure import load_graph
    from linslam.io import write_g2o

    graph = load_graph("manhattan-30")
    path = tmp_path / "tiny.g2o"
    write_g2o(path, graph, graph.truth)
    summary = bench.cli_solve("tiny", path)
    assert summary["method"] == "linear-best"
    assert summary["status"] == "ok"
    assert (summary["poses"], summary["edges"]) == (30, graph.n_edges)
    assert summary["total_s"] > 0
    assert summary["total_s"] == pytest.approx(summary["setup_s"] + summary["solve_s"])


def test_compare_gates_the_cli_ratio_and_skips_it_when_the_baseline_lacks_it(tmp_path, capsys):
    key = "city10000.ratio.linear_best_cli_over_repeat"
    assert key == metric_key("city10000", "ratio", bench_contract.CLI_RATIO)
    assert bench_contract.gated(key)
    baseline = write(tmp_path / "base.json", dict(BASE, **{key: (1.25, "ratio", "lower")}))
    worse = write(tmp_path / "worse.json", dict(BASE, **{key: (1.625, "ratio", "lower")}))
    assert bench.main(["--compare", str(baseline), "--current", str(worse)]) == 1
    assert f"REGRESSION {key}: 1.25 -> 1.625 (+30.0 % worse)" in capsys.readouterr().err
    # a baseline taken before the key existed (as the committed one): not compared
    old = write(tmp_path / "old.json", BASE)
    assert bench.main(["--compare", str(old), "--current", str(worse)]) == 0
    assert compare(load_metrics(worse), load_metrics(old)) == []


def test_bad_input_to_the_bench_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("LINSLAM_DATA", str(tmp_path))
    assert bench.main(["--graphs", "nosuch", "--fresh-rounds", "1"]) == 2
    assert capsys.readouterr().err.strip().startswith("bench: unknown graph 'nosuch'")
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    assert bench.main(["--compare", str(bad), "--current", str(bad)]) == 2
    assert capsys.readouterr().err.strip() == f"bench: {bad}: not JSON (line 1: Expecting " \
                                              "property name enclosed in double quotes)"
    missing = tmp_path / "none.json"
    assert bench.main(["--current", str(missing), "--compare", str(missing)]) == 2
    assert capsys.readouterr().err.strip() == f"bench: {missing}: No such file or directory"
