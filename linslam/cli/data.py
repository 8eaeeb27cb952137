"""`linslam datasets list | verify | fetch`: the registry of real data sets."""

from __future__ import annotations

import argparse

from linslam.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("datasets", help="list, verify or fetch the real data sets")
    p.add_argument("action", choices=("list", "verify", "fetch"))
    p.add_argument("names", nargs="*", help="data set names (default: all)")
    p.set_defaults(func=run)


def _line(status: object) -> str:
    name = getattr(status, "name", "")
    state = getattr(status, "state", "")
    return f"{name:12s} {state:10s} {getattr(status, 'path', '')}"


def run(args: argparse.Namespace) -> int:
    from datasets import registry

    names = args.names or None
    if args.action == "list":
        print(f"data directory: {registry.data_dir()}")
        for row in registry.list_datasets():
            print(_line(row))
        return 0
    if args.action == "verify":
        rows = registry.verify(names)
        for row in rows:
            print(_line(row))
        bad = [r.name for r in rows if r.state != "ok"]
        if bad:
            raise InputError(f"{len(bad)} data set(s) missing or failing their checksum "
                             f"({', '.join(bad)}); run `linslam datasets fetch`")
        return 0
    for row in registry.fetch(names):
        print(_line(row))
    return 0
