"""The experiment runner: a spec's trials -> one record and estimate each -> tidy tables.

`run_experiment(spec, out_dir)` runs every trial not yet done in `out_dir` (see
`experiments.results` for the folder's layout and what counts as done), so a stopped run, even
one killed with SIGKILL, resumes where it was, and a damaged trial file is run again. Each trial
is written atomically as soon as it ends: its files first, its JSON record last. One run at a
time per folder: a second `run` into a folder another is writing is refused (an flock on
`.lock`, released by the kernel even when the holder is killed; the lock file is opened without
following a link and never truncated).

A folder belongs to one config: a run whose trials do not include every trial the folder
already holds (another config, or the quick variant of a full one) is refused before anything
is written, naming both, since its tables would hide the others' results. The same config
resumes, and a config that only adds trials extends the folder. Every path written is inside
the folder: a file name from a worker that leads out of it (absolute, `..`, a linked folder)
makes that trial a failed row naming the path; nothing is written there.

Where trials run:
- serially in this process (`jobs=1`), BLAS limited to one thread (threadpoolctl);
- in a local process pool (`jobs=N`), each worker's BLAS limited to one thread;
- on a Dask distributed cluster (`scheduler=ADDRESS`; the `dask` extra); the workers send back
  the records and file texts and this process writes them, so no shared filesystem is needed;
- trials of a `timing = true` part never run beside another trial: after all other trials, one
  at a time, each in a fresh child process (spawned) with BLAS on one thread, their peak RSS
  recorded (`peak_rss_mb`, and `base_rss_mb`: the child's RSS after importing the back-ends).
  They run on this machine even with a scheduler.

Local workers and timing children die with this process (Linux: a parent-death signal, set
when they start, which also covers SIGKILL; elsewhere a thread watching the parent's pid), so a
killed run leaves no process behind. A scheduler address is checked and connected to before
anything is written: a bad or unreachable one is one error line.

`echo=True` prints one line per finished trial and the path of results.csv on stdout; when stdout
is closed early (`linslam run ... | head -1`) the run carries on silently and writes everything.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import multiprocessing
import os
import signal
import socket
import stat
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from experiments.results import (
    FILE_KEYS,
    collect_results,
    inside_folder,
    read_trial,
    regular_nonempty,
    write_results,
)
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


def _open_lock(path: Path) -> int:
    """The lock file, opened for the lock alone: never through a link (one in its place is
    replaced by a new empty file) and never truncated."""
    flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    for _ in range(3):  # a link removed by us can be planted again; give up after a few
        try:
            fd = os.open(path, flags, 0o666)
        except OSError as err:
            if err.errno == errno.ELOOP and path.is_symlink():
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(path)  # the link only: its target is left as it is
                continue
            raise InputError(f"cannot open the lock file: {err.strerror or err}",
                             source=str(path)) from None
        if stat.S_ISREG(os.fstat(fd).st_mode):
            return fd
        os.close(fd)
        break
    raise InputError("cannot be used as the lock file (not a regular file)", source=str(path))


@contextlib.contextmanager
def _folder_lock(out: Path) -> Iterator[None]:
    """One run per results folder at a time (an flock, released even on SIGKILL)."""
    out.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no lock
        yield
        return
    fd = _open_lock(out / ".lock")
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise InputError("another `linslam run` is writing this results folder",
                             source=str(out)) from None
        yield
    finally:
        os.close(fd)


# ---------------------------------------------------------------- whose folder this is


def _folder_spec(out: Path) -> dict[str, Any] | None:
    """The folder's spec.json (of its last run), None when it is missing or unreadable."""
    try:
        data = json.loads(inside_folder(out, "spec.json", follow=True).read_text(
            encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, InputError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("trials"), list):
        return None
    return data


def _foreign_trials(spec: ExperimentSpec, out: Path, folder: dict[str, Any] | None) -> list[str]:
    """The folder's trials that are not trials of `spec`: those its spec.json lists, and every
    valid trial record on disk."""
    wanted = {t.trial_id for t in spec.trials()}
    listed = [str(t.get("trial_id")) for t in (folder or {}).get("trials", [])
              if isinstance(t, dict)]
    foreign = [i for i in listed if i not in wanted]
    seen = set(listed)
    trials = out / "trials"
    if trials.is_dir():
        for path in sorted(trials.glob("*.json")):
            stem = path.stem
            if stem not in wanted and stem not in seen and read_trial(out, stem) is not None:
                foreign.append(stem)
    return foreign


def _config_name(source: object, name: object, variant: object) -> str:
    where = source if isinstance(source, str) and source else "a config"
    return f"{where} (experiment {name!r}, {variant})"


def _check_folder(spec: ExperimentSpec, out: Path) -> None:
    """Refuse, before anything is written, a folder whose layout leads out of it, or that holds
    trials of another config (see the module docstring)."""
    root = os.path.realpath(out)
    for sub in ("trials", "graphs"):
        path = out / sub
        if not os.path.lexists(path):
            continue
        real = os.path.realpath(path)
        if os.path.commonpath([root, real]) != root:
            raise InputError(f"leads out of the results folder (to {real}); refusing to write "
                             "there", source=str(path))
        if not path.is_dir():
            raise InputError("is not a folder (the results folder keeps its trials there)",
                             source=str(path))
    folder = _folder_spec(out)
    foreign = _foreign_trials(spec, out, folder)
    if not foreign:
        return
    old = (_config_name(folder.get("source"), folder.get("name"), folder.get("variant"))
           if folder is not None else "another config")
    new = _config_name(spec.source, spec.name, spec.variant)
    raise InputError(f"holds {len(foreign)} trial(s) of {old} that {new} does not include (its "
                     "tables would hide them); run it into another folder", source=str(out))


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
    env: dict[str, Any] = {**environment(), "trial_blas_threads": TRIAL_BLAS_THREADS}
    with atomic_write(out / "env.json") as fh:
        json.dump(env, fh, indent=1)
    commit = env["git"]["commit"]
    return f"{commit}{'+dirty' if env['git']['dirty'] else ''}" if commit else None


def _record_path(out: Path, record: dict[str, Any]) -> Path:
    """trials/<id>.json of a worker's record; its id must be a plain file name."""
    trial_id = record.get("trial_id")
    if not isinstance(trial_id, str) or not trial_id or trial_id in (".", "..") \
            or "/" in trial_id or "\0" in trial_id:
        raise InputError(f"a worker returned a record with the trial id {trial_id!r}, not a "
                         "file name")
    return inside_folder(out, f"trials/{trial_id}.json")


def _refused(record: dict[str, Any], err: InputError) -> dict[str, Any]:
    """The record of a trial whose output named a path outside the folder: a failed row."""
    row = record["row"] | dict.fromkeys(FILE_KEYS) | {
        "status": "failed", "error": f"InputError: {err}"}
    return record | {"row": row, "traceback": None}


def _store(out: Path, output: Output, commit: str | None) -> dict[str, Any]:
    """Write a trial's files (graph files once), then its JSON record; returns its row. A file
    outside the folder is never written: the trial becomes a failed row naming the path."""
    record = output["record"]
    record_path = _record_path(out, record)
    try:
        files = {inside_folder(out, rel): (rel, text) for rel, text in output["files"].items()}
        for key in FILE_KEYS:
            if record["row"].get(key):
                inside_folder(out, record["row"][key])
    except InputError as err:
        files, record = {}, _refused(record, err)
    for path, (rel, text) in files.items():
        if rel.startswith("graphs/") and regular_nonempty(path):
            continue
        with atomic_write(path) as fh:
            fh.write(text)
    record["row"]["commit"] = commit
    with atomic_write(record_path) as fh:
        json.dump(record, fh, indent=1)
    return dict(record["row"])


# ---------------------------------------------------------------- child processes


PR_SET_PDEATHSIG = 1
"""prctl(2) option: the signal a process gets when its parent (the creating thread) exits."""


def _parent_death_signal() -> bool:
    """Ask the kernel to SIGKILL this process when its parent dies (Linux); False elsewhere."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return int(libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(parent_pid: int, every_s: float = 1.0) -> None:
    while os.getppid() == parent_pid:
        time.sleep(every_s)
    os._exit(1)


def die_with_parent(parent_pid: int) -> None:
    """Run at the start of a child process (a pool worker's initializer, a timing child): it
    is killed when `parent_pid` dies, or exits at once when that already happened."""
    if not _parent_death_signal():
        threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True,
                         name="linslam-parent-watch").start()
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity where the system has one)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


# ---------------------------------------------------------------- where trials run


def _serial(todo: list[Trial], section: str, cache: str | None) -> Iterator[Output]:
    for trial in todo:
        yield execute_trial(trial, section, cache)


def _pool(todo: list[Trial], jobs: int, section: str, cache: str | None) -> Iterator[Output]:
    context = multiprocessing.get_context("spawn")  # no forked BLAS/GTSAM thread state
    # the workers are started by this thread on submit (spawn), so the parent-death signal,
    # which follows the creating thread, lasts as long as the run
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=die_with_parent,
                               initargs=(os.getpid(),))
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


SCHEDULER_TIMEOUT_S = 10.0
"""How long connecting to a `--scheduler` may take (a refused connection fails at once)."""


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


def _check_address(address: str) -> str:
    """The scheme of a dask.distributed address; an `InputError` naming it when it is not one
    (empty, no port, an unknown scheme, an inproc address of another process)."""
    from distributed.comm import parse_address, parse_host_port
    from distributed.comm.registry import get_backend

    shown = f"--scheduler {address!r}"
    if not address.strip():
        raise InputError(f"{shown}: empty address (expected tcp://HOST:PORT)")
    try:
        scheme, location = parse_address(address, strict=False)
        get_backend(scheme)
        if scheme == "inproc":
            parts = location.split("/")
            if len(parts) != 3 or not parts[1].isdigit():
                raise ValueError("expected inproc://HOST/PID/N")
            if int(parts[1]) != os.getpid():
                raise ValueError("an inproc address works only inside the process that made it")
        else:
            parse_host_port(location)
    except Exception as err:  # distributed raises ValueError, TypeError, ImportError (ucx), ...
        raise InputError(f"{shown}: not a scheduler address ({_one_line(err)})") from None
    return str(scheme)


def _probe(address: str) -> None:
    """Fail at once, not after the timeout, when nothing listens at a TCP address."""
    from distributed.comm import parse_address, parse_host_port

    _, location = parse_address(address, strict=False)
    host, port = parse_host_port(location)
    try:
        socket.create_connection((host, port), timeout=SCHEDULER_TIMEOUT_S).close()
    except (OSError, OverflowError, ValueError) as err:
        reason = getattr(err, "strerror", None) or _one_line(err)
        raise InputError(f"--scheduler {address!r}: cannot connect ({reason})") from None


def connect_scheduler(address: str) -> Any:
    """A dask.distributed `Client` of `address`; an `InputError` (one line naming the address)
    when it is not an address, nothing answers there, or the connection fails."""
    try:
        from distributed import Client
    except ImportError:
        raise InputError("--scheduler needs dask.distributed (pip install 'linslam[dask]')"
                         ) from None
    scheme = _check_address(address)
    if scheme in ("tcp", "tls", "ws", "wss"):
        _probe(address)
    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT_S)
    except Exception as err:  # TLS without a TLS config is a TypeError, a timeout an OSError
        raise InputError(f"--scheduler {address!r}: cannot connect ({_one_line(err)})") from None


def _dask(todo: list[Trial], client: Any, section: str, cache: str | None) -> Iterator[Output]:
    from distributed import as_completed as dask_completed

    futures = [client.submit(execute_trial, t, section, cache, pure=False,
                             key=f"trial-{t.trial_id}") for t in todo]
    for fut in dask_completed(futures):
        yield fut.result()


def _timing_child(trial: Trial, section: str, cache: str | None, conn: Any,
                  parent_pid: int) -> None:
    die_with_parent(parent_pid)
    conn.send(execute_trial(trial, section, cache))
    conn.close()


def _timed(todo: list[Trial], section: str, cache: str | None) -> Iterator[Output]:
    """Each trial alone, in a fresh child process."""
    context = multiprocessing.get_context("spawn")
    for trial in todo:
        receive, send = context.Pipe(duplex=False)
        child = context.Process(target=_timing_child, args=(trial, section, cache, send,
                                                                  os.getpid()))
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
    with contextlib.ExitStack() as stack:
        client = None
        if scheduler is not None:  # before the folder is touched: a bad address writes nothing
            client = connect_scheduler(scheduler)
            stack.callback(_close_quietly, client)
        stack.enter_context(_folder_lock(out))
        _check_folder(spec, out)
        return _run(spec, trials, out, jobs, client, progress, retry_failed, optimum_cache,
                    echo)


def _close_quietly(client: Any) -> None:
    with contextlib.suppress(Exception):
        client.close()


def _run(spec: ExperimentSpec, trials: list[Trial], out: Path, jobs: int, client: Any,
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
        if client is not None:
            runs = _dask(others, client, spec.section, optimum_cache)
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

