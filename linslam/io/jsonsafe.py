"""JSON that is always valid: non-finite numbers become null.

Python's `json` writes NaN and infinities as the bare words `NaN` and `Infinity`, which no
strict JSON reader accepts. Every JSON linslam writes (summaries, `--json` output, result
files) goes through `json_safe`, which turns them into `null`, numpy scalars and arrays into
Python numbers and lists, tuples into lists and keys into strings; the dumps use
`allow_nan=False`, so a value that slipped through is an error instead of invalid JSON.
"""

from __future__ import annotations

import json
import math
import os
from typing import IO, Any

import numpy as np

from linslam.io.atomic import atomic_write


def json_safe(value: Any) -> Any:
    """`value` with every non-finite float replaced by None and numpy types made Python ones.

    Values JSON has no form for (other objects) are given as their `str`.
    """
    if isinstance(value, bool) or value is None or isinstance(value, (str, int)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        return json_safe(value.item())
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return str(value)


def dumps_json(obj: Any, indent: int | None = None) -> str:
    """`obj` as strict JSON text (see `json_safe`)."""
    return json.dumps(json_safe(obj), indent=indent, allow_nan=False)


def dump_json(obj: Any, fh: IO[str], indent: int | None = None) -> None:
    """Write `obj` as strict JSON and a newline to an open text stream."""
    fh.write(dumps_json(obj, indent))
    fh.write("\n")


def write_json(path: str | os.PathLike[str], obj: Any, indent: int | None = 2) -> None:
    """Write `obj` as strict JSON to `path`, atomically."""
    text = dumps_json(obj, indent)
    with atomic_write(path) as fh:
        fh.write(text)
        fh.write("\n")
