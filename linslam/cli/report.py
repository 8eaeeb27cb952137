"""`linslam report RESULTS_DIR -o REPORT_DIR`: tables and figures from results files."""

from __future__ import annotations

import argparse


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="tables (Markdown, CSV, LaTeX) and figures from results")
    p.add_argument("results", help="results directory written by `linslam run`")
    p.add_argument("-o", "--output", required=True, help="report directory")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from reports.build import build_report

    for path in build_report(args.results, args.output):
        print(path)
    return 0
