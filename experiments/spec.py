"""Experiment specification: the TOML schema and its expansion into trials.

```toml
name = "small"
seeds = [0, 1, 2]                 # one graph per seed for generated kinds

[[graphs]]                        # generated: any `linslam generate` kind and its options
label = "manhattan-500"
kind = "manhattan"
n = 500
noise_t = 0.05

[[graphs]]                        # a real file, read from LINSLAM_DATA (or an absolute path)
label = "intel"
file = "intel.g2o"                # accuracy against the GTSAM LM optimum

[[methods]]
name = "linear-paper"
[[methods]]
name = "linear"
label = "linear-L10"
set = { axis_length = 10 }        # the back-end's config fields, as `--set`
```

A trial is one (graph, seed, method); its id is a hash of its resolved description, so a
results folder can be resumed and a changed spec never reuses a stale result.
"""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from linslam.errors import InputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


@dataclass(frozen=True)
class GraphSpec:
    """One input graph: a generator kind with options, or a real file."""

    label: str
    """Name of the graph in tables."""
    kind: str | None = None
    """Generator kind (manhattan, intel, resimulate:intel, ...); None for a file."""
    file: str | None = None
    """Real graph file, relative to the data directory or absolute."""
    options: dict[str, Any] = field(default_factory=dict)
    """Generator options (n, noise_t, noise_r, gps_every, gps_sigma, outliers, ...)."""


@dataclass(frozen=True)
class MethodSpec:
    """One back-end variant."""

    label: str
    """Name of the variant in tables."""
    name: str
    """Registered method name."""
    overrides: dict[str, str] = field(default_factory=dict)
    """Config fields to set, as `--set` strings."""


@dataclass(frozen=True)
class Trial:
    """One run: a graph (with seed) and a method variant."""

    graph: GraphSpec
    """The input graph."""
    seed: int
    """Seed of the generated graph (0 for files)."""
    method: MethodSpec
    """The back-end variant."""

    def describe(self) -> dict[str, Any]:
        return {
            "graph": self.graph.label, "kind": self.graph.kind, "file": self.graph.file,
            "options": self.graph.options, "seed": self.seed, "method": self.method.label,
            "method_name": self.method.name, "overrides": self.method.overrides,
        }

    @property
    def trial_id(self) -> str:
        text = json.dumps(self.describe(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class ExperimentSpec:
    """A parsed experiment TOML."""

    name: str
    """Experiment name."""
    graphs: tuple[GraphSpec, ...]
    """Input graphs."""
    methods: tuple[MethodSpec, ...]
    """Back-end variants."""
    seeds: tuple[int, ...]
    """Seeds for generated graphs."""
    source: str = ""
    """The TOML file it came from."""

    def trials(self) -> list[Trial]:
        out = []
        for g in self.graphs:
            for seed in (self.seeds if g.kind is not None else (0,)):
                for m in self.methods:
                    out.append(Trial(g, seed, m))
        return out


def _str_dict(d: Any, where: str, source: str) -> dict[str, str]:
    if not isinstance(d, dict):
        raise InputError(f"{where}: expected a table", source=source)
    return {str(k): (str(v).lower() if isinstance(v, bool) else str(v)) for k, v in d.items()}


def parse_spec(data: dict[str, Any], source: str = "") -> ExperimentSpec:
    """Validate a TOML document into an `ExperimentSpec`."""
    graphs = []
    for k, g in enumerate(data.get("graphs", [])):
        if not isinstance(g, dict):
            raise InputError(f"graphs[{k}]: expected a table", source=source)
        g = dict(g)
        kind, file = g.pop("kind", None), g.pop("file", None)
        if (kind is None) == (file is None):
            raise InputError(f"graphs[{k}]: give exactly one of kind or file", source=source)
        label = str(g.pop("label", kind or Path(str(file)).stem))
        graphs.append(GraphSpec(label, kind, file, g))
    methods = []
    for k, m in enumerate(data.get("methods", [])):
        if not isinstance(m, dict) or "name" not in m:
            raise InputError(f"methods[{k}]: expected a table with a name", source=source)
        overrides = _str_dict(m.get("set", {}), f"methods[{k}].set", source)
        methods.append(MethodSpec(str(m.get("label", m["name"])), str(m["name"]), overrides))
    if not graphs or not methods:
        raise InputError("an experiment needs at least one [[graphs]] and one [[methods]]",
                         source=source)
    labels = [m.label for m in methods]
    if len(set(labels)) != len(labels):
        raise InputError("method labels must be unique (give each variant a label)", source=source)
    seeds = data.get("seeds", [0])
    if not isinstance(seeds, list) or not all(isinstance(s, int) for s in seeds):
        raise InputError("seeds: expected a list of integers", source=source)
    return ExperimentSpec(str(data.get("name", Path(source).stem)), tuple(graphs), tuple(methods),
                          tuple(seeds), source)


def load_spec(path: str | Path) -> ExperimentSpec:
    """Read and validate an experiment TOML."""
    p = Path(path)
    if not p.exists():
        raise InputError("no such file", source=str(path))
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise InputError("not valid UTF-8", source=str(path)) from None
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"invalid TOML: {err}", source=str(path)) from None
    return parse_spec(data, str(path))
