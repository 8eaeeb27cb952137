"""The registry of back-ends: a name -> (config type, default config, solve function).

Back-end modules register themselves on import. The modules that provide back-ends are named by
entry points in the group `linslam.methods` (pyproject.toml), so the core never names the
packages above it; `get_method` imports them on first use, and the CLI and the experiment runner
find every method by name without back-ends importing each other.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from linslam.config import apply_overrides
from linslam.errors import InputError
from linslam.estimate import Estimate
from linslam.graph import PoseGraph

SolveFn = Callable[[PoseGraph, Any], Estimate]

#: the entry-point group whose entries name the modules that register back-ends
ENTRY_POINT_GROUP = "linslam.methods"


def providers() -> list[str]:
    """The modules that register back-ends, from the installed entry points."""
    from importlib.metadata import entry_points

    return sorted({ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)})


@dataclass(frozen=True)
class Method:
    """A registered back-end."""

    name: str
    """The name used on the command line and in experiment configs."""
    solve: SolveFn
    """solve(graph, config) -> Estimate."""
    default_config: Callable[[], Any]
    """Factory for the method's default (frozen dataclass) config."""
    description: str
    """One line for `linslam solve --help` and reports."""

    def config(self, overrides: Mapping[str, str] | None = None) -> Any:
        """The default config with `--set` style overrides applied."""
        return apply_overrides(self.default_config(), overrides or {})


_REGISTRY: dict[str, Method] = {}
_loaded = False


def register(
    name: str, solve: SolveFn, default_config: Callable[[], Any], description: str
) -> None:
    """Register a back-end under `name` (re-registering the same name replaces it)."""
    _REGISTRY[name] = Method(name, solve, default_config, description)


def _load_providers() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True
    for module in providers():
        importlib.import_module(module)


def available_methods() -> dict[str, Method]:
    """Every registered back-end by name."""
    _load_providers()
    return dict(sorted(_REGISTRY.items()))


def get_method(name: str) -> Method:
    """The back-end registered as `name`; an `InputError` listing the names otherwise."""
    methods = available_methods()
    if name not in methods:
        raise InputError(f"unknown method {name!r}; available: " + ", ".join(methods))
    return methods[name]


def solve(graph: PoseGraph, name: str, overrides: Mapping[str, str] | None = None) -> Estimate:
    """Solve `graph` with the back-end `name` and its config with overrides."""
    method = get_method(name)
    return method.solve(graph, method.config(overrides))
