"""experiments.measure: graphs by name, generator spec or file; fresh-process solves and memory;
and the environment recorder."""

from __future__ import annotations

import os

import numpy as np
import pytest

from experiments import environment, measure
from linslam.errors import InputError


def test_graphs_by_data_set_name_generator_spec_and_path(tmp_path):
    from datasets.generate import generate
    from linslam.io import write_g2o

    g = measure.load_graph("manhattan-60")
    ref = generate("manhattan", n=60, seed=0)
    assert g.n_poses == 60 and np.array_equal(g.measurement, ref.measurement)
    path = tmp_path / "small.g2o"
    write_g2o(path, g, g.truth)
    for name in (path, str(path)):
        assert measure.load_graph(name).n_edges == g.n_edges
    # a registered name is read from the data directory given
    write_g2o(tmp_path / "intel.g2o", g, g.truth)
    assert measure.load_graph("intel", tmp_path).n_poses == 60
    assert measure.load_graph("intel.g2o", tmp_path).n_poses == 60


@pytest.mark.parametrize("name", ["nonsense", "manhattan-", "warp-100"])
def test_a_bad_graph_name_is_an_input_error(name):
    with pytest.raises(InputError, match="unknown graph"):
        measure.load_graph(name)


def test_missing_files_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        measure.load_graph(str(tmp_path / "none.g2o"))
    with pytest.raises(InputError, match="not found"):
        measure.load_graph("intel", tmp_path)


def allocate(mb: int) -> dict[str, object]:
    """A child task: hold `mb` MB of touched memory during the measured call."""
    def fn() -> int:
        block = np.ones(mb * 1024 * 1024 // 8)
        return int(block.size)

    _, before, peak = measure.measure_memory(fn)
    return {"status": "ok", "before_mb": before, "peak_mb": peak, "pid": os.getpid()}


def fail() -> dict[str, object]:
    raise RuntimeError("no\nluck")


def die() -> dict[str, object]:
    os._exit(3)


def test_a_fresh_child_registers_its_allocation_above_its_pre_solve_level():
    out = measure.run_fresh(allocate, 200)
    assert out["status"] == "ok" and out["pid"] != os.getpid()
    assert out["peak_mb"] - out["before_mb"] >= 190


def test_a_failing_or_dying_child_is_an_error_result():
    assert measure.run_fresh(fail) == {"status": "failed", "error": "RuntimeError: no luck"}
    died = measure.run_fresh(die)
    assert died["status"] == "failed" and died["error"].startswith("exit 3")


def test_fresh_solve_reports_time_phases_memory_and_accuracy():
    out = measure.fresh_solve(measure.SolveRequest("manhattan-80", "linear-best"))
    assert out["status"] == "ok" and out["poses"] == 80
    assert out["total_s"] > 0 and out["peak_mb"] >= out["before_mb"] > 0
    assert out["cost"] > 0 and out["ate_truth_m"] is not None and isinstance(out["phases"], dict)
    bad = measure.fresh_solve(measure.SolveRequest("manhattan-80", "no-such-method"))
    assert bad["status"] == "failed" and "no-such-method" in bad["error"]


def test_the_environment_records_its_keys():
    env = environment.environment()
    assert {"time_utc", "python", "platform", "cpu", "cpu_count", "packages", "cholmod",
            "thread_pools", "thread_variables", "allocator", "git"} <= set(env)
    assert env["allocator"]["policy"] in ("keep", "system", "unavailable")
    meta = environment.bench_metadata({"repeats": 5})
    assert set(meta) == {"date_utc", "commit", "python", "platform", "cpu_count",
                         "load_average", "versions", "cholmod_available", "allocator", "blas",
                         "repeats"}
    assert meta["allocator"] == env["allocator"]
    assert set(meta["versions"]) == set(environment.BENCH_PACKAGES)
    assert all(isinstance(v, str) for v in meta["versions"].values())
    assert meta["commit"] == "unknown" or len(meta["commit"].removesuffix("+dirty")) == 40


def test_the_benchmarks_are_the_only_harnesses_with_an_argument_parser():
    """Experiments are configs run by `linslam run`; only the two benchmarks (the speed bench and
    the time-to-accuracy run, each timing contenders in their own fresh processes) have a
    command line of their own."""
    from pathlib import Path

    folder = Path(measure.__file__).parent
    parsers = sorted(p.name for p in folder.glob("*.py") if "argparse" in p.read_text())
    assert parsers == ["bench.py", "time_to_accuracy.py"]


def test_a_pinned_run_pins_the_linear_back_ends_own_blas_threads(monkeypatch):
    from linslam.linear import threads

    # above SUPERNODAL_ABOVE unknowns the back-end takes the usable cores, within the limit
    # in force: the run's pin
    seen: list[int] = []
    original = threads.choose_blas_threads

    def spy(largest: int, requested: int | None = None) -> int:
        seen.append(original(largest, requested))
        return seen[-1]

    monkeypatch.setattr("linslam.linear.backend.choose_blas_threads", spy)
    monkeypatch.setattr(threads, "usable_cores", lambda: 2)
    monkeypatch.setattr(threads, "SUPERNODAL_ABOVE", 0)
    out = measure.solve_once(measure.SolveRequest("manhattan-300", "linear-best", {}, None, 1,
                                                  reset_peak=False))
    assert out["status"] == "ok" and seen == [1]
