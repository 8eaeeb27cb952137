"""`--set` overrides are parsed by the config field's type."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import pytest

from linslam.config import apply_overrides, parse_set_args, to_dict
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
