"""The timing protocol ("measure what a user gets"): a warm-up on a graph of another structure,
the first call, the repeats, load average and the memory rise above the pre-solve level; the
timed trial's columns; `linslam solve --json`'s total_s as the first call."""

from __future__ import annotations

import json
import os
from collections.abc import Iterator

import numpy as np
import pytest

from experiments import measure
from experiments.spec import parse_spec
from experiments.trial import execute_trial
from linslam.errors import InputError
from linslam.estimate import Estimate
from linslam.graph import PoseGraph
from linslam.methods import _REGISTRY, register

TIME_COLUMNS = ("time.first_s", "time.first_setup_s", "time.first_solve_s", "time.median_s",
                "time.median_setup_s", "time.median_solve_s", "time.repeats", "time.warmup",
                "load_before", "load_after", "solve_rss_mb")


def estimate(graph: PoseGraph, setup_s: float = 0.0, solve_s: float = 0.0) -> Estimate:
    return Estimate(np.zeros((graph.n_poses, 3)), "test", {}, setup_s=setup_s, solve_s=solve_s)


class Recorder:
    """A solve function that records the graphs it is called with and returns scripted times."""

    def __init__(self, times: Iterator[tuple[float, float]] | None = None,
                 allocate_mb: int = 0, refuse: PoseGraph | None = None):
        self.calls: list[PoseGraph] = []
        self.times = times
        self.allocate_mb = allocate_mb
        self.refuse = refuse

    def __call__(self, graph: PoseGraph, config: object = None) -> Estimate:
        self.calls.append(graph)
        if graph is self.refuse:
            raise InputError("no GPS in this graph")
        if self.allocate_mb:
            block = np.ones(self.allocate_mb * 2**20 // 8)  # touched: resident
            assert block[-1] == 1.0
        setup, solve = next(self.times) if self.times is not None else (0.0, 0.0)
        return estimate(graph, setup, solve)


@pytest.fixture(scope="module")
def trial_graph() -> PoseGraph:
    return measure.generated_graph("manhattan", 0, n=60)


def test_the_warm_up_is_a_small_graph_of_another_structure(trial_graph):
    assert measure.warmup_kind("manhattan") == "intel"
    assert measure.warmup_kind("city10000.g2o") == "intel"
    assert measure.warmup_kind("intel") == "manhattan"
    assert measure.warmup_kind("resimulate:intel") == "manhattan"
    label, warm = measure.warmup_graph("manhattan", trial_graph)
    assert label == f"intel-{measure.WARMUP_POSES}" and warm.n_poses == measure.WARMUP_POSES
    assert not measure.same_edges(warm, trial_graph)


def test_a_warm_up_never_shares_the_trial_graphs_edge_list():
    # a graph described as something else that happens to be the seed-0 intel-like warm-up
    twin = measure.generated_graph("intel", 0, n=measure.WARMUP_POSES)
    label, warm = measure.warmup_graph("unknown.g2o", twin)
    assert label.endswith("seed 1") and not measure.same_edges(warm, twin)


def test_the_protocol_warms_up_then_calls_first_then_repeats(trial_graph):
    warm = measure.warmup_graph("manhattan", trial_graph)
    times = iter([(9.0, 9.0), (0.5, 1.5), (0.1, 0.4), (0.3, 0.2), (0.2, 0.9), (0.1, 0.1),
                  (0.4, 0.3)])
    solve = Recorder(times)
    result = measure.timing_protocol(solve, trial_graph, warm, repeats=5)
    assert len(solve.calls) == 1 + 1 + 5
    assert solve.calls[0] is warm[1] and all(g is trial_graph for g in solve.calls[1:])
    assert result.warmup == warm[0]
    assert (result.first.setup_s, result.first.solve_s, result.first.total_s) == (0.5, 1.5, 2.0)
    assert len(result.repeats) == 5 and [t.setup_s for t in result.repeats][0] == 0.1
    median = result.median
    assert median is not None
    # each figure's median apart: setups 0.1 0.3 0.2 0.1 0.4, solves 0.4 0.2 0.9 0.1 0.3
    assert (median.setup_s, median.solve_s) == (0.2, 0.3)
    assert all(t.wall_s >= 0 for t in (result.first, *result.repeats))


def test_a_refused_warm_up_is_recorded_not_raised(trial_graph):
    warm = measure.warmup_graph("manhattan", trial_graph)
    result = measure.timing_protocol(Recorder(refuse=warm[1]), trial_graph, warm, repeats=0)
    assert result.warmup == f"{warm[0]} (failed: InputError)" and result.median is None


def test_the_load_average_is_read_before_and_after(trial_graph, monkeypatch):
    loads = iter([(1.25, 0.0, 0.0), (2.5, 0.0, 0.0)])
    monkeypatch.setattr(os, "getloadavg", lambda: next(loads))
    result = measure.timing_protocol(Recorder(), trial_graph, None, repeats=1)
    assert (result.load_before, result.load_after) == (1.25, 2.5)
    assert result.warmup == "none"


def test_memory_is_the_rise_above_the_pre_solve_level(trial_graph):
    held = np.ones(64 * 2**20 // 8)  # memory of the process before the solve: not counted
    assert held[0] == 1.0
    result = measure.timing_protocol(Recorder(allocate_mb=80), trial_graph, None, repeats=0)
    assert result.solve_rss_mb >= 0.9 * 80
    assert result.solve_rss_mb < 80 + 64 * 0.9 and not result.solve_rss_floor


def test_a_method_that_allocates_nothing_still_registers(trial_graph):
    result = measure.timing_protocol(Recorder(), trial_graph, None, repeats=0)
    assert np.isfinite(result.solve_rss_mb) and result.solve_rss_mb >= measure.MEMORY_RESOLUTION_MB
    assert result.solve_rss_mb > 0


@pytest.fixture
def recording_method() -> Iterator[Recorder]:
    recorder = Recorder(iter([(0.01, 0.02)] * 20))
    register("test-recording", recorder, lambda: {}, "records its calls")
    try:
        yield recorder
    finally:
        del _REGISTRY["test-recording"]


def one_trial(timing: bool):
    spec = parse_spec({"seeds": [0], "timing": timing,
                       "graphs": [{"kind": "manhattan", "n": 40}],
                       "methods": [{"name": "test-recording"}]}, "t.toml")
    (trial,) = spec.trials()
    return execute_trial(trial)["record"]


def test_a_timed_trial_row_carries_the_protocol_columns(recording_method):
    record = one_trial(timing=True)
    row = record["row"]
    assert row["status"] == "ok"
    calls = recording_method.calls
    assert len(calls) == 1 + 1 + measure.TIMING_REPEATS
    assert calls[0].n_poses == measure.WARMUP_POSES and all(g.n_poses == 40 for g in calls[1:])
    for col in TIME_COLUMNS:
        assert row[col] is not None, col
    assert row["time.first_s"] == pytest.approx(0.03) == row["total_s"]
    assert row["time.first_setup_s"] == row["setup_s"] == 0.01
    assert row["time.median_s"] == pytest.approx(0.03) and row["time.repeats"] == 5
    assert row["time.warmup"] == f"intel-{measure.WARMUP_POSES}"
    assert row["solve_rss_mb"] > 0
    assert len(record["timing"]["repeats"]) == 5


def test_an_untimed_trial_leaves_the_protocol_columns_empty(recording_method):
    row = one_trial(timing=False)["row"]
    assert len(recording_method.calls) == 1 and row["status"] == "ok"
    assert all(row.get(col) is None for col in TIME_COLUMNS)


def test_solve_json_total_s_is_the_first_call(recording_method, tmp_path, capsys):
    from linslam.cli import main
    from linslam.io import write_g2o

    recording_method.times = iter([(0.25, 0.5), (7.0, 7.0)])
    graph = measure.generated_graph("manhattan", 0, n=30)
    write_g2o(tmp_path / "g.g2o", graph)
    assert main(["solve", str(tmp_path / "g.g2o"), "--method", "test-recording", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert len(recording_method.calls) == 1  # one call: the first
    assert (summary["setup_s"], summary["solve_s"]) == (0.25, 0.5)
    assert summary["total_s"] == summary["setup_s"] + summary["solve_s"]
