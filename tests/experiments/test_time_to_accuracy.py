"""The time-to-accuracy experiment: traces, the first crossing, not-reached runs, resume."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from baselines.gtsam_optim import LMConfig, solve_lm
from experiments import time_to_accuracy as tta
from experiments.environment import commit_label
from experiments.measure import generated_graph
from linslam.cost import graph_cost
from linslam.errors import InputError

N = 300


@pytest.fixture(scope="module")
def graph() -> Any:
    return generated_graph("manhattan", 1, n=N)


@pytest.mark.parametrize("pipeline", [*tta.PIPELINES, tta.REFERENCE])
def test_trace_is_monotone_in_time_and_starts_at_the_start(pipeline: str) -> None:
    out = tta.trace_run(tta.TraceRequest(N, 0, pipeline, warmup=False))
    assert out["status"] == "ok"
    seconds, f = out["seconds"], out["f"]
    assert len(seconds) == len(f) == out["iterations"] + 1
    assert seconds[0] == out["start_s"]
    assert all(b > a for a, b in zip(seconds, seconds[1:], strict=False))
    # the point after the build is at least start + build
    assert seconds[1] >= out["start_s"] + out["build_s"]
    assert out["final_f"] == f[-1]


@pytest.mark.parametrize("start", ["odometry", "lago"])
def test_stepped_lm_ends_where_optimize_ends(graph: Any, start: str) -> None:
    poses0 = tta.start_poses(graph, start)
    trace, stop, _ = tta.lm_trace(graph, poses0, 0.0, LMConfig(), budget_s=1e9)
    est = solve_lm(graph, LMConfig(), poses0)
    assert stop == est.status == "converged"
    assert len(trace.f) - 1 == est.iterations
    assert trace.f[0] == graph_cost(graph, poses0)
    assert trace.f[-1] == graph_cost(graph, est.poses)


def test_lm_stops_at_the_budget_and_the_cap(graph: Any) -> None:
    poses0 = tta.start_poses(graph, "odometry")
    trace, stop, _ = tta.lm_trace(graph, poses0, 0.0, LMConfig(), budget_s=1e-12)
    assert (stop, len(trace.f)) == ("budget", 2)
    trace, stop, _ = tta.lm_trace(graph, poses0, 0.0, LMConfig(max_iterations=2), 1e9)
    assert (stop, len(trace.f)) == ("max_iterations", 3)


def test_time_to_accuracy_is_the_first_crossing() -> None:
    seconds = [0.5, 1.0, 2.0, 3.0, 4.0]
    f = [50.0, 1.002, 1.001, 1.0005, 1.0]
    # 1.001 <= 1.001 * 1.0: the limit itself counts as reached
    assert tta.time_to_accuracy(seconds, f, 1.0, 1.001) == (2.0, 2)
    assert tta.time_to_accuracy(seconds, f, 1.0, 1.01) == (1.0, 1)
    assert tta.time_to_accuracy(seconds, [0.9, 5.0], 1.0) == (0.5, 0)
    assert tta.time_to_accuracy(seconds, f, 1.0, 1.0) == (4.0, 4)
    assert tta.time_to_accuracy(seconds[:3], f[:3], 0.9) is None


def _record(pipeline: str, f: list[float], stop: str = "converged", status: str = "ok",
            poses: int = 100, seed: int = 0) -> dict[str, Any]:
    request = tta.TraceRequest(poses, seed, pipeline)
    record = tta._settings(request)
    record.update(status=status, edges=2 * poses)
    if status == "ok":
        record.update(stop=stop, seconds=[float(k + 1) for k in range(len(f))], f=f,
                      iterations=len(f) - 1, start_s=1.0, build_s=0.0)
    return record


def test_summary_f_star_and_not_reached_runs() -> None:
    records = [
        _record("linear+lm", [2.0, 1.0005, 1.0004]),
        _record("lago+lm", [3.0, 1.5], stop="converged"),  # a local minimum
        _record("lm-from-odometry", [9.0, 5.0], stop="budget"),
        _record("shonan+lm", [], status="refused"),
        _record(tta.REFERENCE, [1.3, 1.0]),
    ]
    summary = tta.summarize(tta.PlanConfig(sizes=(100,)), records)
    (g,) = summary["graphs"]
    assert (g["f_star"], g["run"], g["iteration"]) == (1.0, tta.REFERENCE, 1)
    rows = {r["pipeline"]: r for r in summary["rows"]}
    assert rows["linear+lm"]["reached"] and rows["linear+lm"]["time_to_accuracy_s"] == 2.0
    assert rows["linear+lm"]["final_ratio"] == pytest.approx(1.0004)
    for name, why in [("lago+lm", "converged above"), ("lm-from-odometry", "budget"),
                      ("shonan+lm", "refused")]:
        assert not rows[name]["reached"]
        assert rows[name]["time_to_accuracy_s"] is None
        assert rows[name]["not_reached"] == why
    json.dumps(summary, allow_nan=False)  # the summary is plain JSON


def test_bad_plans_are_input_errors() -> None:
    with pytest.raises(InputError, match="unknown pipeline 'ekf'"):
        tta.PlanConfig(pipelines=("ekf",))
    with pytest.raises(InputError, match="--budget"):
        tta.PlanConfig(budget_s=0.0)
    with pytest.raises(InputError, match="--accuracy"):
        tta.PlanConfig(accuracy=0.99)


def test_cli_bad_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert tta.main(["--out", str(tmp_path), "--sizes", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--sizes" in err[0]


def test_resume_skips_finished_records(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    plan = tta.PlanConfig(sizes=(100,), pipelines=("linear+lm", "lago+lm"))
    calls: list[str] = []

    def fake_run(request: tta.TraceRequest, timeout_s: float) -> dict[str, Any]:
        calls.append(request.pipeline)
        status = "timeout" if request.pipeline == "lago+lm" and calls.count("lago+lm") == 1 \
            else "ok"
        record = _record(request.pipeline, [2.0, 1.0], status=status)
        if status == "timeout":
            record["error"] = "> 1 s"
        return record

    monkeypatch.setattr(tta, "run_one", fake_run)
    tta.run_plan(plan, tmp_path, log=False)
    assert calls == ["linear+lm", "lago+lm", tta.REFERENCE]
    tta.run_plan(plan, tmp_path, log=False)  # the timeout is run again, nothing else
    assert calls[3:] == ["lago+lm"]
    summary = tta.run_plan(plan, tmp_path, log=False)
    assert len(calls) == 4
    assert {r["pipeline"] for r in summary["rows"]} == {"linear+lm", "lago+lm", tta.REFERENCE}
    # a record of other settings is not reused
    other = tta.PlanConfig(sizes=(100,), pipelines=("linear+lm",), budget_s=5.0,
                           reference=False)
    tta.run_plan(other, tmp_path, log=False)
    assert calls[4:] == ["linear+lm"]


def test_one_run_in_a_fresh_process(tmp_path: Path) -> None:
    request = tta.TraceRequest(120, 0, "lm-from-odometry")
    record = tta.run_one(request, timeout_s=300.0)
    assert record["status"] == "ok", record.get("error")
    assert record["warmup"] == "intel-200"
    assert record["pipeline"] == "lm-from-odometry" and record["poses"] == 120
    assert record["load_before"] is None or record["load_before"] >= 0
    assert record["commit"] == commit_label()  # each run names the code it ran
    assert tta.summarize(tta.PlanConfig(sizes=(120,)), [record])["rows"][0]["commit"] \
        == record["commit"]
    assert tta.finished_record(tmp_path / "none.json", request) is None


def test_shonan_above_its_limit_is_refused_without_a_run() -> None:
    from baselines.shonan import ShonanConfig

    record = tta.run_one(tta.TraceRequest(ShonanConfig().max_poses + 1, 0, "shonan+lm"), 1.0)
    assert record["status"] == "refused" and "max_poses" in record["error"]
