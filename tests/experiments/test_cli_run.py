"""`linslam run` as a user runs it: killed with SIGKILL and started again, and read through
`| head -1`. Real subprocesses, tiny graphs."""

from __future__ import annotations

import fcntl
import os
import pty
import signal
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import pandas as pd

from experiments.runner import run_experiment
from tests.experiments.conftest import same_metrics

ROOT = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-c", "import sys; from linslam.cli import main; sys.exit(main())"]

SLOW = """
name = "slow"
seeds = [0, 1, 2, 3]
[[graphs]]
label = "m"
kind = "manhattan"
n = 100
sweep = { noise_t = [0.02, 0.05] }
[[methods]]
name = "gtsam-lm"
[[methods]]
name = "linear-best"
[[methods]]
name = "lago"
"""
"""2 graphs x 4 seeds x 3 methods = 24 trials of a few tens of ms each."""


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def test_sigkill_midway_then_resume(tmp_path):
    config = tmp_path / "slow.toml"
    config.write_text(SLOW)
    out = tmp_path / "res"
    proc = subprocess.Popen([*CLI, "run", str(config), "-o", str(out), "--no-progress"],
                            env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if len(list((out / "trials").glob("*.json"))) >= 3:
            break
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    done = {p.name: (p.stat().st_mtime_ns, p.read_bytes())
            for p in (out / "trials").glob("*.json")}
    assert 3 <= len(done) < 24, "the kill must land midway"
    assert not (out / "results.csv").exists()
    again = subprocess.run([*CLI, "run", str(config), "-o", str(out), "--no-progress"],
                           env=_env(), capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert f"{24 - len(done)} of 24 trials to run" in again.stderr
    lines = [line for line in again.stdout.splitlines() if not line.startswith("results:")]
    assert len(lines) == 24 - len(done)  # every trial once: none repeated, none lost
    for name, (mtime, data) in done.items():
        path = out / "trials" / name
        assert (path.stat().st_mtime_ns, path.read_bytes()) == (mtime, data)
    resumed = pd.read_parquet(out / "results.parquet")
    assert len(resumed) == 24 and (resumed.status != "failed").all()
    uninterrupted = run_experiment(config, tmp_path / "ref")
    same_metrics(resumed, pd.read_parquet(uninterrupted.results_parquet))


def test_head_closes_stdout_and_the_run_still_completes(tiny, tmp_path):
    out = tmp_path / "res"
    cli = " ".join(f"'{a}'" for a in CLI)
    shell = f"set -o pipefail; {cli} run '{tiny}' -o '{out}' --no-progress | head -1"
    done = subprocess.run(["bash", "-c", shell], env=_env(), capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert len(done.stdout.splitlines()) == 1
    assert "Traceback" not in done.stderr and "BrokenPipe" not in done.stderr
    assert "trial/s" not in done.stderr  # no progress bar when stderr is not a terminal
    frame = pd.read_csv(out / "results.csv")
    assert len(frame) == 18 and len(pd.read_parquet(out / "results.parquet")) == 18


def test_progress_bar_on_a_terminal(tmp_path):
    config = tmp_path / "one.toml"
    config.write_text('seeds = [0, 1]\n[[graphs]]\nkind = "manhattan"\nn = 30\n'
                      '[[methods]]\nname = "gtsam-lm"\n')
    controller, terminal = pty.openpty()
    fcntl.ioctl(terminal, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    proc = subprocess.Popen([*CLI, "run", str(config), "-o", str(tmp_path / "res")], env=_env(),
                            stdout=subprocess.DEVNULL, stderr=terminal)
    os.close(terminal)
    chunks = []
    while True:
        try:
            data = os.read(controller, 4096)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    assert proc.wait(timeout=120) == 0
    text = b"".join(chunks).decode(errors="replace")
    assert "2/2" in text and "trial/s" in text
