"""The runner in-process: rows, kept estimates and graphs, resume over damaged trial files,
tracebacks of unexpected failures, the quick variant, and the tidy tables."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from experiments.results import collect_results, stale_results
from experiments.runner import run_experiment
from experiments.spec import load_spec, parse_spec
from experiments.trial import _rejections
from linslam.errors import InputError
from linslam.graph import EdgeKind
from linslam.io import read_g2o, read_labels_csv, read_trajectory_csv
from linslam.methods import _REGISTRY, register
from linslam.metrics import accuracy_against_truth
from tests.experiments.conftest import same_metrics


def test_rows_estimates_graph_files_and_environment(tiny, tmp_path):
    out = tmp_path / "res"
    result = run_experiment(tiny, out)
    assert result.ok and result.trials == result.ran == 18 and result.failed == 6
    frame = pd.read_parquet(result.results_parquet)
    assert len(frame) == 18 and frame.trial_id.is_unique
    assert set(frame.graph) == {"m/noise_t=0.02", "m/noise_t=0.05", "io"}
    assert set(frame.graph_base) == {"m", "io"}
    assert str(frame["graph.noise_t"].dtype) == "float64"
    assert str(frame["graph.n"].dtype) == "Int64" and (frame["graph.n"] == 50).all()
    assert str(frame["set.memory_limit_gb"].dtype) == "float64"
    tiny_ekf = frame[frame.method == "ekf-tiny"]
    assert (tiny_ekf.status == "failed").all()
    assert tiny_ekf.error.str.match(r"Solver(Input)?Error: ekf: 50 poses need a dense").all()
    for trial_id in tiny_ekf.trial_id:  # an expected failure: no traceback
        assert json.loads((out / "trials" / f"{trial_id}.json").read_text())["traceback"] is None
    ok = frame[frame.status != "failed"]
    assert (ok.reference == "truth").all() and (ok.blas_threads == 1).all()
    lm = ok[ok.method == "gtsam-lm"]
    # LM minimises f from a start that reaches the truth's basin: below the truth's cost
    assert (lm.f <= lm.f_truth).all() and (lm.f_ratio_truth < 1).all()
    assert (frame.n_outliers[frame.graph == "io"] > 0).all()
    for row in ok.itertuples():
        # the kept estimate and truth give back the row's metrics without re-running
        est = read_g2o(out / row.estimate_file)
        _, truth = read_trajectory_csv(out / row.truth_file)
        graph = est.replace(truth=truth, initial=None)
        acc = accuracy_against_truth(est.initial, graph)
        assert acc["ate_rmse"] == pytest.approx(row.ate_rmse, rel=1e-12, abs=1e-15)
        assert acc["f"] == pytest.approx(row.f, rel=1e-12)
        _, kinds = read_labels_csv(out / row.labels_file)
        assert len(kinds) == row.edges == est.n_edges
        assert np.count_nonzero(kinds == EdgeKind.OUTLIER) == row.n_outliers
    assert len(list((out / "graphs").glob("*.truth.csv"))) == 6  # once per graph and seed
    # failed trials keep no estimate; the others one each
    assert len(list((out / "trials").glob("*.g2o"))) == 12
    env = json.loads((out / "env.json").read_text())
    assert isinstance(env["cholmod"], bool) and env["thread_pools"]
    assert env["packages"]["numpy"] and "commit" in env["git"]
    spec = json.loads((out / "spec.json").read_text())
    methods = spec["parts"][0]["methods"]
    assert methods[2]["config"]["memory_limit_gb"] == 1e-12
    assert methods[0]["config"]["max_iterations"] == 100
    assert [t["trial_id"] for t in spec["trials"]] == list(frame.trial_id)
    assert (out / "config.toml").read_text() == tiny.read_text()
    record = json.loads((out / "trials" / f"{lm.trial_id.iloc[0]}.json").read_text())
    assert record["config"]["max_iterations"] == 100 and record["traceback"] is None


def test_damaged_trial_files_are_run_again(tiny, tmp_path):
    out = tmp_path / "res"
    first = run_experiment(tiny, out)
    before = pd.read_parquet(first.results_parquet)
    ok_ids = list(before.trial_id[before.status != "failed"])
    files = {i: out / "trials" / f"{i}.json" for i in before.trial_id}
    text = files[ok_ids[0]].read_text()
    files[ok_ids[0]].write_text(text[: len(text) // 2])  # truncated
    files[ok_ids[1]].write_text("")  # empty
    files[ok_ids[2]].write_text("{}")  # valid JSON, not a trial record
    (out / "trials" / f"{ok_ids[3]}.g2o").unlink()  # record without its estimate
    damaged = set(ok_ids[:4])
    mtimes = {i: p.stat().st_mtime_ns for i, p in files.items() if i not in damaged}
    assert stale_results(out) is True
    partial = collect_results(out)
    assert set(partial.attrs["missing"]) == damaged and len(partial) == 14
    second = run_experiment(tiny, out)
    assert second.ran == 4 and second.ok
    assert {i: files[i].stat().st_mtime_ns for i in mtimes} == mtimes
    same_metrics(before, pd.read_parquet(second.results_parquet))
    assert stale_results(out) is False
    third = run_experiment(tiny, out, retry_failed=True)
    assert third.ran == 6  # only the failed trials


def test_unexpected_exception_keeps_traceback(tmp_path):
    def explode(graph, config):
        raise RuntimeError("boom\nsecond line")

    register("test-explode", explode, lambda: {}, "raises")
    try:
        spec = parse_spec({"seeds": [0], "graphs": [{"kind": "manhattan", "n": 30}],
                           "methods": [{"name": "test-explode"}]}, "x.toml")
        result = run_experiment(spec, tmp_path / "res")
    finally:
        del _REGISTRY["test-explode"]
    frame = pd.read_csv(result.results_csv)
    assert frame.status.tolist() == ["failed"] and result.ok
    assert frame.error.iloc[0] == "RuntimeError: boom second line"
    record = json.loads((tmp_path / "res" / "trials" / f"{frame.trial_id[0]}.json").read_text())
    assert "Traceback" in record["traceback"] and "in explode" in record["traceback"]


def test_quick_and_full_runs_do_not_share_a_folder(tiny, tmp_path):
    out = tmp_path / "res"
    quick = run_experiment(load_spec(tiny, quick=True), out)
    assert quick.trials == 9 and pd.read_csv(quick.results_csv).variant.eq("quick").all()
    with pytest.raises(InputError,
                       match=r"holds 9 trial\(s\) of .*quick.* that .*full.* does not include"):
        run_experiment(tiny, out)
    assert len(pd.read_csv(quick.results_csv)) == 9  # the quick results are all still there
    full = run_experiment(tiny, tmp_path / "full")
    assert full.ran == 18 and pd.read_csv(full.results_csv).variant.eq("full").all()


def test_parquet_and_csv_agree(tiny, tmp_path):
    result = run_experiment(tiny, tmp_path / "res")
    parquet = pd.read_parquet(result.results_parquet)
    csv = pd.read_csv(result.results_csv)
    assert list(parquet.columns) == list(csv.columns)
    for column in parquet.columns:
        p, c = parquet[column], csv[column]
        if pd.api.types.is_numeric_dtype(p) and not pd.api.types.is_bool_dtype(p):
            np.testing.assert_array_equal(p.astype("float64").to_numpy(na_value=math.nan),
                                          c.astype("float64").to_numpy(), err_msg=column)
        else:
            left = p.astype("string").fillna("").str.lower().tolist()
            right = c.astype("string").fillna("").str.lower().tolist()
            assert left == right, column
    pd.testing.assert_frame_equal(collect_results(tmp_path / "res"), parquet)


def test_rejections_precision_recall():
    from datasets.generate import generate

    graph = generate("manhattan", n=60, seed=0, outlier_count=4)
    outliers = np.flatnonzero(graph.kinds() == EdgeKind.OUTLIER)
    assert len(outliers) == 4
    inlier = int(np.flatnonzero(graph.kinds() != EdgeKind.OUTLIER)[0])
    got = _rejections(graph, {"rejected_edges": [*outliers[:3].tolist(), inlier]})
    assert got == {"n_rejected": 4, "precision": 0.75, "recall": 0.75}
    assert _rejections(graph, {"rejected_edges": []}) == {
        "n_rejected": 0, "precision": None, "recall": 0.0}
    assert _rejections(graph, {}) == {}


def test_best_known_optimum_beside_the_truth(tmp_path):
    spec = parse_spec({"seeds": [0], "graphs": [{"kind": "manhattan", "n": 50, "optimum": True}],
                       "methods": [{"name": "gtsam-lm"}, {"name": "linear-paper"}]}, "o.toml")
    cache = tmp_path / "cache"
    result = run_experiment(spec, tmp_path / "res", optimum_cache=str(cache))
    frame = pd.read_parquet(result.results_parquet)
    assert any(cache.iterdir())  # the optimum went to the given cache
    # f* is the lowest cost LM reached from several starts, spanning tree (gtsam-lm's) included
    assert (frame.f >= frame.f_star * (1 - 1e-9)).all()
    lm = frame[frame.method == "gtsam-lm"].iloc[0]
    assert lm.f_ratio == pytest.approx(1.0, abs=1e-6) and lm.opt_ate_rmse < 1e-3
    assert (frame.reference == "truth").all() and frame.ate_rmse.notna().all()
    _, optimum = read_trajectory_csv(tmp_path / "res" / lm.optimum_file)
    est = read_g2o(tmp_path / "res" / lm.estimate_file)
    from linslam.cost import graph_cost

    assert graph_cost(est, optimum) == pytest.approx(lm.f_star, rel=1e-9)


def test_missing_real_file_stops_before_running_unless_optional(tmp_path, capsys):
    from linslam.cli import main

    config = tmp_path / "real.toml"
    config.write_text('[[graphs]]\nfile = "/nonexistent/x.g2o"\n[[graphs]]\nkind = "intel"\n'
                      'n = 30\n[[methods]]\nname = "gtsam-lm"\n')
    assert main(["run", str(config), "-o", str(tmp_path / "a")]) == 2
    assert "/nonexistent/x.g2o" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()
    config.write_text(config.read_text().replace('x.g2o"\n', 'x.g2o"\noptional = true\n'))
    assert main(["run", str(config), "-o", str(tmp_path / "b")]) == 0
    frame = pd.read_csv(tmp_path / "b" / "results.csv")
    assert frame.graph.tolist() == ["intel"]


def test_one_run_per_folder(tiny, tmp_path):
    import fcntl

    from experiments.runner import _folder_lock

    out = tmp_path / "res"
    with _folder_lock(out):
        with pytest.raises(InputError, match="another `linslam run` is writing"):
            run_experiment(tiny, out)
    assert run_experiment(load_spec(tiny, quick=True), out).ok  # released after the block
    with open(out / ".lock") as fh:  # and free after the run
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)


def test_diagnostics_kept_in_the_trial_file():
    from experiments.trial import _json_diagnostics

    kept = _json_diagnostics({"rho": np.float64(1.5), "n": np.int64(3), "roots": [1.0, 2.0],
                              "virtual_x": np.zeros(5, complex), "nan": math.nan,
                              "rejected_edges": np.arange(2000), "long": list(range(2000))})
    assert kept == {"rho": 1.5, "n": 3, "roots": [1.0, 2.0], "rejected_edges": list(range(2000))}
    assert json.loads(json.dumps(kept)) == kept


def test_an_abandoned_pool_kills_its_workers_without_waiting():
    """A failed pool is not shut down with wait=True (a worker killed while holding the call
    queue's lock leaves the others blocked forever): its workers are killed instead."""
    import multiprocessing
    import time
    from concurrent.futures import ProcessPoolExecutor

    from experiments.runner import _abandon

    pool = ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn"))
    busy = pool.submit(time.sleep, 120)
    deadline = time.monotonic() + 60
    while not busy.running() and time.monotonic() < deadline:
        time.sleep(0.05)
    processes = list(pool._processes.values())
    assert busy.running() and processes
    start = time.monotonic()
    _abandon(pool)
    assert time.monotonic() - start < 30
    assert not any(p.is_alive() for p in processes)


def test_the_pool_managers_errors_are_dropped_only_once_the_pool_is_broken():
    import threading

    from experiments.runner import quiet_manager_hook

    seen: list[str] = []
    manager, other = threading.Thread(target=lambda: None), threading.Thread(target=lambda: None)
    broken = [False]
    hook = quiet_manager_hook(manager, lambda: broken[0], lambda a: seen.append(a.thread.name))

    def args(thread):
        return threading.ExceptHookArgs([RuntimeError, RuntimeError("x"), None, thread])

    hook(args(manager))  # a healthy pool's manager failing is a real error: passed on
    broken[0] = True
    hook(args(manager))  # after a worker died: dropped
    hook(args(other))  # any other thread: passed on
    assert seen == [manager.name, other.name]
