"""Shared helpers of the file readers and writers: streaming lines, parsing fields, formatting.

Readers never hold a whole file in memory: `numbered_lines` reads a binary file one line at a
time (with a bound on the line length, so a file without newlines cannot be slurped either),
decodes each line as strict UTF-8 and numbers it, so every problem can be reported as an
`InputError` with the path and the 1-based line. Writers format floats with `repr`, which
Python guarantees to read back as the identical double.

Numbers are read as a C program in the C locale reads them (g2o's `operator>>`, `strtod`):
fields are separated by ASCII whitespace only, digits are ASCII, and a number is the decimal
or exponent form (`-1`, `.5`, `2.`, `1e-3`). Python's `float` and `int` accept more
(`1_0`, Arabic-Indic or full-width digits, Unicode spaces around the text, `\x1c`..`\x1f` as
separators); those are refused here. `inf` and `nan` still parse, so that the readers refuse
them as non-finite values with their own message.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Iterator, Sequence

import numpy as np
from numpy.typing import NDArray

from linslam.errors import InputError
from linslam.types import FloatArray, IntArray

PathLike = str | os.PathLike[str]

MAX_LINE_BYTES = 1 << 20
"""Longest line accepted; longer lines (for example a run of NUL bytes) are an error."""

_SHOWN = 40
"""Longest piece of a bad field quoted in a message."""

C_WHITESPACE = " \t\n\r\v\f"
"""What C's `isspace` calls whitespace in the C locale: the only field separators."""

_C_SPACE_RUN = re.compile(r"[ \t\n\r\v\f]+")

_NUMBER_CHARACTERS = re.compile(r"[0-9A-Za-z+\-.]*")
"""The characters a C-locale number can hold (letters for the exponent and inf/nan): text made
of these alone is read by `float` exactly as `strtod` reads it (Python has no hex floats)."""

_INTEGER = re.compile(r"[+-]?[0-9]+")

_NUMBER_HINT = "numbers are ASCII decimal or exponent forms, as in the C locale"


def source_name(path: PathLike) -> str:
    """The path as the user gave it, for messages."""
    return os.fspath(path)


def shown(text: str) -> str:
    """A field's text quoted for a message, cut short if long."""
    if len(text) > _SHOWN:
        text = text[:_SHOWN] + "..."
    return repr(text)


def numbered_lines(path: PathLike) -> Iterator[tuple[int, str]]:
    """Yield (1-based line number, decoded text without the line ending) for every line.

    Raises `InputError` for a file that cannot be opened (no line), is empty, holds a NUL byte,
    a line longer than `MAX_LINE_BYTES` or bytes that are not UTF-8.
    """
    source = source_name(path)
    try:
        fh = open(path, "rb")  # closed by the with below
    except OSError as err:
        raise InputError(f"cannot open file: {err.strerror or err}", source) from None
    with fh:
        number = 0
        while True:
            try:
                raw = fh.readline(MAX_LINE_BYTES + 1)
            except OSError as err:
                raise InputError(f"cannot read file: {err.strerror or err}", source) from None
            if not raw:
                break
            number += 1
            if b"\0" in raw:
                raise InputError("NUL byte: not a text file", source, number)
            if len(raw) > MAX_LINE_BYTES:
                raise InputError(f"line longer than {MAX_LINE_BYTES} bytes", source, number)
            try:
                text = raw.decode("utf-8-sig" if number == 1 else "utf-8")
            except UnicodeDecodeError as err:
                byte = raw[err.start]
                raise InputError(
                    f"not valid UTF-8 (byte 0x{byte:02x} at column {err.start + 1})",
                    source,
                    number,
                ) from None
            yield number, text.rstrip("\r\n")
        if number == 0:
            raise InputError("empty file", source, 1)


def split_fields(text: str) -> list[str]:
    """The fields of a line separated by C-locale whitespace (`C_WHITESPACE`).

    `str.split()` also splits at Unicode spaces and at the ASCII separators 0x1c-0x1f; a line
    holding any of those takes the slower exact path, so they stay inside a field (and make it
    an error where a number or a tag is expected)."""
    if (text.isascii() and "\x1c" not in text and "\x1d" not in text
            and "\x1e" not in text and "\x1f" not in text):
        return text.split()
    return [f for f in _C_SPACE_RUN.split(text) if f]


def records(path: PathLike) -> Iterator[tuple[int, list[str]]]:
    """Yield (line number, whitespace-separated fields), skipping blank and `#` lines."""
    for number, text in numbered_lines(path):
        fields = split_fields(text)
        if fields and not fields[0].startswith("#"):
            yield number, fields


def is_number_text(text: str) -> bool:
    """Whether `text` is one number as C's `strtod` reads it in the C locale (inf/nan too)."""
    if _NUMBER_CHARACTERS.fullmatch(text) is None:
        return False
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse_floats(
    fields: Sequence[str], what: str, source: str, line: int, first: int = 1
) -> list[float]:
    """Every field as a float, or an `InputError` naming the first non-numeric field.

    `first` is the position of `fields[0]` on its line, for the message. Only C-locale
    number text is accepted (see the module docstring).
    """
    # fast path: one character check for the whole line, then Python's float
    if _NUMBER_CHARACTERS.fullmatch("".join(fields)) is not None:
        try:
            return [float(f) for f in fields]
        except ValueError:
            pass
    for k, f in enumerate(fields):
        if not is_number_text(f):
            raise InputError(
                f"non-numeric field {shown(f)} (field {first + k} of {what}; {_NUMBER_HINT})",
                source, line,
            )
    raise AssertionError("unreachable: some field is not a number")  # pragma: no cover


def parse_int(text: str, what: str, source: str, line: int) -> int:
    """An integer id that fits in int64 (ASCII digits with an optional sign, as C's `strtol`
    reads them), or an `InputError` quoting the text."""
    if len(text) <= 18 and text.isascii() and text.isdigit():  # the common case, fast
        return int(text)
    if _INTEGER.fullmatch(text) is None:
        raise InputError(f"{what} {shown(text)} is not an integer", source, line)
    # more than 19 significant digits cannot fit in int64 (and int() refuses 4300 digits)
    value = int(text) if len(text.lstrip("+-").lstrip("0")) <= 19 else 1 << 63
    if not -(1 << 63) <= value < (1 << 63):
        raise InputError(f"{what} {shown(text)} is out of range", source, line)
    return value


def require_finite(
    values: FloatArray, lines: IntArray, what: str, source: str
) -> None:
    """Raise an `InputError` at the line of the first row of `values` holding NaN or inf."""
    if values.size == 0:
        return
    bad = ~np.isfinite(values.reshape(len(values), -1)).all(axis=1)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        flat = values[row].reshape(-1)
        value = float(flat[~np.isfinite(flat)][0])
        raise InputError(f"non-finite value {value!r} in {what}", source, int(lines[row]))


def first_repeat(values: IntArray) -> int | None:
    """Index of the first element (in order) that repeats an earlier one, or None."""
    if len(values) == 0:
        return None
    _, first = np.unique(values, return_index=True)
    repeat = np.ones(len(values), dtype=bool)
    repeat[first] = False
    hits = np.flatnonzero(repeat)
    return int(hits[0]) if len(hits) else None


def format_rows(columns: Sequence[NDArray], tag: str | None = None, sep: str = " ") -> list[str]:
    """Lines `[tag] col1 col2 ...`: ints with str, floats with repr (exact round trip).

    Each column is (m,) or (m, k); the fields are joined by `sep`, each line ends in a newline.
    """
    parts: list[list[str]] = []
    for col in columns:
        arr = np.asarray(col)
        arr2 = arr.reshape(len(arr), int(np.prod(arr.shape[1:])))
        if np.issubdtype(arr2.dtype, np.integer):
            parts.append([sep.join(map(str, r)) for r in arr2.tolist()])
        else:
            as_float = arr2.astype(np.float64).tolist()
            parts.append([sep.join(map(repr, r)) for r in as_float])
    head = [] if tag is None else [tag]
    return [sep.join([*head, *row]) + "\n" for row in zip(*parts, strict=True)]


def write_lines(fh, lines: Iterable[str], chunk: int = 4096) -> None:
    """Write lines in chunks (fewer write calls than one per line)."""
    buf: list[str] = []
    for text in lines:
        buf.append(text)
        if len(buf) >= chunk:
            fh.write("".join(buf))
            buf.clear()
    if buf:
        fh.write("".join(buf))


def csv_rows(path: PathLike, header: Sequence[str]) -> Iterator[tuple[int, list[str]]]:
    """Yield (line number, fields) of a simple comma-separated file with a fixed header.

    The first non-blank line must be the header; blank and `#` lines are skipped; every row
    must have as many fields as the header. Fields are stripped of surrounding C-locale
    whitespace (`C_WHITESPACE`; other spaces stay and make a number field an error).
    """
    source = source_name(path)
    expected = ",".join(header)
    seen_header = False
    for number, text in numbered_lines(path):
        stripped = text.strip(C_WHITESPACE)
        if not stripped or stripped.startswith("#"):
            continue
        fields = [f.strip(C_WHITESPACE) for f in stripped.split(",")]
        if not seen_header:
            if [f.lower() for f in fields] != list(header):
                raise InputError(
                    f"expected the header line {expected!r}, got {shown(stripped)}", source, number
                )
            seen_header = True
            continue
        if len(fields) != len(header):
            raise InputError(
                f"a row of {expected!r} expects {len(header)} fields, got {len(fields)}",
                source,
                number,
            )
        yield number, fields
    if not seen_header:
        raise InputError(f"no header line {expected!r}", source, 1)


def id_value_rows(
    path: PathLike, header: Sequence[str], row_what: str
) -> tuple[IntArray, FloatArray, IntArray]:
    """(ids, finite values (k, len(header) - 1), line numbers) of a CSV `id,v1,v2,...`.

    The first column is an integer id, the rest are numbers; `row_what` names a row in the
    message for a non-finite value.
    """
    source = source_name(path)
    what = ",".join(header)
    ids: list[int] = []
    values: list[float] = []
    lines: list[int] = []
    for line, fields in csv_rows(path, header):
        ids.append(parse_int(fields[0], header[0], source, line))
        values.extend(parse_floats(fields[1:], what, source, line, first=2))
        lines.append(line)
    lines_arr = np.array(lines, dtype=np.int64)
    rows = np.array(values, dtype=np.float64).reshape(-1, len(header) - 1)
    require_finite(rows, lines_arr, row_what, source)
    return np.array(ids, dtype=np.int64), rows, lines_arr
