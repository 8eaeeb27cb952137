"""A worker killed under `linslam run`: a pool worker's death leaves the finished trials and an
exit code 1, a timing child's death a failed row; a second run completes either. Several
process starts each: marked slow."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pandas as pd
import psutil
import pytest

from tests.experiments.test_cli_run import CLI, _env

# `--jobs 2` is capped to the usable cores: on one core the run is serial and has no pool worker
pytestmark = pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs two cores")

CONFIG = """
seeds = [0, 1, 2]
timing = {timing}
[[graphs]]
kind = "manhattan"
n = 60
[[methods]]
name = "gtsam-lm"
"""


def _kill_a_worker(proc: subprocess.Popen, timeout: float = 120) -> int:
    """SIGKILL the first multiprocessing child of `proc` (not its resource tracker)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        for child in psutil.Process(proc.pid).children(recursive=True):
            try:
                if "spawn_main" in " ".join(child.cmdline()):
                    child.send_signal(signal.SIGKILL)
                    return child.pid
            except psutil.NoSuchProcess:
                continue
        time.sleep(0.01)
    raise AssertionError("no worker process appeared")


def _run(config, out, *extra):
    return subprocess.Popen([*CLI, "run", str(config), "-o", str(out), "--no-progress", *extra],
                            env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_pool_worker_killed(tmp_path):
    config = tmp_path / "c.toml"
    config.write_text(CONFIG.format(timing="false"))
    out = tmp_path / "res"
    proc = _run(config, out, "--jobs", "2")
    _kill_a_worker(proc)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 1 and "did not finish" in err and "Traceback" not in err, err
    finished = pd.read_csv(out / "results.csv")
    assert len(finished) < 3 and (finished.status != "failed").all()
    again = _run(config, out, "--jobs", "2")
    _, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    assert len(pd.read_csv(out / "results.csv")) == 3


@pytest.mark.slow
def test_timing_child_killed(tmp_path):
    config = tmp_path / "c.toml"
    config.write_text(CONFIG.format(timing="true"))
    out = tmp_path / "res"
    proc = _run(config, out)
    _kill_a_worker(proc)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err  # every trial has a record; the killed one failed
    frame = pd.read_csv(out / "results.csv")
    failed = frame[frame.status == "failed"]
    assert len(frame) == 3 and len(failed) == 1
    assert failed.error.iloc[0] == "ChildProcessError: trial process exited with code -9"
    again = _run(config, out, "--retry-failed")
    _, err = again.communicate(timeout=300)
    assert again.returncode == 0 and "1 of 3 trials to run" in err
    assert (pd.read_csv(out / "results.csv").status != "failed").all()
