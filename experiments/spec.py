"""Experiment specification: the TOML schema, its validation and its expansion into trials.

```toml
name = "noise"                    # default: the file's stem
section = "noise"                 # report section: experiments.results.SECTIONS
description = "one line for the report"
seeds = [0, 1, 2]                 # one graph per seed for generated kinds (default [0])
timing = false                    # true: trials run serially, each in a fresh child process
optimum = false                   # default of every graph's `optimum` (see below)

[quick]                           # `linslam run CONFIG --quick`
seeds = [0]
graph_options = { n = 100 }       # merged into every generated graph's options
methods = ["linear-best"]         # keep only these method labels (base or full label)
graphs = ["manhattan"]            # keep only these graph labels (base or full label)
sweep = { noise_t = [0.05] }      # replaces these sweep lists wherever they are swept
parts = ["c1"]                    # (top level only) keep only these parts
timing = false                    # override timing (quick runs may skip the fresh processes)

[[graphs]]                        # generated: a generator kind and its options
label = "manhattan"               # default: the kind
kind = "manhattan"
n = 500
sweep = { noise_t = [0.01, 0.05] }    # cartesian over keys: "manhattan/noise_t=0.05"
optimum = true                    # also f* = best-known optimum (several LM runs; cached)

[[graphs]]                        # a real file: a bare name is read from the data directory
label = "intel"                   # default: the file's stem
file = "intel.g2o"                # ("./intel.g2o", "maps/x.g2o", "/abs/x.g2o": as given);
                                  # optimum defaults to true for files
optional = true                   # a missing file skips this graph instead of an error

[[methods]]
name = "linear"                   # a registered method
label = "linear-L"                # default: the name
set = { equation_form = "division_free" }   # the back-end's config fields, typed
sweep = { axis_length = [1, 10] } # label "linear-L/axis_length=10"

[[parts]]                         # optional sub-experiments; each may give name (required),
name = "c1"                       # description, seeds, timing, optimum, quick, graphs, methods;
                                  # what a part leaves out it takes from the top level
```

Validation happens before anything runs: an unknown key anywhere, an unknown method, generator
kind, generator option or method config field (or a value the field's type refuses), a
duplicate label, an empty or repeated seed list or a seed that is not an integer in
[0, 2**63), a graph too large for this machine's memory, a `resimulate:NAME` kind whose data set
file is missing, an empty sweep list: each an `InputError` naming the key and the file. A config
file larger than `MAX_CONFIG_BYTES` is refused before it is read. Several sweep keys expand as
a cartesian product in the order written, labelled "base/k1=v1,k2=v2" (floats as Python writes
them: 30.0, 1e-06).

The quick variant: a part's own `[parts.quick]` is merged over the top-level `[quick]` (key by
key; `graph_options` and `sweep` entry by entry). A label or sweep key it names must exist
(top level: in some part; a part's: in that part); `graph_options` may not set a key a graph
sweeps. `--quick` on a config without any quick table is an error. The variant ("quick") is part
of every trial's hash: quick trials never mix with (or reuse) full ones, even in one folder.

A trial is one (part, graph, seed, method); its id hashes its resolved description (experiment,
part, variant, timing, seed, graph label/kind/file/options/optimum, method label/name/settings),
so a results folder can be resumed and a changed spec never reuses a stale result. Rows get a
`graph.<key>` column for each generator option the config gives (swept or fixed; the generator's
own defaults are not columns) and a `set.<key>` column for each method setting.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from linslam.errors import InputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

Variant = Literal["full", "quick"]

DEFAULT_PART = "main"
"""The `part` of every trial of a config without [[parts]]."""

MAX_CONFIG_BYTES = 1 << 20
"""The largest experiment TOML read (1 MiB; the shipped configs are a few kB)."""


@dataclass(frozen=True)
class GraphSpec:
    """One input graph: a generator kind with options, or a real file."""

    label: str
    """Full label in tables (the base label plus the swept values)."""
    base: str
    """Label before the sweep."""
    kind: str | None = None
    """Generator kind (manhattan, intel, resimulate:intel, ...); None for a file."""
    file: str | None = None
    """Real graph file: a bare name in the data directory, any other path as given."""
    options: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    """Generator options (typed as the generator's fields), swept values included."""
    optimum: bool = False
    """Also compute the best-known optimum f* (default: true for files, false otherwise)."""
    optional: bool = False
    """A missing file skips the graph instead of stopping the run."""

    def describe(self) -> dict[str, Any]:
        return {"graph": self.label, "graph_base": self.base, "kind": self.kind,
                "file": self.file, "options": dict(self.options), "optimum": self.optimum}


@dataclass(frozen=True)
class MethodSpec:
    """One back-end variant."""

    label: str
    """Full label in tables (the base label plus the swept values)."""
    name: str
    """Registered method name."""
    settings: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    """Config fields to set, typed as written (swept values included)."""
    base: str = ""
    """Label before the sweep (default: label)."""

    @property
    def overrides(self) -> dict[str, str]:
        """The settings as `--set` strings, for `Method.config`."""
        return {k: as_set_string(v) for k, v in self.settings.items()}

    def describe(self) -> dict[str, Any]:
        return {"method": self.label, "method_base": self.base or self.label,
                "method_name": self.name, "settings": dict(self.settings)}


@dataclass(frozen=True)
class Trial:
    """One run: a graph (with seed) and a method variant, in a part of an experiment."""

    graph: GraphSpec
    """The input graph."""
    seed: int
    """Seed of the generated graph (0 for files)."""
    method: MethodSpec
    """The back-end variant."""
    experiment: str = ""
    """Name of the experiment."""
    part: str = DEFAULT_PART
    """Name of the part."""
    timing: bool = False
    """Run alone in a fresh child process with BLAS on one thread, peak RSS recorded."""
    variant: Variant = "full"
    """The full config or its quick variant."""

    def describe(self) -> dict[str, Any]:
        return {"experiment": self.experiment, "part": self.part, "variant": self.variant,
                "timing": self.timing, "seed": self.seed,
                **self.graph.describe(), **self.method.describe()}

    @property
    def trial_id(self) -> str:
        text = json.dumps(self.describe(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class PartSpec:
    """A sub-experiment: graphs x seeds x methods."""

    name: str
    """Name of the part (`part` column); "main" for a config without [[parts]]."""
    graphs: tuple[GraphSpec, ...]
    """Input graphs, sweeps expanded."""
    methods: tuple[MethodSpec, ...]
    """Back-end variants, sweeps expanded."""
    seeds: tuple[int, ...]
    """Seeds for generated graphs."""
    timing: bool = False
    """Trials run one at a time, each in a fresh child process (see Trial.timing)."""
    description: str = ""
    """One line for the report."""


@dataclass(frozen=True)
class ExperimentSpec:
    """A parsed, validated and expanded experiment TOML."""

    name: str
    """Experiment name."""
    parts: tuple[PartSpec, ...]
    """The sub-experiments (one, "main", without [[parts]])."""
    section: str = ""
    """Report section kind (one of `experiments.results.SECTIONS`), "" when not given."""
    description: str = ""
    """One line for the report."""
    source: str = ""
    """The TOML file it came from."""
    variant: Variant = "full"
    """"quick" when parsed with quick=True."""

    @property
    def graphs(self) -> tuple[GraphSpec, ...]:
        """Every graph of every part (first occurrence of each label per part)."""
        return tuple(g for p in self.parts for g in p.graphs)

    @property
    def methods(self) -> tuple[MethodSpec, ...]:
        """Every method variant of every part."""
        return tuple(m for p in self.parts for m in p.methods)

    @property
    def seeds(self) -> tuple[int, ...]:
        """The union of the parts' seeds, in order."""
        return tuple(dict.fromkeys(s for p in self.parts for s in p.seeds))

    def trials(self) -> list[Trial]:
        out = []
        for p in self.parts:
            for g in p.graphs:
                for seed in (p.seeds if g.kind is not None else (0,)):
                    for m in p.methods:
                        out.append(Trial(g, seed, m, self.name, p.name, p.timing, self.variant))
        return out

    def resolved(self) -> dict[str, Any]:
        """The expanded experiment as JSON-ready data (written to `spec.json`)."""
        return {
            "name": self.name, "section": self.section, "description": self.description,
            "source": self.source, "variant": self.variant,
            "parts": [{"name": p.name, "description": p.description, "seeds": list(p.seeds),
                       "timing": p.timing, "graphs": [g.describe() for g in p.graphs],
                       "methods": [m.describe() for m in p.methods]} for p in self.parts],
        }


def as_set_string(v: Any) -> str:
    """A typed TOML value as the `--set` string the config parser reads."""
    return str(v).lower() if isinstance(v, bool) else str(v)


def parse_spec(data: dict[str, Any], source: str = "", quick: bool = False,
               check: bool = True) -> ExperimentSpec:
    """Validate a TOML document into an `ExperimentSpec` (its quick variant with `quick`).

    `check` also validates method names and their config fields against the registry, and
    that the data sets `resimulate` kinds need are present (generator kinds and options are
    always checked).
    """
    from experiments._spec_parse import parse_document

    return parse_document(data, source, quick, check)


def read_config_text(path: str | Path) -> str:
    """The text of a config file: at most `MAX_CONFIG_BYTES` read, UTF-8."""
    p = Path(path)
    if not p.exists():
        raise InputError("no such file", source=str(path))
    with open(p, "rb") as fh:
        raw = fh.read(MAX_CONFIG_BYTES + 1)
    if len(raw) > MAX_CONFIG_BYTES:
        raise InputError(f"larger than {MAX_CONFIG_BYTES} bytes (1 MiB): not an experiment "
                         "config", source=str(path))
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError("not valid UTF-8", source=str(path)) from None


def load_spec(path: str | Path, quick: bool = False, check: bool = True) -> ExperimentSpec:
    """Read and validate an experiment TOML (its quick variant with `quick`)."""
    text = read_config_text(path)
    try:
        data = tomllib.loads(text)
        return parse_spec(data, str(path), quick=quick, check=check)
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"invalid TOML: {err}", source=str(path)) from None
    except RecursionError:  # the parsers recurse once per level of nesting
        raise InputError("arrays or tables nested too deeply", source=str(path)) from None
