"""The `linslam` command line: argument parsing and the error contract.

Exit codes: 0 success; 2 bad input (one line on stderr naming the file/line/value, no
traceback), including a file that cannot be written; 1 a numerical failure of a back-end (one
line) or an internal error (a bug: the traceback). Each sub-command lives in its own module of
this package.

`linslam/cli` is the one place in `linslam` allowed to import upward (`baselines`, `datasets`,
`experiments`, `reports`): the rest of the core names the back-ends only through the registry
(`linslam.methods`, by method name), so the flow stays one direction.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import traceback
import warnings
from collections.abc import Sequence

from linslam.allocator import check_environment
from linslam.errors import InputError, SolverError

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


def _fail(message: str, code: int) -> int:
    """Print `linslam: error: MESSAGE` as one line on stderr (after what stdout holds)."""
    with contextlib.suppress(OSError, ValueError):
        sys.stdout.flush()
    print("linslam: error: " + " ".join(message.split()), file=sys.stderr, flush=True)
    return code


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: object = None, line: str | None = None) -> None:
    """Python warnings (from linslam or a library) as one `linslam: warning:` line."""
    with contextlib.suppress(OSError, ValueError):
        sys.stdout.flush()
    print("linslam: warning: " + " ".join(str(message).split()), file=sys.stderr, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `linslam` console script."""
    previous_show = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        return _main(argv)
    finally:
        warnings.showwarning = previous_show


def _main(argv: Sequence[str] | None) -> int:
    try:
        check_environment()
        parser = build_parser()
        args = parser.parse_args(argv)
        return int(args.func(args) or 0)
    except InputError as err:
        return _fail(str(err), EXIT_INPUT)
    except SolverError as err:  # a numerical failure of a back-end, not the user's input
        return _fail(str(err), EXIT_INTERNAL)
    except BrokenPipeError:
        return EXIT_OK
    except OSError as err:  # the file system refused (missing file, no permission, disk full)
        name = getattr(err, "filename", None)
        where = f"{name}: " if name else ""
        return _fail(f"{where}{err.strerror or err}", EXIT_INPUT)
    except MemoryError:
        return _fail("out of memory", EXIT_INTERNAL)
    except KeyboardInterrupt:
        print("linslam: interrupted", file=sys.stderr)
        return 130
    except Exception:  # a bug: say so, with the traceback, exit 1
        traceback.print_exc()
        print("linslam: internal error (this is a bug; please report it)", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
