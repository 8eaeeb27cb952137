"""`--set` overrides are parsed by the config field's type."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import pytest

from linslam.config import apply_overrides, check_fields, parse_set_args, to_dict
from linslam.errors import InputError


@dataclass(frozen=True)
class Demo:
    a: float = 1.0
    """a number"""
    b: int = 2
    """an integer"""
    c: Literal["x", "y"] = "x"
    """a choice"""
    d: bool = False
    """a flag"""
    e: int | None = None
    """optional"""


def test_overrides_parse_by_type():
    cfg = apply_overrides(Demo(), parse_set_args(["a=2.5", "b=7", "c=y", "d=true", "e=3"]))
    assert cfg == Demo(2.5, 7, "y", True, 3)
    assert to_dict(cfg) == {"a": 2.5, "b": 7, "c": "y", "d": True, "e": 3}
    assert apply_overrides(Demo(e=3), {"e": "none"}).e is None


@pytest.mark.parametrize("item, text", [
    ("a=abc", "expected a number"), ("b=1.5", "integer"), ("c=z", "one of x, y"),
    ("d=maybe", "true or false"), ("zz=1", "no field 'zz'"), ("a=nan", "NaN"),
])
def test_bad_overrides(item, text):
    with pytest.raises(InputError, match=text):
        apply_overrides(Demo(), parse_set_args([item]))


def test_malformed_set():
    with pytest.raises(InputError, match="key=value"):
        parse_set_args(["novalue"])


@dataclass(frozen=True)
class _Ranged:
    """A config with one field of each range rule."""

    length: float = 1.0
    """> 0."""
    tol: float = 0.0
    """>= 0."""
    factor: float = 2.0
    """> 1."""
    p: float = 0.5
    """In (0, 1)."""
    w: float = 1.0
    """In [0, 1]."""
    iters: int = 3
    """>= 0."""
    optional: float | None = None
    """> 0 when set."""

    def __post_init__(self) -> None:
        check_fields(self, positive=("length", "optional"), non_negative=("tol",),
                     above_one=("factor",), open_unit=("p",), closed_unit=("w",),
                     counts=("iters",))


@pytest.mark.parametrize(
    "item, text",
    [
        ("length=inf", "length must be a finite number > 0, got inf"),
        ("length=0", "length must be a finite number > 0, got 0.0"),
        ("tol=-1e-9", "tol must be a finite number >= 0"),
        ("tol=inf", "tol must be a finite number >= 0, got inf"),
        ("factor=1", "factor must be a finite number > 1"),
        ("p=1", "p must be a number in (0, 1)"),
        ("w=1.5", "w must be a number in [0, 1]"),
        ("iters=-1", "iters must be an integer >= 0, got -1"),
        ("optional=-inf", "optional must be a finite number > 0"),
    ],
)
def test_meaningless_values_are_refused_in_one_line(item, text):
    with pytest.raises(InputError) as info:
        apply_overrides(_Ranged(), parse_set_args([item]))
    assert text in str(info.value) and "\n" not in str(info.value)


def test_values_in_range_and_none_pass():
    c = apply_overrides(_Ranged(), parse_set_args(["length=1e12", "tol=0", "w=0", "iters=0",
                                                   "optional=none"]))
    assert (c.length, c.tol, c.w, c.iters, c.optional) == (1e12, 0.0, 0.0, 0, None)
