"""The parser behind `experiments.spec.parse_spec`: checks every key of the TOML document,
expands sweeps, applies the quick variant. See `experiments.spec` for the format."""

from __future__ import annotations

import dataclasses
import itertools
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from experiments.results import SECTIONS
from experiments.spec import (
    DEFAULT_PART,
    ExperimentSpec,
    GraphSpec,
    MethodSpec,
    PartSpec,
    as_set_string,
)
from linslam.errors import InputError

_COMMON_KEYS = {"description", "seeds", "timing", "optimum", "quick", "graphs", "methods"}
TOP_KEYS = frozenset(_COMMON_KEYS | {"name", "section", "parts"})
PART_KEYS = frozenset(_COMMON_KEYS | {"name"})
QUICK_KEYS = frozenset({"seeds", "graph_options", "methods", "graphs", "sweep", "timing"})
GRAPH_KEYS = frozenset({"label", "kind", "file", "optimum", "optional", "sweep"})
FILE_GRAPH_KEYS = frozenset({"label", "file", "optimum", "optional"})
METHOD_KEYS = frozenset({"name", "label", "set", "sweep"})
SEED_LIMIT = 2**63
"""Seeds are integers in [0, SEED_LIMIT): numpy's SeedSequence takes no negative entropy, and
the results table stores the seed as a 64-bit integer."""


def _fmt_value(v: Any) -> str:
    return as_set_string(v) if not isinstance(v, float) else repr(v)


class _Ctx:
    """Where we are in the document, for messages."""

    def __init__(self, source: str):
        self.source = source

    def error(self, where: str, message: str) -> InputError:
        return InputError(f"{where}: {message}" if where else message, source=self.source)

    def check_keys(self, table: Any, known: Iterable[str], where: str) -> dict[str, Any]:
        if not isinstance(table, dict):
            raise self.error(where, "expected a table")
        unknown = [k for k in table if k not in known]
        if unknown:
            raise self.error(where, f"unknown key {unknown[0]!r}; known: "
                             + ", ".join(sorted(known)))
        return table

    def table(self, value: Any, where: str) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.error(where, "expected a table")
        return value

    def tables(self, value: Any, where: str) -> list[dict[str, Any]]:
        if not isinstance(value, list) or not value:
            raise self.error(where, "expected a non-empty array of tables")
        for k, t in enumerate(value):
            self.table(t, f"{where}[{k}]")
        return value

    def labels(self, value: Any, where: str) -> list[str]:
        if not isinstance(value, list) or not value or not all(isinstance(x, str) for x in value):
            raise self.error(where, "expected a non-empty list of labels")
        return value

    def seeds(self, value: Any, where: str) -> tuple[int, ...]:
        if not isinstance(value, list) or not all(
            isinstance(s, int) and not isinstance(s, bool) for s in value
        ):
            raise self.error(where, "expected a list of integers")
        if not value:
            raise self.error(where, "empty seed list (give at least one seed)")
        bad = next((s for s in value if not 0 <= s < SEED_LIMIT), None)
        if bad is not None:
            raise self.error(where, f"seed {bad} is not an integer in [0, 2**63)")
        if len(set(value)) != len(value):
            raise self.error(where, f"repeated seed in {value}")
        return tuple(value)

    def flag(self, value: Any, where: str) -> bool:
        if not isinstance(value, bool):
            raise self.error(where, f"expected true or false, got {value!r}")
        return value

    def text(self, value: Any, where: str) -> str:
        if not isinstance(value, str) or not value.strip():
            raise self.error(where, "expected a non-empty string")
        return value

    def sweep(self, value: Any, where: str) -> dict[str, list[Any]]:
        table = self.table(value, where)
        for key, values in table.items():
            if not isinstance(values, list) or not values:
                raise self.error(f"{where}.{key}", "expected a non-empty list of values")
            if len({json.dumps(v, sort_keys=True) for v in values}) != len(values):
                raise self.error(f"{where}.{key}", f"repeated value in {values}")
        return table


def _expand(base: str, fixed: dict[str, Any], sweep: dict[str, list[Any]]
            ) -> list[tuple[str, dict[str, Any]]]:
    """(label, values) for each point of the cartesian product of the sweep lists."""
    if not sweep:
        return [(base, dict(fixed))]
    keys = list(sweep)
    out = []
    for combo in itertools.product(*(sweep[k] for k in keys)):
        point = dict(zip(keys, combo, strict=True))
        label = base + "/" + ",".join(f"{k}={_fmt_value(v)}" for k, v in point.items())
        out.append((label, {**fixed, **point}))
    return out


def _unique(labels: list[str], what: str, ctx: _Ctx, where: str) -> None:
    seen: set[str] = set()
    for label in labels:
        if label in seen:
            raise ctx.error(where, f"duplicate {what} label {label!r} (give each a label)")
        seen.add(label)


# ---------------------------------------------------------------- quick variant


def _merge_quick(top: dict[str, Any], part: dict[str, Any]) -> dict[str, Any]:
    """The part's quick table over the top level's (tables merged key by key)."""
    out = dict(top)
    for key, value in part.items():
        if key in ("graph_options", "sweep") and key in out:
            out[key] = {**out[key], **value}
        else:
            out[key] = value
    return out


def _filtered(items: tuple[Any, ...], wanted: list[str] | None) -> tuple[Any, ...]:
    """The graphs or methods whose base or full label is wanted (all without a filter)."""
    if wanted is None:
        return items
    return tuple(x for x in items if x.base in wanted or x.label in wanted)


def _missing_label(wanted: list[str], items: Iterable[Any]) -> str | None:
    known = {x.base for x in items} | {x.label for x in items}
    return next((w for w in wanted if w not in known), None)


# ---------------------------------------------------------------- graphs and methods


def _generator_fields() -> frozenset[str]:
    from datasets.generate import GenerateConfig

    return frozenset(f.name for f in dataclasses.fields(GenerateConfig)) - {"kind", "seed"}


def _check_generator(kind: str, options: dict[str, Any], ctx: _Ctx, where: str) -> dict[str, Any]:
    """The options typed as the generator's fields (the generator validates them, and that
    the graph fits in this machine's memory)."""
    from datasets.generate import GenerateConfig, check_memory
    from linslam.config import apply_overrides

    try:
        config = apply_overrides(GenerateConfig(kind=kind),  # type: ignore[arg-type]
                                 {k: as_set_string(v) for k, v in options.items()})
        check_memory(config)
    except InputError as err:
        raise ctx.error(where, err.message) from None
    return {k: getattr(config, k) for k in options}


def _check_real_data(kind: str, options: dict[str, Any], ctx: _Ctx, where: str) -> None:
    """A `resimulate:NAME` kind needs data set NAME's file (in `data_dir` or the data
    directory); every trial of it would fail without."""
    if not kind.startswith("resimulate:"):
        return
    from datasets.registry import path

    try:
        path(kind.split(":", 1)[1], options.get("data_dir"))
    except InputError as err:
        raise ctx.error(f"{where}.kind", err.message) from None


def _graph_label(g: dict[str, Any]) -> str:
    if "label" in g:
        return str(g["label"])
    return str(g["kind"]) if "kind" in g else Path(str(g.get("file", ""))).stem


def _parse_graphs(tables: list[dict[str, Any]], quick: dict[str, Any] | None, optimum: bool | None,
                  check: bool, ctx: _Ctx, where: str) -> list[GraphSpec]:
    fields = _generator_fields()
    out: list[GraphSpec] = []
    for k, g in enumerate(tables):
        at = f"{where}[{k}]"
        if ("kind" in g) == ("file" in g):
            raise ctx.error(at, "give exactly one of kind or file")
        if "seed" in g:
            raise ctx.error(at, "unknown key 'seed' (seeds are set by `seeds`)")
        base = ctx.text(_graph_label(g), f"{at}.label")
        opt_default = optimum if optimum is not None else "file" in g
        graph_optimum = ctx.flag(g.get("optimum", opt_default), f"{at}.optimum")
        optional = ctx.flag(g.get("optional", False), f"{at}.optional")
        if "file" in g:
            ctx.check_keys(g, FILE_GRAPH_KEYS, at)
            out.append(GraphSpec(base, base, None, ctx.text(g["file"], f"{at}.file"),
                                 {}, graph_optimum, optional))
            continue
        if "optional" in g:
            raise ctx.error(at, "unknown key 'optional' (only for file graphs)")
        ctx.check_keys(g, GRAPH_KEYS | fields, at)
        kind = ctx.text(g["kind"], f"{at}.kind")
        sweep = ctx.sweep(g.get("sweep", {}), f"{at}.sweep")
        fixed = {key: v for key, v in g.items() if key not in GRAPH_KEYS}
        for key in sweep:
            if key not in fields:
                raise ctx.error(f"{at}.sweep", f"unknown generator option {key!r}; known: "
                                + ", ".join(sorted(fields)))
            if key in fixed:
                raise ctx.error(f"{at}.sweep", f"{key!r} is both set and swept")
        if quick is not None:
            for key, value in quick.get("graph_options", {}).items():
                if key in sweep:
                    raise ctx.error(f"{at}.sweep", f"quick.graph_options sets {key!r}, which "
                                    "this graph sweeps (use quick.sweep)")
                fixed[key] = value
            sweep = {key: quick["sweep"].get(key, v) for key, v in sweep.items()} \
                if "sweep" in quick else sweep
        for label, options in _expand(base, fixed, sweep):
            typed = _check_generator(kind, options, ctx, at)
            if check:
                _check_real_data(kind, typed, ctx, at)
            out.append(GraphSpec(label, base, kind, None, typed, graph_optimum))
    _unique([_graph_label(g) for g in tables], "graph", ctx, where)
    _unique([g.label for g in out], "graph", ctx, where)
    return out


def _check_method(name: str, settings: dict[str, Any], ctx: _Ctx, where: str) -> None:
    from linslam.methods import available_methods

    methods = available_methods()
    if name not in methods:
        raise ctx.error(where, f"unknown method {name!r}; available: " + ", ".join(methods))
    try:
        methods[name].config({k: as_set_string(v) for k, v in settings.items()})
    except InputError as err:
        raise ctx.error(where, err.message) from None


def _parse_methods(tables: list[dict[str, Any]], quick: dict[str, Any] | None, check: bool,
                   ctx: _Ctx, where: str) -> list[MethodSpec]:
    out: list[MethodSpec] = []
    for k, m in enumerate(tables):
        at = f"{where}[{k}]"
        ctx.check_keys(m, METHOD_KEYS, at)
        if "name" not in m:
            raise ctx.error(at, "a method needs a name")
        name = ctx.text(m["name"], f"{at}.name")
        base = ctx.text(m.get("label", name), f"{at}.label")
        fixed = dict(ctx.table(m.get("set", {}), f"{at}.set"))
        sweep = ctx.sweep(m.get("sweep", {}), f"{at}.sweep")
        for key in sweep:
            if key in fixed:
                raise ctx.error(f"{at}.sweep", f"{key!r} is both set and swept")
        if quick is not None and "sweep" in quick:
            sweep = {key: quick["sweep"].get(key, v) for key, v in sweep.items()}
        for label, settings in _expand(base, fixed, sweep):
            if check:
                _check_method(name, settings, ctx, at)
            out.append(MethodSpec(label, name, settings, base))
    _unique([str(m.get("label", m["name"])) for m in tables], "method", ctx, where)
    _unique([m.label for m in out], "method", ctx, where)
    return out


# ---------------------------------------------------------------- the document


def _check_quick(table: Any, ctx: _Ctx, where: str, top: bool) -> dict[str, Any]:
    quick = dict(ctx.check_keys(table, QUICK_KEYS | ({"parts"} if top else set()), where))
    if "seeds" in quick:
        ctx.seeds(quick["seeds"], f"{where}.seeds")
    for key in ("methods", "graphs", "parts"):
        if key in quick:
            ctx.labels(quick[key], f"{where}.{key}")
    if "graph_options" in quick:
        options = ctx.table(quick["graph_options"], f"{where}.graph_options")
        ctx.check_keys(options, _generator_fields(), f"{where}.graph_options")
    if "sweep" in quick:
        ctx.sweep(quick["sweep"], f"{where}.sweep")
    if "timing" in quick:
        ctx.flag(quick["timing"], f"{where}.timing")
    return quick


def _swept_keys(tables: list[dict[str, Any]]) -> set[str]:
    return {k for t in tables for k in (t.get("sweep") or {})}


def _parse_part(data: dict[str, Any], top: dict[str, Any], quick: dict[str, Any] | None,
                check: bool, ctx: _Ctx, where: str) -> PartSpec:
    """A part from its table (or the top level), with the quick options applied (no filters)."""
    is_top = data is top
    merged = {k: top[k] for k in _COMMON_KEYS - {"quick", "description"} if k in top}
    merged.update({k: v for k, v in data.items() if k in _COMMON_KEYS})
    if "graphs" not in merged or "methods" not in merged:
        raise ctx.error(where, "an experiment needs at least one [[graphs]] and one [[methods]]")
    graphs = ctx.tables(merged["graphs"], f"{where}.graphs".lstrip("."))
    methods = ctx.tables(merged["methods"], f"{where}.methods".lstrip("."))
    seeds = ctx.seeds(merged.get("seeds", [0]), f"{where}.seeds".lstrip("."))
    if quick is not None and "seeds" in quick:
        seeds = tuple(quick["seeds"])
    timing = ctx.flag(merged.get("timing", False), f"{where}.timing".lstrip("."))
    if quick is not None and "timing" in quick:  # a quick variant may run in-process
        timing = bool(quick["timing"])
    optimum = ctx.flag(merged["optimum"], f"{where}.optimum".lstrip(".")) \
        if "optimum" in merged else None
    return PartSpec(
        DEFAULT_PART if is_top else str(data["name"]),
        tuple(_parse_graphs(graphs, quick, optimum, check, ctx,
                            f"{where}.graphs".lstrip("."))),
        tuple(_parse_methods(methods, quick, check, ctx, f"{where}.methods".lstrip("."))),
        seeds, timing, "" if is_top else str(data.get("description", "")),
    )


def _apply_filters(part: PartSpec, quick: dict[str, Any]) -> PartSpec:
    graphs = _filtered(part.graphs, quick.get("graphs"))
    methods = _filtered(part.methods, quick.get("methods"))
    return dataclasses.replace(part, graphs=graphs, methods=methods)


def parse_document(data: dict[str, Any], source: str, quick: bool, check: bool
                   ) -> ExperimentSpec:
    """Validate a TOML document into an `ExperimentSpec` (its quick variant with `quick`).

    `check` also validates method names and their config fields against the registry, and
    that the data sets `resimulate` kinds need are present (generator kinds and options are
    always checked).
    """
    ctx = _Ctx(source or "<config>")
    ctx.check_keys(data, TOP_KEYS, "top level")
    name = ctx.text(data.get("name", Path(source).stem or "experiment"), "name")
    section = str(data.get("section", ""))
    if section and section not in SECTIONS:
        raise ctx.error("section", f"unknown section {section!r}; known: " + ", ".join(SECTIONS))
    for key in ("description",):
        if key in data and not isinstance(data[key], str):
            raise ctx.error(key, "expected a string")
    top_quick = _check_quick(data["quick"], ctx, "quick", True) if "quick" in data else {}
    if "parts" in data:
        tables = ctx.tables(data["parts"], "parts")
        for k, p in enumerate(tables):
            ctx.check_keys(p, PART_KEYS, f"parts[{k}]")
            if "name" not in p:
                raise ctx.error(f"parts[{k}]", "a part needs a name")
            ctx.text(p["name"], f"parts[{k}].name")
            if "description" in p and not isinstance(p["description"], str):
                raise ctx.error(f"parts[{k}].description", "expected a string")
        names = [str(p["name"]) for p in tables]
        _unique(names, "part", ctx, "parts")
        part_quick = [_check_quick(p["quick"], ctx, f"parts[{k}].quick", False)
                      if "quick" in p else {} for k, p in enumerate(tables)]
        wheres = [f"parts[{k}]" for k in range(len(tables))]
    else:
        if "parts" in top_quick:
            raise ctx.error("quick.parts", "this config has no [[parts]]")
        tables, part_quick, wheres = [data], [{}], [""]
    if quick and "quick" not in data and not any(part_quick):
        raise ctx.error("quick", "--quick: this config has no [quick] table")
    quicks = [_merge_quick(top_quick, pq) if quick else None for pq in part_quick]
    parts = [_parse_part(t, data, q, check, ctx, w)
             for t, q, w in zip(tables, quicks, wheres, strict=True)]
    if quick:
        parts = _quick_parts(parts, tables, data, top_quick, part_quick, quicks, ctx, wheres)
    return ExperimentSpec(name, tuple(parts), section, str(data.get("description", "")),
                          source, "quick" if quick else "full")


def _quick_parts(parts: list[PartSpec], tables: list[dict[str, Any]], top: dict[str, Any],
                 top_quick: dict[str, Any],
                 part_quick: list[dict[str, Any]], quicks: list[Any], ctx: _Ctx,
                 wheres: list[str]) -> list[PartSpec]:
    """Check that every label and sweep key the quick tables name exists; apply the filters."""
    if "parts" in top_quick:
        names = [p.name for p in parts]
        missing = [n for n in top_quick["parts"] if n not in names]
        if missing:
            raise ctx.error("quick.parts", f"no part named {missing[0]!r}")
    everything_g = [g for p in parts for g in p.graphs]
    everything_m = [m for p in parts for m in p.methods]
    raw = [(t.get("graphs") or top.get("graphs") or [], t.get("methods") or top.get("methods")
            or []) for t in tables]
    every: tuple[tuple[str, list[Any]], ...] = (("graphs", everything_g),
                                                 ("methods", everything_m))
    for key, items in every:
        bad = _missing_label(top_quick.get(key, []), items)
        if bad is not None:
            raise ctx.error(f"quick.{key}", f"no {key[:-1]} labelled {bad!r}")
    swept_all = set().union(*(_swept_keys(g) | _swept_keys(m) for g, m in raw))
    for key in top_quick.get("sweep", {}):
        if key not in swept_all:
            raise ctx.error("quick.sweep", f"{key!r} is not swept anywhere")
    out = []
    for part, pq, q, where, (g_raw, m_raw) in zip(parts, part_quick, quicks, wheres, raw,
                                                  strict=True):
        own: tuple[tuple[str, tuple[Any, ...]], ...] = (("graphs", part.graphs),
                                                        ("methods", part.methods))
        for key, part_items in own:
            bad = _missing_label(pq.get(key, []), part_items)
            if bad is not None:
                raise ctx.error(f"{where}.quick.{key}", f"no {key[:-1]} labelled {bad!r}")
        for key in pq.get("sweep", {}):
            if key not in _swept_keys(g_raw) | _swept_keys(m_raw):
                raise ctx.error(f"{where}.quick.sweep", f"{key!r} is not swept in this part")
        if "parts" in top_quick and part.name not in top_quick["parts"]:
            continue
        filtered = _apply_filters(part, q)
        if not filtered.graphs or not filtered.methods:
            raise ctx.error(f"{where}.quick".lstrip("."),
                            f"leaves part {part.name!r} without graphs or methods (give the "
                            "part its own quick.graphs / quick.methods)")
        out.append(filtered)
    return out
