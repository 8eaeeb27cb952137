"""`linslam report RESULTS_DIR -o REPORT_DIR`: report.md and report.html with tables
(Markdown, CSV, LaTeX) and figures (PNG, PDF) from a results folder written by `linslam run`,
or from a folder of such folders (one section each).

`linslam report --compare A B -o OUT`: two results folders of the same config side by side,
the median ratio B/A of each metric per (part, graph, method) (`reports.compare`), as
compare.md, compare.csv and compare.html; folders of different configs are refused (exit 2).

Damaged trials (a value of the wrong type, a stored path leading out of the results folder, a
file that cannot be read) are listed in the report and named in one warning line per folder;
exit code 2 (one line naming the file) only when no folder has a usable trial."""

from __future__ import annotations

import argparse

from linslam.cli._common import output_path
from linslam.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="report.md/.html, tables and figures from results")
    p.add_argument("results", nargs="?",
                   help="results folder of `linslam run` (or a folder of them)")
    p.add_argument("-o", "--output", type=output_path, required=True, help="report folder")
    p.add_argument("--compare", nargs=2, metavar=("A", "B"),
                   help="compare two results folders of one config instead (ratios B/A)")
    p.add_argument("--statistic", choices=("median", "mean"), default="median",
                   help="table cells: median and IQR (default) or mean and standard deviation")
    p.add_argument("--list", action="store_true", help="print every file written, not only "
                                                       "the path of report.md")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from linslam.cli._common import warn

    if (args.results is None) == (args.compare is None):
        raise InputError("linslam report: give either RESULTS or --compare A B")
    if args.compare is not None:
        from reports.compare import compare_folders

        written = compare_folders(args.compare[0], args.compare[1], args.output)
    else:
        from reports.build import build_report

        written = build_report(args.results, args.output, statistic=args.statistic, warn=warn)
    for path in written[1:] if args.list else []:
        print(path)
    print(written[0])
    return 0
