"""Frozen-dataclass configs: `--set key=value` overrides, and their JSON form.

Every back-end's config is a frozen dataclass whose fields carry a docstring. Overrides given as
strings are parsed by the field's annotated type (bool, int, float, str, `Literal[...]`, or an
optional of those) and checked against `Literal` choices, so a typo is an `InputError` naming
the key and the allowed values.

A config whose fields are grouped (option groups, a back-end config paired with the outlier
knobs) is still read and set by flat keys: it provides `flat_field_types()` (flat key -> type,
in order), `flat_items()` ((flat key, value) in that order), optionally `flat_name`, and a
constructor that takes flat keyword arguments, so `dataclasses.replace(config, key=value)`
lands each key in its group.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from typing import Any, Literal, TypeVar, Union, get_args, get_origin

from linslam.errors import InputError

C = TypeVar("C")

_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off"}


def _parse(text: str, tp: Any, key: str) -> Any:
    origin = get_origin(tp)
    if origin is Union or (origin is not None and str(origin) == "<class 'types.UnionType'>"):
        args = [a for a in get_args(tp) if a is not type(None)]
        if text.strip().lower() in {"none", "null", ""} and len(args) < len(get_args(tp)):
            return None
        errors = []
        for a in args:
            try:
                return _parse(text, a, key)
            except InputError as err:
                errors.append(str(err))
        raise InputError(f"--set {key}={text}: " + "; ".join(errors))
    if origin is Literal:
        choices = get_args(tp)
        for c in choices:
            if str(c) == text:
                return c
        raise InputError(
            f"--set {key}={text}: expected one of " + ", ".join(str(c) for c in choices)
        )
    if tp is bool:
        low = text.strip().lower()
        if low in _TRUE:
            return True
        if low in _FALSE:
            return False
        raise InputError(f"--set {key}={text}: expected true or false")
    if tp is int:
        try:
            return int(text)
        except ValueError:
            raise InputError(f"--set {key}={text}: expected an integer") from None
    if tp is float:
        try:
            value = float(text)
        except ValueError:
            raise InputError(f"--set {key}={text}: expected a number") from None
        if math.isnan(value):
            raise InputError(f"--set {key}={text}: NaN is not allowed")
        return value
    if tp is str:
        return text
    raise InputError(f"--set {key}: field of type {tp} cannot be set from the command line")


_FIELD_TYPES: dict[type, dict[str, Any]] = {}


def field_types(config_type: type) -> dict[str, Any]:
    """Resolved type annotations of a dataclass's fields, resolved once per type (a sweep asks
    for them once per variant; callers must not modify the dict)."""
    types = _FIELD_TYPES.get(config_type)
    if types is None:
        hints = typing.get_type_hints(config_type)
        types = {f.name: hints[f.name] for f in dataclasses.fields(config_type) if f.init}
        _FIELD_TYPES[config_type] = types
    return types


def config_field_types(config: Any) -> dict[str, Any]:
    """The `--set` keys of a config instance and their types: its fields, or for a grouped
    config its flat keys (module docstring)."""
    flat = getattr(config, "flat_field_types", None)
    return flat() if flat is not None else field_types(type(config))


def apply_overrides(config: C, overrides: Mapping[str, str]) -> C:
    """A copy of `config` with string overrides parsed by each field's type."""
    if not overrides:
        return config
    types = config_field_types(config)
    changes: dict[str, Any] = {}
    name = getattr(config, "flat_name", type(config).__name__)
    for key, text in overrides.items():
        if key not in types:
            raise InputError(
                f"--set {key}: {name} has no field {key!r}; fields: "
                + ", ".join(sorted(types))
            )
        changes[key] = _parse(text, types[key], key)
    try:
        return dataclasses.replace(config, **changes)  # type: ignore[type-var]
    except (ValueError, TypeError) as err:
        raise InputError(f"--set: {err}") from None


def parse_set_args(items: list[str] | None) -> dict[str, str]:
    """`["a=1", "b=x"]` -> {"a": "1", "b": "x"}; a malformed item is an `InputError`."""
    out: dict[str, str] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise InputError(f"--set {item!r}: expected key=value")
        out[key.strip()] = value.strip()
    return out


def to_dict(config: Any) -> dict[str, Any]:
    """The config as a JSON-serialisable dict (nested dataclasses included; a grouped config
    by its flat keys)."""
    flat = getattr(config, "flat_items", None)
    if flat is not None and not isinstance(config, type):
        return {key: _jsonable(value) for key, value in flat()}
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        return {f.name: _jsonable(getattr(config, f.name)) for f in dataclasses.fields(config)}
    return dict(config)


def _jsonable(v: Any) -> Any:
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return to_dict(v)
    if isinstance(v, (tuple, list)):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (str, int, float, bool)) or v is None:
        return v
    if hasattr(v, "item"):
        return v.item()
    return str(v)


def check_fields(
    config: Any,
    *,
    positive: tuple[str, ...] = (),
    non_negative: tuple[str, ...] = (),
    above_one: tuple[str, ...] = (),
    open_unit: tuple[str, ...] = (),
    closed_unit: tuple[str, ...] = (),
    counts: tuple[str, ...] = (),
) -> None:
    """Refuse values a config field cannot mean anything with (for `__post_init__`).

    Each tuple names fields that must be: finite and > 0 (`positive`), finite and >= 0
    (`non_negative`), finite and > 1 (`above_one`), in (0, 1) (`open_unit`), in [0, 1]
    (`closed_unit`), or integers >= 0 (`counts`). A name the config does not have and a field
    set to None are skipped. Raises `ValueError("FIELD must be ..., got VALUE")`, which
    `apply_overrides` turns into a one-line `InputError`.
    """
    rules: list[tuple[tuple[str, ...], str, Any]] = [
        (positive, "a finite number > 0", lambda v: v > 0),
        (non_negative, "a finite number >= 0", lambda v: v >= 0),
        (above_one, "a finite number > 1", lambda v: v > 1),
        (open_unit, "a number in (0, 1)", lambda v: 0 < v < 1),
        (closed_unit, "a number in [0, 1]", lambda v: 0 <= v <= 1),
    ]
    for names, what, ok in rules:
        for name in names:
            value = getattr(config, name, None)
            if value is None:
                continue
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (number and math.isfinite(value) and ok(value)):
                raise ValueError(f"{name} must be {what}, got {value!r}")
    for name in counts:
        value = getattr(config, name, None)
        if value is None:
            continue
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
            raise ValueError(f"{name} must be an integer >= 0, got {value!r}")
