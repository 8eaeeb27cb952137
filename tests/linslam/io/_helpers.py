"""Helpers shared by the io tests: writing small files and checking error messages."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from linslam.errors import InputError
from linslam.graph import PoseGraph

GRAPH_FIELDS = ("i", "j", "measurement", "information", "initial", "ids", "fixed")


def write_bytes(path: Path, content: bytes | str) -> Path:
    path.write_bytes(content.encode("utf-8") if isinstance(content, str) else content)
    return path


def expect_error(
    reader: Callable[[Path], object], path: Path, line: int | None, *needles: str
) -> InputError:
    """The reader raises an InputError: one line, naming the file, the line and `needles`."""
    with pytest.raises(InputError) as info:
        reader(path)
    err = info.value
    text = str(err)
    assert "\n" not in text
    assert err.source == str(path)
    assert text.startswith(str(path))
    assert err.line == line
    if line is not None:
        assert f"{path}:{line}:" in text
    for needle in needles:
        assert needle in text, text
    return err


def assert_same_graph(a: PoseGraph, b: PoseGraph) -> None:
    """Every number identical (bit for bit, NaN never occurs), same shapes and dtypes."""
    assert a.n_poses == b.n_poses
    for name in GRAPH_FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        if x is None or y is None:
            assert x is None and y is None, name
            continue
        assert x.dtype == y.dtype, name
        assert np.array_equal(x, y), name
        # equal also for -0.0 versus 0.0: compare the bits
        assert x.tobytes() == y.tobytes(), name
