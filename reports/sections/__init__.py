"""The catalogue of report sections: each section kind a config may name (`section = "..."`),
its builder and its title, in the order sections appear in a report of several results folders.

Adding a section kind "foo" touches this catalogue (one `CATALOGUE` entry, which also places it
in the report's order) and one builder file (its `build(ctx, title) -> Section`, in a module of
this package). Configs may name "foo" once it is also in `experiments.results.SECTIONS`, the
record schema the config is checked against (`experiments` never imports `reports`);
tests/reports/test_catalogue.py fails until the two name the same kinds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from reports.sections import knobs, ladder, real, reproduce, studies
from reports.sections.common import Context, Section

Builder = Callable[[Context, str], Section]
"""A section's builder: the rows of one results folder and the section's title -> Section."""


@dataclass(frozen=True)
class Entry:
    """One section kind of the catalogue."""

    build: Builder
    """Its builder."""
    title: str
    """Its heading in the report."""


CATALOGUE: dict[str, Entry] = {
    "reproduce": Entry(reproduce.build, "Reproducing the paper's claims"),
    "knobs": Entry(knobs.build, "Knobs of the linear back-end"),
    "ablate-thresholds": Entry(studies.generic, "Ablation: thresholds"),
    "ablate-gps-triangles": Entry(studies.gps_triangles, "Ablation: GPS triangles"),
    "noise": Entry(studies.noise, "Accuracy against noise"),
    "outliers": Entry(studies.outliers, "Outliers: policies, robust methods and outlier removal"),
    "scaling": Entry(studies.scaling, "Scaling: time and memory against poses"),
    "initialization": Entry(studies.initialization,
                            "Initialization of Levenberg-Marquardt (beyond the paper)"),
    "real": Entry(real.build, "Real data sets against their best-known optimum"),
    "ladder": Entry(ladder.build, "Attribution ladder: from the paper's method to linear-best"),
}
"""Section kind -> builder and title, in report order; any other kind (or none) is built by
`studies.generic` under the title "Experiment NAME", after every catalogued kind."""


def build_section(ctx: Context) -> Section:
    """The section of one results folder, by the kind its spec names."""
    entry = CATALOGUE.get(ctx.results.section)
    if entry is None:
        return studies.generic(ctx, f"Experiment {ctx.results.name}")
    return entry.build(ctx, entry.title)


def report_order(kind: str) -> int:
    """Where a section of this kind goes in a report of several results folders."""
    order = list(CATALOGUE)
    return order.index(kind) if kind in CATALOGUE else len(order)


__all__ = ["CATALOGUE", "Builder", "Context", "Entry", "Section", "build_section",
           "report_order"]
