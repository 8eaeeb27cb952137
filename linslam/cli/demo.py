"""`linslam demo`: the main job. Runs the quick variant of the `reproduce` experiment (the
paper's claims C1-C5 on generated Manhattan-like and Intel-like graphs, nothing to download),
writes the report and prints the path of its `report.md`.

The config is `experiments/configs/reproduce.toml` of this checkout; results go to
`OUTPUT/results` (resumable: a second run only reports) and the report to `OUTPUT/report`.
The quick and the full variant are different configs, so they never share a folder: without
`-o` the quick demo writes to ./demo and `--full` to ./demo-full. `--jobs` above the usable
core count is capped to it, with one warning line.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from linslam.cli._common import output_path
from linslam.errors import InputError

DEFAULT_OUTPUT = "demo"
DEFAULT_FULL_OUTPUT = "demo-full"


def config_path() -> Path:
    """The `reproduce` config shipped with the project."""
    import experiments

    return Path(experiments.__file__).resolve().parent / "configs" / "reproduce.toml"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the main job: the quick reproduce experiment and its report")
    p.add_argument("-o", "--output", type=output_path, default=None,
                   help=f"folder for results/ and report/ (default ./{DEFAULT_OUTPUT}, with "
                        f"--full ./{DEFAULT_FULL_OUTPUT})")
    p.add_argument("--jobs", type=int, default=1,
                   help="parallel trials (default 1: the quick variant's trials run in-process "
                        "one after the other, so no timing is distorted by another trial)")
    p.add_argument("--full", action="store_true",
                   help="the full reproduce config instead of its quick variant (long)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from experiments.runner import run_experiment
    from experiments.spec import load_spec
    from linslam.cli.run import capped_jobs
    from reports.build import build_report

    config = config_path()
    if not config.exists():
        raise InputError("the reproduce config is missing from this checkout", source=str(config))
    if args.jobs < 1:
        raise InputError(f"--jobs {args.jobs}: expected at least 1")
    jobs = capped_jobs(args.jobs)
    out = Path(args.output or (DEFAULT_FULL_OUTPUT if args.full else DEFAULT_OUTPUT))
    spec = load_spec(config, quick=not args.full)
    start = time.perf_counter()
    print(f"linslam demo: {len(spec.trials())} trials of {config.name}"
          f"{'' if args.full else ' (quick)'} into {out / 'results'}", file=sys.stderr)
    result = run_experiment(spec, out / "results", jobs=jobs,
                            progress=sys.stderr.isatty(), echo=False)
    if not result.ok:
        print(f"linslam demo: {len(result.missing)} trial(s) did not finish; the report shows "
              "the rest", file=sys.stderr)
    written = build_report(out / "results", out / "report")
    print(f"linslam demo: done in {time.perf_counter() - start:.0f} s", file=sys.stderr)
    print(written[0])
    return 0
