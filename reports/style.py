"""One colour and one marker per method, fixed across every figure of every report.

Methods are keyed by their base name (the label before any sweep suffix, e.g. `linear-L` for
`linear-L/axis_length=30`, or the registered method name). Known back-ends have a fixed entry;
any other name gets a colour and marker from a stable hash of the name, so a method keeps its
style in every figure and every report.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass


@dataclass(frozen=True)
class Style:
    """How one method is drawn."""

    color: str
    """Matplotlib colour."""
    marker: str
    """Matplotlib marker."""
    linestyle: str = "-"
    """Line style of its curves."""


REGISTRY: dict[str, Style] = {
    "linear-paper": Style("#d62728", "v"),
    "linear-best": Style("#1f77b4", "o"),
    "linear": Style("#ff7f0e", "^"),
    "linear+lm": Style("#17becf", "P"),
    "gtsam-lm": Style("#2ca02c", "s"),
    "gtsam-gn": Style("#98df8a", "s", "--"),
    "gtsam-dogleg": Style("#bcbd22", "D"),
    "gtsam-gnc": Style("#9467bd", "X"),
    "gtsam-lm-cauchy": Style("#8c564b", "<"),
    "gtsam-lm-huber": Style("#c49c94", ">"),
    "gtsam-lm-dcs": Style("#e377c2", "*"),
    "lago": Style("#7f7f7f", "d"),
    "lago+lm": Style("#c7c7c7", "d", "--"),
    "fastsync": Style("#aec7e8", "h"),
    "ekf": Style("#000000", "x"),
    "truth": Style("#000000", "", "-"),
    # labelled variants of the shipped configs (reproduce, knobs, initialization)
    "linear-gps": Style("#1f77b4", "o", "-"),
    "linear-nogps": Style("#6baed6", "D", ":"),
    "linear-gps-absolute": Style("#17becf", "P", "-."),
    "linear-removal": Style("#1f77b4", "o", "-"),
    "linear-plain": Style("#6baed6", "D", ":"),
    "linear-rho1": Style("#ff9896", "^", ":"),
    "linear-best-rho1": Style("#6baed6", "D", ":"),
    # the paper's level of the reproduce parts: the paper's reds, its controls light red
    "linear-paper-gps": Style("#d62728", "v", "-"),
    "linear-paper-nogps": Style("#ff9896", "^", ":"),
    "linear-paper-removal": Style("#d62728", "v", "-"),
    "linear-paper-plain": Style("#ff9896", "^", ":"),
    "best-paper-variance": Style("#1f77b4", "o", "-"),
    "best-propagated": Style("#9467bd", "D", "--"),
    "old-best-L30-paper": Style("#8c564b", "o", "--"),
    "lm-from-spanning-tree": Style("#2ca02c", "s"),
    "lm-from-odometry": Style("#bcbd22", "p"),
    "lm-from-lago": Style("#7f7f7f", "d"),
    "lm-from-fastsync": Style("#aec7e8", "h"),
    "lm-from-linear-paper": Style("#d62728", "v"),
    "lm-from-linear-best": Style("#1f77b4", "o"),
    "lm-gps": Style("#2ca02c", "s"),
    # linear-back-end variants of the ablations and knobs (blues, purples, browns; never
    # LM's green)
    "delta-req": Style("#1f77b4", "o"),
    "delta-req-noadj": Style("#9467bd", "D", "--"),
    "f-max": Style("#1f77b4", "o"),
    "mode": Style("#1f77b4", "o"),
    "triangles": Style("#1f77b4", "o"),
    "absolute": Style("#17becf", "P", "-."),
    "paper-eps": Style("#d62728", "v"),
    "best-paperform-eps": Style("#1f77b4", "o"),
    "best-p-thres": Style("#1f77b4", "o"),
    "removal-k": Style("#1f77b4", "o"),
    "removal-thres1": Style("#1f77b4", "o"),
    "removal-thres2": Style("#9467bd", "D", "--"),
    "best-form": Style("#1f77b4", "o"),
    "best-variance": Style("#9467bd", "D"),
    "best-scale": Style("#8c564b", "^"),
    "best-rotation": Style("#e377c2", "<"),
    "best-refinement": Style("#17becf", "P"),
    "best-L100-paper": Style("#8c564b", "s", ":"),
    "best-L100-propagated": Style("#9467bd", "D", ":"),
}

_PALETTE = ("#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173", "#3182bd", "#e6550d",
            "#31a354", "#756bb1", "#636363", "#9c9ede", "#cedb9c", "#e7ba52", "#e7969c")
_MARKERS = ("o", "s", "^", "v", "D", "P", "X", "<", ">", "h", "*", "p")


def method_style(base: str) -> Style:
    """The style of a method base name (registered entry, else a stable hash of the name)."""
    if base in REGISTRY:
        return REGISTRY[base]
    h = int(hashlib.sha256(base.encode()).hexdigest(), 16)
    return Style(_PALETTE[h % len(_PALETTE)], _MARKERS[(h // 97) % len(_MARKERS)])
