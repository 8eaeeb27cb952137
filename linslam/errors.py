"""The project's error types.

Everything a user can cause (a bad file, a bad value, a graph a solver cannot handle) raises an
`InputError`; the CLI turns it into one line on stderr and exit code 2. A numerical failure of a
back-end (a singular system, a non-finite result) is a `SolverError`: one line, exit code 1.
A back-end refusing an input it cannot handle (a disconnected graph, a graph above a memory
limit) is a `SolverInputError`, both a `SolverError` and an `InputError` (exit code 2).
Anything else is a bug (exit code 1, with the traceback).
"""

from __future__ import annotations


class LinslamError(Exception):
    """Base class of every error linslam raises on purpose."""


class InputError(LinslamError):
    """Bad input: a file, a line, a value or a graph that cannot be used.

    `source` names the file (or other origin) and `line` the 1-based line number, when known;
    `str()` gives the one-line message the CLI prints.
    """

    def __init__(self, message: str, source: str | None = None, line: int | None = None):
        self.message = message
        self.source = source
        self.line = line
        super().__init__(self._format())

    def _format(self) -> str:
        where = ""
        if self.source is not None:
            where = self.source if self.line is None else f"{self.source}:{self.line}"
        text = f"{where}: {self.message}" if where else self.message
        return " ".join(text.split())  # always one line

    def located(self, source: str, line: int | None = None) -> InputError:
        """The same error with a file (and line) attached, keeping what is already known."""
        return type(self)(
            self.message,
            self.source if self.source is not None else source,
            self.line if self.line is not None else line,
        )


class GraphError(InputError):
    """A pose graph that breaks the model's rules (bad information, missing vertex, ...).

    `edge` is the index of the offending edge when there is one, so a reader can name its line.
    """

    def __init__(
        self,
        message: str,
        source: str | None = None,
        line: int | None = None,
        edge: int | None = None,
    ):
        self.edge = edge
        super().__init__(message, source, line)

    def located(self, source: str, line: int | None = None) -> GraphError:
        err = GraphError(
            self.message,
            self.source if self.source is not None else source,
            self.line if self.line is not None else line,
            self.edge,
        )
        return err


class SolverError(LinslamError):
    """A numerical failure of a back-end (rank-deficient system, non-finite result).

    Not the user's input: the CLI prints the one-line message and exits with code 1.
    """

    def __init__(self, message: str):
        self.message = message
        super().__init__(" ".join(message.split()))


class SolverInputError(SolverError, InputError):
    """A back-end refuses an input it cannot handle (disconnected graph, too large, an anchor
    that is not a pose, non-finite equations from the chosen knobs): the user's input, exit 2."""

    def __init__(self, message: str, source: str | None = None, line: int | None = None):
        InputError.__init__(self, message, source, line)
