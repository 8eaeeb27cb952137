"""`linslam run CONFIG.toml -o RESULTS_DIR`: run (or resume) an experiment (see experiments/).

The config is validated in full before any trial runs (a bad key, method or kind is exit 2).
Progress goes to stderr (a tqdm bar on a terminal); stdout gets one tab-separated line per
finished trial (status, part, graph, seed, method, ate_rmse=..., trial seconds) and then
`results: PATH` of `results.csv`. Exit 0 when every trial has a record (failed trials are rows
with their error), 1 when some did not finish (a worker died; run again to resume), 2 for bad
input: a bad config or `--scheduler` address, or a folder holding another config's trials (the
quick variant is another config than the full one), refused before anything is written.
When stdout is closed early (`linslam run ... | head -1`) the run carries on without it and
still writes every trial and the results tables. `--jobs` above the usable core count is capped
to it, with one warning line.
"""

from __future__ import annotations

import argparse
import sys

from linslam.cli._common import output_path, positive_int, warn


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run an experiment config into a results directory")
    p.add_argument("config", help="experiment TOML")
    p.add_argument("-o", "--output", type=output_path, required=True,
                   help="results directory (resumable)")
    p.add_argument("--quick", action="store_true",
                   help="run the [quick] variant (its trials hash apart from the full ones)")
    p.add_argument("--jobs", type=positive_int, default=1,
                   help="parallel trials in a local process pool (default 1); BLAS is pinned to "
                        "one thread per worker")
    p.add_argument("--scheduler", help="run the trials on this dask.distributed scheduler "
                                       "(needs the `dask` extra)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--retry-failed", action="store_true",
                   help="run again the trials whose status is failed")
    p.add_argument("--optimum-cache",
                   help="folder of the best-known optimum cache (default: the user cache)")
    p.set_defaults(func=run)


def capped_jobs(jobs: int) -> int:
    """`--jobs`, at most the usable core count (more would only slow every trial down, and
    distort its timings); a warning line when it is capped."""
    from experiments.runner import usable_cores

    cores = usable_cores()
    if jobs <= cores:
        return jobs
    warn(f"--jobs {jobs}: only {cores} usable core(s) here; running {cores} job(s)")
    return cores


def run(args: argparse.Namespace) -> int:
    from experiments.runner import run_experiment
    from experiments.spec import load_spec

    spec = load_spec(args.config, quick=args.quick)
    jobs = capped_jobs(args.jobs)
    progress = not args.no_progress and sys.stderr.isatty()
    result = run_experiment(spec, args.output, jobs=jobs, scheduler=args.scheduler,
                            progress=progress, retry_failed=args.retry_failed,
                            optimum_cache=args.optimum_cache, echo=True)
    if not result.ok:
        print(f"linslam run: {len(result.missing)} trial(s) did not finish; run again to "
              "complete them", file=sys.stderr)
    return 0 if result.ok else 1
