"""`linslam run CONFIG.toml -o RESULTS_DIR`: run an experiment (see experiments/)."""

from __future__ import annotations

import argparse

from linslam.cli._common import positive_int


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run an experiment config into a results directory")
    p.add_argument("config", help="experiment TOML")
    p.add_argument("-o", "--output", required=True, help="results directory (resumable)")
    p.add_argument("--jobs", type=positive_int, default=1, help="parallel trials (default 1)")
    p.add_argument("--scheduler", help="dask.distributed scheduler address")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from experiments.runner import run_experiment

    run_experiment(args.config, args.output, jobs=args.jobs, scheduler=args.scheduler)
    return 0
