"""The registry of back-ends: a name -> (config type, default config, solve function).

A provider module registers its back-ends when it is imported. `get_method(name)` imports only
the module that provides `name`: `PROVIDERS` maps method names (fnmatch patterns) to modules,
and the entry points of the group `linslam.methods` (pyproject.toml) name the installed ones;
without an installed distribution the table alone is used. So the core never imports the
packages above it, `--method linear-best` loads the linear back-end only, and
`available_methods()` (`--method list`) loads every provider.

Outlier removal (`linslam.outliers`) is one phase the registry applies before the back-end's
solve, for the methods registered with `removal=True`: their config is a `WithRemoval` pair
whose flat keys are the `outlier_*` knobs followed by the back-end's own.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import functools
import importlib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, Generic, Protocol, TypeVar

from linslam.config import apply_overrides, config_field_types, to_dict
from linslam.errors import InputError
from linslam.estimate import Estimate
from linslam.graph import PoseGraph
from linslam.outliers import OutlierOptions, VerifiedEstimator, solve_with_removal
from linslam.types import FloatArray

C = TypeVar("C")


class SolveFn(Protocol):
    """solve(graph, config, initial=None) -> Estimate.

    `initial` is a starting estimate (poses (n, 3) or an `Estimate`) for the back-ends that
    iterate from one; the others raise `InputError` when it is given."""

    def __call__(
        self, graph: PoseGraph, config: Any, initial: FloatArray | Estimate | None = None, /
    ) -> Estimate: ...


#: the entry-point group whose entries name the modules that register back-ends
ENTRY_POINT_GROUP = "linslam.methods"

#: method names (fnmatch patterns, first match wins) -> the module that registers them
PROVIDERS: tuple[tuple[str, str], ...] = (
    ("linear+lm", "baselines.gtsam_backends"),
    ("linear*", "linslam.linear.backend"),
    ("gtsam-*", "baselines.gtsam_backends"),
    ("lago*", "baselines.gtsam_backends"),
    ("fastsync", "baselines.gtsam_backends"),
    ("shonan*", "baselines.gtsam_backends"),
    ("ekf", "baselines.ekf"),
)

#: the method whose `verifier` solves the verified graph for outlier verification
VERIFIER_METHOD = "linear-best"


@functools.cache
def providers() -> list[str]:
    """The modules that register back-ends: the installed entry points, else `PROVIDERS`
    (read once per process; callers must not modify the list)."""
    from importlib.metadata import entry_points

    installed = {ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}
    return sorted(installed or {module for _, module in PROVIDERS})


def provider_of(name: str) -> str | None:
    """The module that provides the method `name` (None: no pattern matches)."""
    for pattern, module in PROVIDERS:
        if fnmatch.fnmatchcase(name, pattern):
            return module
    return None


@dataclass(frozen=True, init=False)
class WithRemoval(Generic[C]):
    """A back-end's config with the outlier-removal phase in front of it.

    Read and set by flat names: `WithRemoval(cfg, outlier_removal=True)` and
    `dataclasses.replace(pair, axis_length=3.0)` put each key in its part; `to_dict` gives the
    `outlier_*` keys first, then the back-end's (the order of the resolved configs on disk)."""

    backend: C
    """The back-end's own config."""
    removal: OutlierOptions
    """The removal phase's knobs (`outlier_removal=False`: the phase is skipped)."""

    def __init__(
        self, backend: C, removal: OutlierOptions | None = None, **flat: Any
    ) -> None:
        names = {f.name for f in dataclasses.fields(OutlierOptions)}
        mine = {k: flat.pop(k) for k in list(flat) if k in names}
        removal = removal if removal is not None else OutlierOptions()
        if mine:
            removal = dataclasses.replace(removal, **mine)
        if flat:
            backend = dataclasses.replace(backend, **flat)  # type: ignore[type-var]
        object.__setattr__(self, "backend", backend)
        object.__setattr__(self, "removal", removal)

    @property
    def flat_name(self) -> str:
        """The name `--set` errors give the config: the back-end's."""
        return type(self.backend).__name__

    def flat_field_types(self) -> dict[str, Any]:
        """Every flat key and its type, in `to_dict` order."""
        return {**config_field_types(self.removal), **config_field_types(self.backend)}

    def flat_items(self) -> Iterator[tuple[str, Any]]:
        """(flat key, value), the removal's first."""
        yield from to_dict(self.removal).items()
        yield from to_dict(self.backend).items()

    def __getattr__(self, name: str) -> Any:
        # flat reads (`config.outlier_removal`, `config.axis_length`); not for dunders, so
        # copying and pickling see a plain object
        if name.startswith("__") or name in ("backend", "removal"):
            raise AttributeError(name)
        part = self.removal if hasattr(OutlierOptions, name) else self.backend
        return getattr(part, name)


@dataclass(frozen=True)
class Method:
    """A registered back-end."""

    name: str
    """The name used on the command line and in experiment configs."""
    backend: SolveFn
    """The back-end's own solve(graph, config, initial=None) -> Estimate, no removal."""
    default_config: Callable[[], Any]
    """Factory for the method's default (frozen dataclass) config."""
    description: str
    """One line for `linslam solve --help` and reports."""
    removal: bool = False
    """Whether the method accepts the `outlier_*` knobs (the removal phase before its solve)."""
    verifier: VerifiedEstimator | None = None
    """The estimator outlier verification uses when this is `VERIFIER_METHOD`."""

    def config(self, overrides: Mapping[str, str] | None = None) -> Any:
        """The default config (with the removal knobs when the method takes them) with
        `--set` style overrides applied."""
        base = self.default_config()
        if self.removal:
            base = WithRemoval(base)
        return apply_overrides(base, overrides or {})

    def solve(
        self, graph: PoseGraph, config: Any = None, initial: FloatArray | Estimate | None = None
    ) -> Estimate:
        """Outlier removal when the config asks for it, then the back-end on the kept edges;
        `config` defaults to `self.config()`, a bare back-end config means no removal."""
        config = self.config() if config is None else config
        if self.removal and not isinstance(config, WithRemoval):
            config = WithRemoval(config)
        if not isinstance(config, WithRemoval):
            return self._backend(graph, config, initial)
        inner = config.backend
        est = solve_with_removal(
            graph, config.removal, lambda g: self._backend(g, inner, initial),
            verification_estimator() if _verifies(config.removal) else None,
        )
        diagnostics = est.diagnostics
        if "preset" in diagnostics and config.removal != OutlierOptions():
            # a preset is named for the default removal knobs only (`preset_name`)
            diagnostics = {**diagnostics, "preset": "custom"}
        return dataclasses.replace(est, config=to_dict(config), diagnostics=diagnostics)

    def _backend(self, graph: PoseGraph, config: Any, initial: Any) -> Estimate:
        # two arguments when there is no start: solve functions registered as (graph, config)
        if initial is None:
            return self.backend(graph, config)
        return self.backend(graph, config, initial)


def named(solve: Callable[..., Estimate], name: str) -> SolveFn:
    """`solve` recording `name` as the method (one solver serves several registered names)."""
    return functools.partial(solve, method=name)


def _verifies(removal: OutlierOptions) -> bool:
    return removal.outlier_removal and removal.outlier_unsupported == "verify"


_REGISTRY: dict[str, Method] = {}
_loaded: set[str] = set()


def register(
    name: str,
    solve: SolveFn | Callable[[PoseGraph, Any], Estimate],
    default_config: Callable[[], Any],
    description: str,
    *,
    removal: bool = False,
    verifier: VerifiedEstimator | None = None,
) -> None:
    """Register a back-end under `name` (re-registering the same name replaces it)."""
    _REGISTRY[name] = Method(
        name, solve, default_config, description, removal, verifier  # type: ignore[arg-type]
    )


def _load(module: str) -> None:
    if module not in _loaded:
        _loaded.add(module)
        importlib.import_module(module)


def available_methods() -> dict[str, Method]:
    """Every registered back-end by name (every provider loaded)."""
    for module in providers():
        _load(module)
    return dict(sorted(_REGISTRY.items()))


def get_method(name: str) -> Method:
    """The back-end registered as `name`, loading only its provider when the name is known;
    an `InputError` listing the names otherwise."""
    if name not in _REGISTRY:
        module = provider_of(name)
        if module is not None:
            _load(module)
    if name in _REGISTRY:
        return _REGISTRY[name]
    methods = available_methods()
    if name not in methods:
        raise InputError(f"unknown method {name!r}; available: " + ", ".join(methods))
    return methods[name]


def verification_estimator() -> VerifiedEstimator:
    """The estimator of the verified graph that outlier verification tests against
    (`VERIFIER_METHOD`'s, `linear-best` up to its Gauss-Newton step)."""
    verifier = get_method(VERIFIER_METHOD).verifier
    if verifier is None:
        raise InputError(f"{VERIFIER_METHOD} registers no verification estimator")
    return verifier


def solve(graph: PoseGraph, name: str, overrides: Mapping[str, str] | None = None) -> Estimate:
    """Solve `graph` with the back-end `name` and its config with overrides."""
    method = get_method(name)
    return method.solve(graph, method.config(overrides))
