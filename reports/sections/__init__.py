"""Report sections, one builder per section kind a config names (`section = "..."`)."""

from __future__ import annotations

from collections.abc import Callable

from reports.sections import knobs, reproduce, studies
from reports.sections.common import Context, Section

BUILDERS: dict[str, Callable[[Context], Section]] = {
    "reproduce": reproduce.build,
    "knobs": knobs.build,
    "noise": studies.noise,
    "outliers": studies.outliers,
    "scaling": studies.scaling,
    "initialization": studies.initialization,
    "real": studies.real,
    "ablate-gps-triangles": studies.gps_triangles,
    "ablate-thresholds": studies.generic,
}
"""Section kind -> builder; any other kind (or none) gets `studies.generic`."""


def build_section(ctx: Context) -> Section:
    return BUILDERS.get(ctx.results.section, studies.generic)(ctx)


__all__ = ["BUILDERS", "Context", "Section", "build_section"]
