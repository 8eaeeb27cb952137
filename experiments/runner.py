"""The experiment runner: a spec's trials -> one record and estimate each -> tidy tables.

`run_experiment(spec, out_dir)` runs every trial not yet done in `out_dir` (see
`experiments.results` for the folder's layout and what counts as done), so a stopped run, even
one killed with SIGKILL, resumes where it was, and a damaged trial file is run again. Each trial
is written atomically as soon as it ends: its files first, its JSON record last. One run at a
time per folder: a second `run` into a folder another is writing is refused (an flock on
`.lock`, released by the kernel even when the holder is killed).

Where trials run:
- serially in this process (`jobs=1`), BLAS limited to one thread (threadpoolctl);
- in a local process pool (`jobs=N`), each worker's BLAS limited to one thread;
- on a Dask distributed cluster (`scheduler=ADDRESS`; the `dask` extra); the workers send back
  the records and file texts and this process writes them, so no shared filesystem is needed;
- trials of a `timing = true` part never run beside another trial: after all other trials, one
  at a time, each in a fresh child process (spawned) with BLAS on one thread, their peak RSS
  recorded (`peak_rss_mb`, and `base_rss_mb`: the child's RSS after importing the back-ends).
  They run on this machine even with a scheduler.

`echo=True` prints one line per finished trial and the path of results.csv on stdout; when stdout
is closed early (`linslam run ... | head -1`) the run carries on silently and writes everything.
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import sys
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from experiments.results import collect_results, read_trial, write_results
from experiments.spec import ExperimentSpec, Trial, load_spec
from experiments.trial import TRIAL_BLAS_THREADS, base_row, execute_trial, resolve_file
from linslam.errors import InputError
from linslam.io.atomic import atomic_write

Output = dict[str, Any]


@dataclass(frozen=True)
class RunResult:
    """What a run left in its folder."""

    results_csv: Path
    """The tidy table (CSV)."""
    results_parquet: Path
    """The same table (Parquet)."""
    trials: int
    """Trials in the spec (after skipping optional missing files)."""
    ran: int
    """Trials run this time (the others were already done)."""
    failed: int
    """Trials whose status is failed."""
    missing: tuple[str, ...]
    """Trials without a valid record (a worker died); run again to complete them."""

    @property
    def ok(self) -> bool:
        return not self.missing


class _Echo:
    """Lines on stdout that stop (and never stop the run) when the reader goes away."""

    def __init__(self, enabled: bool):
        self.enabled = enabled

    def line(self, text: str) -> None:
        if not self.enabled:
            return
        try:
            sys.stdout.write(text + "\n")
            sys.stdout.flush()
        except BrokenPipeError:
            self.enabled = False
            # later writes (and the interpreter's final flush) go to /dev/null
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            os.close(devnull)


def _runnable(spec: ExperimentSpec) -> list[Trial]:
    """The spec's trials; a missing real file is an error, or skipped when optional."""
    trials = spec.trials()
    missing = {}
    for g in spec.graphs:
        if g.file is not None and not resolve_file(g.file).exists():
            if not g.optional:
                raise InputError(f"graph {g.label!r}: data set file not found (run `linslam "
                                 "datasets fetch`, or mark the graph optional)",
                                 source=str(resolve_file(g.file)))
            missing[g.label] = g.file
    for label, file in missing.items():
        print(f"linslam run: skipping graph {label!r}: {file} not found", file=sys.stderr)
    return [t for t in trials if t.graph.label not in missing]


@contextlib.contextmanager
def _folder_lock(out: Path) -> Iterator[None]:
    """One run per results folder at a time (an flock, released even on SIGKILL)."""
    out.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock
        yield
        return
    with open(out / ".lock", "w") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise InputError("another `linslam run` is writing this results folder",
                             source=str(out)) from None
        yield


def _write_folder(spec: ExperimentSpec, trials: list[Trial], out: Path) -> str | None:
    """spec.json (with resolved back-end configs), config.toml and env.json; returns the commit."""
    from experiments.environment import environment
    from linslam.config import to_dict
    from linslam.methods import get_method

    resolved = spec.resolved()
    for part, data in zip(spec.parts, resolved["parts"], strict=True):
        for m, entry in zip(part.methods, data["methods"], strict=True):
            entry["config"] = to_dict(get_method(m.name).config(m.overrides))
    resolved["trials"] = [t.describe() | {"trial_id": t.trial_id} for t in trials]
    (out / "trials").mkdir(parents=True, exist_ok=True)
    with atomic_write(out / "spec.json") as fh:
        json.dump(resolved, fh, indent=1)
    source = Path(spec.source) if spec.source else None
    if source is not None and source.is_file():
        with atomic_write(out / "config.toml") as fh:
            fh.write(source.read_text(encoding="utf-8"))
    env = environment() | {"trial_blas_threads": TRIAL_BLAS_THREADS}
    with atomic_write(out / "env.json") as fh:
        json.dump(env, fh, indent=1)
    commit = env["git"]["commit"]
    return f"{commit}{'+dirty' if env['git']['dirty'] else ''}" if commit else None


def _store(out: Path, output: Output, commit: str | None) -> dict[str, Any]:
    """Write a trial's files (graph files once), then its JSON record; returns its row."""
    for rel, text in output["files"].items():
        path = out / rel
        if rel.startswith("graphs/") and path.exists() and path.stat().st_size > 0:
            continue
        with atomic_write(path) as fh:
            fh.write(text)
    record = output["record"]
    record["row"]["commit"] = commit
    with atomic_write(out / "trials" / f"{record['trial_id']}.json") as fh:
        json.dump(record, fh, indent=1)
    return dict(record["row"])


# ---------------------------------------------------------------- where trials run


def _serial(todo: list[Trial], section: str, cache: str | None) -> Iterator[Output]:
    for trial in todo:
        yield execute_trial(trial, section, cache)


def _pool(todo: list[Trial], jobs: int, section: str, cache: str | None) -> Iterator[Output]:
    context = multiprocessing.get_context("spawn")  # no forked BLAS/GTSAM thread state
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context)
    finished = False
    abandoning = threading.Event()
    previous_hook = threading.excepthook
    try:
        futures = [pool.submit(execute_trial, t, section, cache) for t in todo]
        manager = getattr(pool, "_executor_manager_thread", None)
        threading.excepthook = quiet_manager_hook(
            manager, lambda: abandoning.is_set() or bool(getattr(pool, "_broken", False)),
            previous_hook,
        )
        for fut in as_completed(futures):
            yield fut.result()
        finished = True
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:
            abandoning.set()
            _abandon(pool)
        threading.excepthook = previous_hook


def quiet_manager_hook(
    manager: threading.Thread | None, broken: Callable[[], bool],
    previous: Callable[[threading.ExceptHookArgs], object],
) -> Callable[[threading.ExceptHookArgs], None]:
    """A `threading.excepthook` that drops the exceptions of the pool's manager thread once the
    pool is broken (a worker died) or being abandoned, and passes every other to `previous`.
    CPython 3.11's manager thread can raise while it cleans up after a killed worker and a
    `shutdown(wait=False)` (python/cpython#132969, #94440); the death is already reported,
    in one line, and the missing trials run again, so its traceback would only be noise."""

    def hook(args: threading.ExceptHookArgs) -> None:
        if manager is not None and args.thread is manager and broken():
            return
        previous(args)

    return hook


def _abandon(pool: ProcessPoolExecutor) -> None:
    """Stop a pool that failed (a worker died) or whose consumer stopped, without waiting for
    it: a worker killed while holding the call queue's lock leaves the others blocked on it,
    and `shutdown(wait=True)` then waits for them forever (seen with SIGKILL on CPython 3.11).
    The surviving workers are killed; `_processes` and `_executor_manager_thread` are the
    executor's only handles on them."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    # best effort on a broken pool: a pipe or process handle its manager thread closed under
    # us (CPython 3.11 races) is no error of the user's, whom the caller tells what died
    with contextlib.suppress(OSError, ValueError):
        pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        with contextlib.suppress(OSError, ValueError):
            if process.is_alive():
                process.kill()
    # with its workers dead the manager thread ends; it reaps them too, so wait for it before
    # anyone asks a worker whether it is alive
    if manager is not None:
        manager.join(timeout=10)
    for process in processes:
        with contextlib.suppress(OSError, ValueError):
            process.join(timeout=10)


def _dask(todo: list[Trial], address: str, section: str, cache: str | None) -> Iterator[Output]:
    try:
        from distributed import Client
        from distributed import as_completed as dask_completed
    except ImportError:
        raise InputError("--scheduler needs dask.distributed (pip install 'linslam[dask]')"
                         ) from None
    try:
        client = Client(address, timeout=30)
    except (OSError, TimeoutError) as err:
        raise InputError(f"--scheduler {address}: cannot connect ({err})") from None
    try:
        futures = [client.submit(execute_trial, t, section, cache, pure=False,
                                 key=f"trial-{t.trial_id}") for t in todo]
        for fut in dask_completed(futures):
            yield fut.result()
    finally:
        client.close()


def _timing_child(trial: Trial, section: str, cache: str | None, conn: Any) -> None:
    conn.send(execute_trial(trial, section, cache))
    conn.close()


def _timed(todo: list[Trial], section: str, cache: str | None) -> Iterator[Output]:
    """Each trial alone, in a fresh child process."""
    context = multiprocessing.get_context("spawn")
    for trial in todo:
        receive, send = context.Pipe(duplex=False)
        child = context.Process(target=_timing_child, args=(trial, section, cache, send))
        child.start()
        send.close()
        try:
            output = receive.recv()
        except EOFError:
            output = None
        child.join()
        if output is None:  # the child died (killed, out of memory): a failed row
            row = base_row(trial, section) | {
                "status": "failed", "estimate_file": None,
                "error": f"ChildProcessError: trial process exited with code {child.exitcode}"}
            from experiments.results import SCHEMA

            output = {"record": {"schema": SCHEMA, "trial_id": trial.trial_id, "row": row,
                                 "trial": trial.describe(), "traceback": None}, "files": {}}
        yield output


# ---------------------------------------------------------------- the run


def run_experiment(
    config: str | Path | ExperimentSpec, out_dir: str | Path, jobs: int = 1,
    scheduler: str | None = None, progress: bool = False, retry_failed: bool = False,
    optimum_cache: str | None = None, echo: bool = False, quick: bool = False,
) -> RunResult:
    """Run (or resume) an experiment into `out_dir`; see the module docstring."""
    spec = config if isinstance(config, ExperimentSpec) else load_spec(config, quick=quick)
    out = Path(out_dir)
    trials = _runnable(spec)
    with _folder_lock(out):
        return _run(spec, trials, out, jobs, scheduler, progress, retry_failed, optimum_cache,
                    echo)


def _run(spec: ExperimentSpec, trials: list[Trial], out: Path, jobs: int, scheduler: str | None,
         progress: bool, retry_failed: bool, optimum_cache: str | None, echo: bool) -> RunResult:
    commit = _write_folder(spec, trials, out)

    def needed(t: Trial) -> bool:
        record = read_trial(out, t.trial_id)
        return record is None or (retry_failed and record["row"]["status"] == "failed")

    todo = [t for t in trials if needed(t)]
    timed = [t for t in todo if t.timing]
    others = [t for t in todo if not t.timing]
    stdout = _Echo(echo)
    from tqdm import tqdm

    bar = tqdm(total=len(todo), desc=spec.name, unit="trial", file=sys.stderr,
               disable=not progress, dynamic_ncols=True)
    if not progress:
        print(f"{spec.name}: {len(todo)} of {len(trials)} trials to run", file=sys.stderr)
    ran = 0
    try:
        if scheduler is not None:
            runs = _dask(others, scheduler, spec.section, optimum_cache)
        elif jobs > 1:
            runs = _pool(others, jobs, spec.section, optimum_cache)
        else:
            runs = _serial(others, spec.section, optimum_cache)
        for batch in (runs, _timed(timed, spec.section, optimum_cache)):
            for output in batch:
                row = _store(out, output, commit)
                ran += 1
                bar.update(1)
                bar.set_postfix_str(f"{row['method']} {row['status']}", refresh=False)
                ate = row.get("ate_rmse")
                stdout.line("\t".join([
                    str(row["status"]), str(row["part"]), str(row["graph"]), str(row["seed"]),
                    str(row["method"]), f"ate_rmse={ate:.6g}" if ate is not None else "ate_rmse=",
                    f"{row.get('trial_s') or 0.0:.2f}s"]))
    except BrokenProcessPool:
        print("linslam run: a worker process died; run again to complete the missing trials",
              file=sys.stderr)
    finally:
        bar.close()
        frame = collect_results(out)
        csv, parquet = write_results(out, frame)
    stdout.line(f"results: {csv}")
    missing = tuple(frame.attrs["missing"])
    return RunResult(csv, parquet, len(trials), ran,
                     int((frame["status"] == "failed").sum()) if len(frame) else 0, missing)

