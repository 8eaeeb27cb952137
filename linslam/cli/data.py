"""`linslam datasets list | verify | fetch`: the registry of real data sets."""

from __future__ import annotations

import argparse

from linslam.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("datasets", help="list, verify or fetch the real data sets")
    p.add_argument("action", choices=("list", "verify", "fetch"))
    p.add_argument("names", nargs="*", help="data set names (default: all)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from datasets import registry

    names = args.names or None
    if args.action == "list":
        print(f"data directory: {registry.data_dir()}")
        for row in registry.list_datasets():
            print(row)
        return 0
    if args.action == "verify":
        bad = 0
        for row in registry.verify(names):
            print(row)
            bad += not getattr(row, "ok", True)
        if bad:
            raise InputError(f"{bad} data set(s) missing or failing their checksum; "
                             "run `linslam datasets fetch`")
        return 0
    for path in registry.fetch(names):
        print(path)
    return 0
