"""Where trials run: a Dask LocalCluster and a local process pool give the serial results;
timing trials run one by one in fresh child processes with BLAS on one thread."""

from __future__ import annotations

import json
import os

import pandas as pd
import pytest

from experiments.runner import run_experiment
from experiments.spec import parse_spec
from tests.experiments.conftest import same_metrics

SMALL = {
    "name": "small",
    "seeds": [0, 1],
    "graphs": [{"label": "m", "kind": "manhattan", "n": 50}],
    "methods": [{"name": "gtsam-lm"}, {"name": "linear-best"}],
}


def test_dask_local_cluster_equals_serial(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = parse_spec(SMALL, "small.toml")
    serial = run_experiment(spec, tmp_path / "serial")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        on_dask = run_experiment(spec, tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert on_dask.ran == 4 and on_dask.ok
    same_metrics(pd.read_parquet(serial.results_parquet), pd.read_parquet(on_dask.results_parquet))


def test_process_pool_equals_serial(tmp_path):
    spec = parse_spec(SMALL, "small.toml")
    serial = run_experiment(spec, tmp_path / "serial")
    pooled = run_experiment(spec, tmp_path / "pool", jobs=2)
    frame = pd.read_parquet(pooled.results_parquet)
    assert (frame.blas_threads == 1).all()  # pinned in every worker
    same_metrics(pd.read_parquet(serial.results_parquet), frame)


def test_timing_trials_run_alone_in_fresh_processes(tmp_path):
    spec = parse_spec({**SMALL, "timing": True, "seeds": [0], "methods": [
        {"name": "gtsam-lm"}, {"name": "ekf"}]}, "t.toml")
    result = run_experiment(spec, tmp_path / "res", jobs=2)
    frame = pd.read_parquet(result.results_parquet)
    assert frame.timing.all() and (frame.status != "failed").all()
    assert (frame.blas_threads == 1).all()
    assert (frame.peak_rss_mb >= frame.base_rss_mb).all() and (frame.base_rss_mb > 0).all()
    # the timing protocol: warm-up on another structure, first call, repeats, memory rise
    assert (frame["time.first_s"] == frame.total_s).all() and (frame["time.repeats"] == 5).all()
    assert (frame["time.median_s"] > 0).all() and frame.load_before.notna().all()
    assert (frame["time.warmup"] == "intel-200").all() and (frame.solve_rss_mb > 0).all()
    pids = {json.loads((tmp_path / "res" / "trials" / f"{i}.json").read_text())["pid"]
            for i in frame.trial_id}
    assert len(pids) == 2 and os.getpid() not in pids
