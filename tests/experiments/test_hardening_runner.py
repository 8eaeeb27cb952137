"""`linslam run` and the file system, as a hostile world leaves it (issue 20): links planted in
the place of the files it writes, a second config run into a used folder, a worker naming a path
outside the folder, a killed run, temporary files a killed writer left, `--jobs` above the core
count and scheduler addresses that are none.

Each test runs the command (in process through `linslam.cli.main`, or as the console script
where the process matters) and checks the exit code, that stderr is one line naming the file or
value, that no traceback is printed and that nothing outside the folder (and nothing already
written) was touched.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import psutil
import pytest

from linslam.cli import main
from tests.linslam.cli.test_hardening import graph_file, one_error_line

EXE = Path(sys.executable).parent / "linslam"

ONE = """
name = "{name}"
seeds = {seeds}
[[graphs]]
label = "m"
kind = "manhattan"
n = 30
optimum = {optimum}
[[methods]]
name = "gtsam-lm"
"""
"""One generated 30-pose graph, one method: a trial per seed, a few tens of ms each."""


def config(tmp_path: Path, file: str = "c.toml", name: str = "c", seeds: str = "[0]",
           optimum: bool = False, extra: str = "") -> Path:
    path = tmp_path / file
    path.write_text(ONE.format(name=name, seeds=seeds, optimum=str(optimum).lower()) + extra)
    return path


def run_cli(capsys, *argv: object) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def run_ok(capsys, *argv: object) -> str:
    """Run `linslam run ...`, expect exit 0 and no warning or error; returns stderr."""
    code, _, err = run_cli(capsys, "run", *argv, "--no-progress")
    assert code == 0, err
    assert "Traceback" not in err and "linslam: error" not in err, err
    return err


def snapshot(folder: Path) -> dict[str, tuple[bytes, int] | str]:
    """Every entry under `folder`: (content, mtime) of files, the target of links."""
    found: dict[str, tuple[bytes, int] | str] = {}
    for path in sorted(folder.rglob("*")):
        rel = str(path.relative_to(folder))
        if path.is_symlink():
            found[rel] = os.readlink(path)
        elif path.is_file():
            found[rel] = (path.read_bytes(), path.stat().st_mtime_ns)
    return found


def only_trial_id(out: Path) -> str:
    return str(json.loads((out / "spec.json").read_text())["trials"][0]["trial_id"])


def dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


# ----- item 1: links in the place of the files linslam writes are replaced, never followed ----


def test_links_planted_in_a_results_folder_are_replaced_and_their_targets_untouched(
        capsys, tmp_path):
    cfg, out, victims = config(tmp_path), tmp_path / "R", tmp_path / "victims"
    run_ok(capsys, cfg, "-o", out)
    trial = only_trial_id(out)
    victims.mkdir()
    planted = [".lock", "results.csv", "results.parquet", "spec.json", "env.json",
               f"trials/{trial}.json", f"trials/{trial}.g2o"]
    for k, rel in enumerate(planted):
        victim = victims / f"v{k}"
        victim.write_text(f"precious {k}\n")
        (out / rel).unlink()
        (out / rel).symlink_to(victim)
    before = snapshot(victims)
    err = run_ok(capsys, cfg, "-o", out)
    assert "1 of 1 trials to run" in err  # the linked record was not taken for a result
    assert snapshot(victims) == before
    for rel in planted:
        assert not (out / rel).is_symlink() and (out / rel).is_file(), rel
    frame = pd.read_csv(out / "results.csv")
    assert frame.trial_id.tolist() == [trial] and (frame.status != "failed").all()
    assert json.loads((out / "trials" / f"{trial}.json").read_text())["trial_id"] == trial


def test_a_link_as_an_optimum_cache_entry_is_replaced_and_its_target_untouched(
        capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("LINSLAM_CACHE", str(tmp_path / "cache"))
    cfg = config(tmp_path, optimum=True)
    run_ok(capsys, cfg, "-o", tmp_path / "R1")
    (entry,) = (tmp_path / "cache" / "optima").glob("*.json")
    victim = tmp_path / "victim.json"
    victim.write_text('{"precious": true}\n')
    entry.unlink()
    entry.symlink_to(victim)
    run_ok(capsys, cfg, "-o", tmp_path / "R2")  # the entry is unusable: recomputed, rewritten
    assert victim.read_text() == '{"precious": true}\n'
    assert not entry.is_symlink() and json.loads(entry.read_text())["f_star"] > 0
    assert (pd.read_csv(tmp_path / "R2" / "results.csv").status != "failed").all()


def test_another_config_into_a_used_folder_is_refused_and_nothing_is_lost(capsys, tmp_path):
    good = config(tmp_path, "good.toml", name="good", seeds="[0, 1, 2]")
    other = config(tmp_path, "other.toml", name="other")
    out = tmp_path / "R"
    run_ok(capsys, good, "-o", out)
    before = snapshot(out)
    code, out_text, err = run_cli(capsys, "run", other, "-o", out, "--no-progress")
    assert code == 2 and out_text == ""
    one_error_line(err, str(out), str(good), "'good'", str(other), "'other'", "3 trial(s)",
                   "another folder")
    assert snapshot(out) == before
    assert len(pd.read_csv(out / "results.csv")) == 3


def test_quick_and_full_of_one_config_do_not_share_a_folder(capsys, tmp_path):
    cfg = config(tmp_path, seeds="[0, 1]", extra="[quick]\nseeds = [0]\n")
    out = tmp_path / "R"
    run_ok(capsys, cfg, "-o", out, "--quick")
    before = snapshot(out)
    code, _, err = run_cli(capsys, "run", cfg, "-o", out, "--no-progress")
    assert code == 2
    one_error_line(err, str(out), "quick", "full", "1 trial(s)")
    assert snapshot(out) == before


def test_the_same_config_resumes_and_a_config_that_only_adds_trials_extends(capsys, tmp_path):
    out = tmp_path / "R"
    first = config(tmp_path, "a.toml", name="grow", seeds="[0]")
    run_ok(capsys, first, "-o", out)
    assert "0 of 1 trials to run" in run_ok(capsys, first, "-o", out)
    grown = config(tmp_path, "b.toml", name="grow", seeds="[0, 1]")
    assert "1 of 2 trials to run" in run_ok(capsys, grown, "-o", out)
    assert len(pd.read_csv(out / "results.csv")) == 2
    code, _, err = run_cli(capsys, "run", first, "-o", out, "--no-progress")  # would hide seed 1
    assert code == 2
    one_error_line(err, str(out), "1 trial(s)")


# ----- item 7: every path written is inside the results folder ---------------------------------


def _hostile_worker(monkeypatch, files: dict[str, str] | None = None,
                    row: dict[str, str] | None = None) -> None:
    """The trial's worker returns extra files (or row fields) naming paths of its choosing, as
    a buggy or hostile Dask worker may; the real trial runs, only its answer is extended."""
    import experiments.runner as runner

    real = runner.execute_trial

    def worker(*args: object, **kwargs: object) -> dict:
        output = real(*args, **kwargs)
        output["files"].update(files or {})
        output["record"]["row"].update(row or {})
        return output

    monkeypatch.setattr(runner, "execute_trial", worker)


@pytest.mark.parametrize("how", ["dotdot", "absolute", "linked folder", "row"])
def test_a_worker_path_outside_the_folder_makes_a_failed_row_not_a_write(
        capsys, tmp_path, monkeypatch, how):
    cfg, out, outside = config(tmp_path), tmp_path / "R", tmp_path / "outside"
    outside.mkdir()
    out.mkdir()
    (out / "sub").symlink_to(outside, target_is_directory=True)
    rel = {"dotdot": "trials/../../outside/x.txt", "absolute": str(outside / "x.txt"),
           "linked folder": "sub/x.txt", "row": "../outside/x.g2o"}[how]
    if how == "row":
        _hostile_worker(monkeypatch, row={"estimate_file": rel})
    else:
        _hostile_worker(monkeypatch, files={rel: "written by the worker\n"})
    run_ok(capsys, cfg, "-o", out)
    assert list(outside.iterdir()) == []
    frame = pd.read_csv(out / "results.csv")
    assert frame.status.tolist() == ["failed"]
    assert frame.error.iloc[0].startswith(f"InputError: {rel}: leads out of the results folder")
    assert not list((out / "trials").glob("*.g2o"))  # none of the worker's files was written


def test_a_trials_folder_that_leads_outside_is_refused_before_any_write(capsys, tmp_path):
    cfg, out, outside = config(tmp_path), tmp_path / "R", tmp_path / "outside"
    outside.mkdir()
    out.mkdir()
    (out / "trials").symlink_to(outside, target_is_directory=True)
    code, _, err = run_cli(capsys, "run", cfg, "-o", out, "--no-progress")
    assert code == 2
    one_error_line(err, str(out / "trials"), "leads out of the results folder")
    assert list(outside.iterdir()) == []
    assert sorted(p.name for p in out.iterdir()) == [".lock", "trials"]


# ----- item 8: killed runs leave neither processes nor temporary files behind ------------------


POOLED = """
name = "k"
seeds = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]
[[graphs]]
kind = "manhattan"
n = 1000
[[methods]]
name = "gtsam-lm"
"""
"""Twelve trials of about a second each: still running when the run is killed."""

TIMED = """
name = "t"
seeds = [0]
timing = true
[[graphs]]
kind = "manhattan"
n = 20000
[[methods]]
name = "gtsam-lm"
"""
"""One timing trial of some 20 s, which its child would finish long after its parent died."""


def _cmdline(process: psutil.Process) -> list[str]:
    try:
        return process.cmdline()
    except psutil.Error:  # it ended meanwhile
        return []


def _children_once_busy(proc: subprocess.Popen, out: Path, workers: int, timing: bool,
                        timeout: float = 120) -> list[psutil.Process]:
    """The run's child processes once `workers` multiprocessing children run a trial: a first
    trial is done (pooled: the others are mid-trial), or the timing child has had 4 s to start."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            children = psutil.Process(proc.pid).children(recursive=True)
        except psutil.NoSuchProcess:
            break
        spawned = [c for c in children if "spawn_main" in " ".join(_cmdline(c))]
        if len(spawned) >= workers:
            if timing and time.time() - spawned[0].create_time() > 4:
                return children
            if not timing and any((out / "trials").glob("*.json")):
                return children
        time.sleep(0.05)
    raise AssertionError(f"no {workers} busy worker process(es): {proc.poll()}")


def _gone(processes: list[psutil.Process], timeout: float) -> list[psutil.Process]:
    """The processes still alive (zombies count as gone) after up to `timeout` seconds."""
    deadline = time.monotonic() + timeout
    while True:
        alive = []
        for p in processes:
            try:
                if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                    alive.append(p)
            except psutil.NoSuchProcess:
                continue
        if not alive or time.monotonic() > deadline:
            return alive
        time.sleep(0.1)


def _kill_midway(tmp_path: Path, sig: signal.Signals, timing: bool) -> list[tuple[int, str]]:
    """Start `linslam run` (two workers, or a timing child), kill it with `sig` once its
    children run a trial; returns (pid, command) of those still alive 10 s later, killed."""
    cfg = tmp_path / "k.toml"
    cfg.write_text(TIMED if timing else POOLED)
    jobs = [] if timing else ["--jobs", "2"]
    out = tmp_path / "R"
    proc = subprocess.Popen([str(EXE), "run", str(cfg), "-o", str(out), "--no-progress", *jobs],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        children = _children_once_busy(proc, out, 1 if timing else 2, timing)
        proc.send_signal(sig)
        proc.wait(timeout=30)
        alive = _gone(children, timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    left = [(p.pid, " ".join(_cmdline(p))[:80]) for p in alive]
    for p in alive:  # not left to the next test either
        with contextlib.suppress(psutil.Error):
            p.kill()
    return left


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="--jobs 2 needs two cores")
def test_sigkill_of_a_pooled_run_leaves_no_worker_behind(tmp_path):
    assert _kill_midway(tmp_path, signal.SIGKILL, timing=False) == []


@pytest.mark.slow
@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="--jobs 2 needs two cores")
def test_sigterm_of_a_pooled_run_leaves_no_worker_behind(tmp_path):
    assert _kill_midway(tmp_path, signal.SIGTERM, timing=False) == []


@pytest.mark.slow
def test_sigkill_of_a_timed_run_leaves_no_timing_child_behind(tmp_path):
    assert _kill_midway(tmp_path, signal.SIGKILL, timing=True) == []


def test_temporaries_a_killed_writer_left_are_removed_on_the_next_solve(capsys, tmp_path):
    graph = graph_file(tmp_path)
    stale = tmp_path / f".out.g2o.{dead_pid()}.x1y2z3w4.tmp"
    live = tmp_path / f".out.json.{os.getppid()}.x1y2z3w4.tmp"  # a live writer's: kept
    stale.write_text("VERTEX_SE2 0 0 0")
    live.write_text("{")
    code, _, err = run_cli(capsys, "solve", graph, "--method", "linear-best", "-o",
                           tmp_path / "out.g2o")
    assert code == 0, err
    assert not stale.exists() and live.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [live.name, "g.g2o", "out.g2o", "out.json"])


def test_temporaries_a_killed_run_left_are_removed_when_it_resumes(capsys, tmp_path):
    cfg, out = config(tmp_path, seeds="[0, 1]"), tmp_path / "R"
    run_ok(capsys, cfg, "-o", out)
    trial = only_trial_id(out)
    (out / "trials" / f"{trial}.json").unlink()  # the trial the kill interrupted
    pid = dead_pid()
    stale = [out / f".results.csv.{pid}.a1b2c3d4.tmp",
             out / "trials" / f".{trial}.json.{pid}.a1b2c3d4.tmp",
             out / "trials" / f".{trial}.g2o.{pid}.e5f6g7h8.tmp"]
    for path in stale:
        path.write_text("partial")
    assert "1 of 2 trials to run" in run_ok(capsys, cfg, "-o", out)
    assert [p for p in stale if p.exists()] == []
    assert not [p for p in out.rglob("*.tmp")]


def test_jobs_above_the_core_count_are_capped_with_one_warning(capsys, tmp_path):
    cfg, out = config(tmp_path), tmp_path / "R"
    run_ok(capsys, cfg, "-o", out)
    cores = len(os.sched_getaffinity(0))
    err = run_ok(capsys, cfg, "-o", out, "--jobs", "999")
    warnings = [line for line in err.splitlines() if line.startswith("linslam: warning: ")]
    assert warnings == [f"linslam: warning: --jobs 999: only {cores} usable core(s) here; "
                        f"running {cores} job(s)"], err
    assert err.splitlines() == [*warnings, "c: 0 of 1 trials to run"]
    err = run_ok(capsys, cfg, "-o", out, "--jobs", str(cores))
    assert "warning" not in err


def test_demo_jobs_above_the_core_count_are_capped_with_one_warning(capsys, tmp_path):
    (tmp_path / "file").write_text("not a folder")  # the demo stops right after the warning
    code, _, err = run_cli(capsys, "demo", "--jobs", "999", "-o", tmp_path / "file")
    warnings = [line for line in err.splitlines() if line.startswith("linslam: warning: ")]
    assert len(warnings) == 1 and "--jobs 999: only" in warnings[0], err
    assert code == 2 and "Traceback" not in err
    assert (tmp_path / "file").read_text() == "not a folder"


# ----- item 9: scheduler addresses that are none ------------------------------------------------


@pytest.mark.parametrize("address, needle", [
    ("", "empty address"),
    ("bogus", "missing port number"),
    ("inproc://nothing", "not a scheduler address"),
    ("inproc://127.0.0.1/1/1", "works only inside the process that made it"),
    ("tls://127.0.0.1:1", "cannot connect"),
    ("tcp://127.0.0.1:1", "cannot connect"),
    ("http://127.0.0.1:8787", "unknown address scheme 'http'"),
])
def test_a_bad_scheduler_is_one_line_naming_it_and_writes_nothing(capsys, tmp_path, address,
                                                                  needle):
    pytest.importorskip("distributed")
    cfg, out = config(tmp_path), tmp_path / "R"
    start = time.monotonic()
    code, out_text, err = run_cli(capsys, "run", cfg, "-o", out, "--scheduler", address)
    assert code == 2 and out_text == ""
    one_error_line(err, f"--scheduler {address!r}", needle)
    assert not out.exists()
    assert time.monotonic() - start < 5  # refused at once, not after a connect timeout
