"""The `linslam` command line: argument parsing and the error contract.

Exit codes: 0 success, 2 bad input (one line on stderr naming the file/line/value, no
traceback), 1 internal error. Each sub-command lives in its own module of this package.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from collections.abc import Sequence

from linslam.errors import InputError

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise InputError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    from linslam.cli import data, demo, evaluate, generate, info, report, run, solve

    parser = _Parser(prog="linslam", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for module in (info, solve, evaluate, generate, run, report, data, demo):
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `linslam` console script."""
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        return int(args.func(args) or 0)
    except InputError as err:
        print(f"linslam: error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except (FileNotFoundError, IsADirectoryError, PermissionError) as err:
        name = getattr(err, "filename", None) or ""
        print(f"linslam: error: {name}: {err.strerror or err}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("linslam: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return EXIT_OK
    except Exception:  # a bug: say so, with the traceback, exit 1
        traceback.print_exc()
        print("linslam: internal error (this is a bug; please report it)", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
