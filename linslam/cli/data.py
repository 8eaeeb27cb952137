"""`linslam datasets list | verify | fetch [--force]`: the registry of real data sets.

`verify` and `fetch` print one line per data set (name, state, path) on stdout and exit 2, with
one `linslam: error:` line naming the files, when a data set is missing (verify) or fails its
checksum (both). `fetch` downloads the missing ones; `fetch --force` downloads the named ones
(default: all) again, which repairs a file failing its checksum: the present file is replaced
only once a download has passed the checksum.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from linslam.errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("datasets", help="list, verify or fetch the real data sets")
    # one sub-command each, so that `fetch --force NAME` and `fetch NAME --force` both parse
    actions = p.add_subparsers(dest="action", required=True, metavar="{list,verify,fetch}")
    actions.add_parser("list", help="the data directory and the state of every data set")
    for action, text in (("verify", "check the checksums"),
                         ("fetch", "download the missing data sets and check them")):
        q = actions.add_parser(action, help=text)
        q.add_argument("names", nargs="*", help="data set names (default: all)")
        if action == "fetch":
            q.add_argument("--force", action="store_true",
                           help="download again even when present (repairs a file failing its "
                                "checksum; it is replaced only by a download that passes)")
    p.set_defaults(func=run)


def _line(status: object) -> str:
    name = getattr(status, "name", "")
    state = getattr(status, "state", "")
    return f"{name:12s} {state:10s} {getattr(status, 'path', '')}"


def _refuse_bad(rows: Sequence[object], allowed: frozenset[str]) -> None:
    """An `InputError` naming the data sets (and files) whose state is not in `allowed`."""
    bad = [r for r in rows if getattr(r, "state", "") not in allowed]
    if not bad:
        return
    names = " ".join(getattr(r, "name", "") for r in bad)
    files = ", ".join(f"{getattr(r, 'name', '')}: {getattr(r, 'path', '')} "
                      f"{getattr(r, 'state', '')}" for r in bad)
    mismatch = any(getattr(r, "state", "") == "mismatch" for r in bad)
    hint = (f"run `linslam datasets fetch --force {names}` to download them again" if mismatch
            else f"run `linslam datasets fetch {names}`")
    raise InputError(f"{len(bad)} data set(s) missing or failing their checksum ({files}); "
                     f"{hint}")


def run(args: argparse.Namespace) -> int:
    from datasets import registry

    if args.action == "list":
        print(f"data directory: {registry.data_dir()}")
        for row in registry.list_datasets():
            print(_line(row))
        return 0
    names = args.names or None
    if args.action == "verify":
        rows = registry.verify(names)
        for row in rows:
            print(_line(row))
        _refuse_bad(rows, frozenset({"ok"}))
        return 0
    chosen = [registry.get(n).name for n in names] if names else list(registry.DATASETS)
    rows = []
    for name in chosen:  # one at a time: each line is printed once its file is in place
        (row,) = registry.fetch([name], force=args.force)
        print(_line(row), flush=True)
        rows.append(row)
    _refuse_bad(rows, frozenset({"ok"}))
    return 0
