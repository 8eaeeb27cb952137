"""The benchmark's contract: named figures with a unit and a direction, metadata, comparison.

A benchmark result is a JSON object `{"meta": {...}, "metrics": {KEY: {"value", "unit",
"better"}}}`. Keys are stable dotted names, `GRAPH.CONTENDER.FIGURE` (`city10000.linear_best.
first_s`, the headline: the first call in a fresh process after a warm-up on another graph;
`city10000.linear_best.total_s`, the repeat median in one process; `city10000.linear_best.
f_ratio`), `GRAPH.reference.FIGURE` for the physical reference
(the paper preset's equation build plus one CHOLMOD factorization: `first_s`, `first_build_s`,
`first_factor_s`, its first call in a fresh process measured like the contenders'; `total_s`,
`build_s`, `factor_s`, its repeat medians), `GRAPH.ratio.NAME` for the ratios of the first
calls (`city10000.ratio.gtsam_lm_over_linear_best`; `city10000.ratio.
linear_paper_over_reference`, linear-paper's first call over the reference's, the headline
against the reference) or `GRAPH.ratio_repeat.NAME` for the ratios of the repeat medians of
contenders (and the reference) run in the same process. On the graphs that are files,
`city10000.linear_best.cli_total_s` is linear-best's `linslam solve --json` `total_s` (new
processes, a median), and `city10000.ratio.linear_best_cli_over_repeat` (`CLI_RATIO`) that over
its repeat median in one process, a ratio of the two medians. `unit` is "s", "MB", "m", "ratio"
or "count"; `better` is "lower", "higher" or "none".

`compare(current, baseline, tolerance)` lists the gated figures (`gated`: unit "ratio", the
first-call ratios, the command line's over the repeat median, and f/f*, machine-independent
figures; not the `ratio_repeat` ones, which
measure caches a user solving a graph once never has) that are worse than the baseline's by
more than `tolerance` (relative, in the figure's `better` direction); a key missing from either
side (a figure newer than the baseline) is not compared. Times in seconds are not
compared by default: they depend on the machine and its load. A result's `meta` (where it ran) is
`experiments.environment.bench_metadata`'s.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

Unit = Literal["s", "MB", "m", "ratio", "count"]
Better = Literal["lower", "higher", "none"]

#: relative regression of a ratio that `compare` reports
TOLERANCE = 0.20


@dataclass(frozen=True)
class Metric:
    """One named figure of a benchmark run."""

    value: float
    """The figure (a median over the repeats for times)."""
    unit: Unit
    """Its unit."""
    better: Better
    """Which direction is an improvement."""

    def as_json(self) -> dict[str, Any]:
        return {"value": self.value, "unit": self.unit, "better": self.better}


def metric_key(*parts: str) -> str:
    """A dotted key from parts, method names made identifier-like (`linear-best` ->
    `linear_best`, `linear+lm` -> `linear_lm`)."""
    return ".".join(p.replace("-", "_").replace("+", "_").replace("@", "_") for p in parts)


@dataclass(frozen=True)
class Regression:
    """A figure worse than the baseline's by more than the tolerance."""

    key: str
    baseline: float
    current: float
    change: float
    """Relative change in the bad direction (0.25: 25 % worse)."""

    def __str__(self) -> str:
        return (f"{self.key}: {self.baseline:.6g} -> {self.current:.6g} "
                f"({100 * self.change:+.1f} % worse)")


def load_metrics(path: str | Path) -> dict[str, Metric]:
    """The metrics of a benchmark JSON file; ValueError naming the file when it is not JSON
    or has none (OSError when it cannot be read)."""
    with open(path, encoding="utf-8") as fh:
        try:
            data = json.load(fh)
        except json.JSONDecodeError as err:
            raise ValueError(f"{path}: not JSON (line {err.lineno}: {err.msg})") from None
    if not isinstance(data, dict) or not isinstance(data.get("metrics"), dict):
        raise ValueError(f"{path}: not a benchmark result (no 'metrics' object)")
    out = {}
    for k, m in data["metrics"].items():
        try:
            out[k] = Metric(float(m["value"]), m["unit"], m["better"])
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"{path}: metric {k!r} is malformed ({err})") from None
    return out


CLI_RATIO = "linear_best_cli_over_repeat"
"""The name of `GRAPH.ratio.CLI_RATIO`: linear-best's `linslam solve` total over its repeat
median in one process (gated as the other `GRAPH.ratio.*`, though no paired ratio)."""

REPEAT_RATIOS = "ratio_repeat"
"""The key part of the repeat-median ratios (reported, not gated)."""


def gated(key: str) -> bool:
    """Whether `compare` gates on the figure `key` (every figure but the repeat ratios)."""
    return REPEAT_RATIOS not in key.split(".")


def compare(
    current: dict[str, Metric],
    baseline: dict[str, Metric],
    tolerance: float = TOLERANCE,
    units: tuple[Unit, ...] = ("ratio",),
) -> list[Regression]:
    """Gated figures (of the given units, present in both) that regressed by more than
    `tolerance`."""
    out = []
    for key in sorted(set(current) & set(baseline)):
        cur, base = current[key], baseline[key]
        if (not gated(key) or cur.unit not in units or cur.better == "none"
                or base.value == 0):
            continue
        if cur.better == "lower":
            change = (cur.value - base.value) / abs(base.value)
        else:
            change = (base.value - cur.value) / abs(base.value)
        if change > tolerance:
            out.append(Regression(key, base.value, cur.value, change))
    return out
