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
    # back-ends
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
    "shonan": Style("#637939", "p"),
    "shonan+lm": Style("#b5cf6b", "p", "--"),
    "ekf": Style("#000000", "x"),
    "truth": Style("#000000", "", "-"),
    # the reproduce parts: linear-best's variants in blues, the paper's in reds (its
    # controls light), each with a marker of its own
    "linear-gps": Style("#1f77b4", "H", "-"),
    "linear-nogps": Style("#6baed6", "D", ":"),
    "linear-gps-absolute": Style("#08519c", "P", "-."),
    "linear-removal": Style("#1f77b4", "p", "-"),
    "linear-plain": Style("#6baed6", "o", ":"),
    "linear-best-rho1": Style("#6baed6", "s", ":"),
    "linear-paper-gps": Style("#d62728", "<", "-"),
    "linear-paper-nogps": Style("#ff9896", "v", ":"),
    "linear-paper-removal": Style("#d62728", ">", "-"),
    "linear-paper-plain": Style("#ff9896", "d", ":"),
    "linear-rho1": Style("#ff9896", "^", ":"),
    # GTSAM LM variants: greens
    "lm-default": Style("#2ca02c", "v", "--"),
    "lm-tight": Style("#006d2c", "s", ":"),
    "lm-removal": Style("#006d2c", "^"),
    "lm-gps": Style("#2ca02c", "D"),
    # LM from an initializer: LM's square in the initializer's colour
    "lm-from-spanning-tree": Style("#2ca02c", "8"),
    "lm-from-odometry": Style("#bcbd22", "s"),
    "lm-from-lago": Style("#7f7f7f", "s"),
    "lm-from-fastsync": Style("#aec7e8", "s"),
    "lm-from-linear-paper": Style("#d62728", "s"),
    "lm-from-linear-best": Style("#1f77b4", "s"),
    # linear-back-end variants of the ablations and knobs (blues, purples, browns; never
    # LM's green)
    "delta-req": Style("#393b79", "o"),
    "delta-req-noadj": Style("#9467bd", "<", "--"),
    "f-max": Style("#637939", "^"),
    "mode": Style("#8c6d31", "s"),
    "triangles": Style("#843c39", "v"),
    "absolute": Style("#08519c", "X", "-."),
    "paper-eps": Style("#d62728", "8"),
    "best-paperform-eps": Style("#7b4173", "o"),
    "best-p-thres": Style("#3182bd", "s"),
    "removal-k": Style("#e6550d", "^"),
    "removal-thres1": Style("#e7ba52", "v"),
    "removal-thres2": Style("#756bb1", "D", "--"),
    "best-paper-variance": Style("#3182bd", "o"),
    "best-propagated": Style("#9467bd", "D", "--"),
    "best-form": Style("#393b79", "s"),
    "best-variance": Style("#7b4173", "D"),
    "best-scale": Style("#8c564b", "^"),
    "best-rotation": Style("#e377c2", "<"),
    "best-refinement": Style("#17becf", "X"),
    "old-best-L30-paper": Style("#8c564b", "o", "--"),
    "best-L100-paper": Style("#8c564b", "s", ":"),
    "best-L100-propagated": Style("#9467bd", "v", ":"),
    # choose-linear-best's candidates: a colour per solver, a marker per variant
    "gn1": Style("#3182bd", "8"),
    "gn1+pos": Style("#3182bd", "P"),
    "gn1r": Style("#3182bd", "X"),
    "gn1r+hs": Style("#3182bd", "*"),
    "gn2": Style("#6baed6", "8"),
    "gn2+pos": Style("#6baed6", "P"),
    "gn2r": Style("#6baed6", "X"),
    "gn2r+hs": Style("#6baed6", "*"),
    "pcg1": Style("#e6550d", "8"),
    "pcg1+pos": Style("#e6550d", "P"),
    "pcg1r": Style("#e6550d", "X"),
    "pcg1r+hs": Style("#e6550d", "*"),
    "pcg2": Style("#fd8d3c", "8"),
    "pcg2+pos": Style("#fd8d3c", "P"),
    "pcg2r": Style("#fd8d3c", "X"),
    "reuse2@5": Style("#756bb1", "h"),
    "linear+hs": Style("#ff7f0e", "*"),
    # reproduce's C1 controls
    "gtsam-lm-lago": Style("#7f7f7f", "P"),
    "lago-conditional": Style("#525252", "d", "--"),
}
"""Base name -> style; no two entries share a (colour, marker) pair (a test checks it, and that
every label of every shipped config has an entry)."""



def _ladder(rungs: tuple[str, ...], marker: str) -> dict[str, Style]:
    """The rungs of a ladder from the paper's method as written (its red) to linear-best (its
    blue), coloured in even steps between the two, one marker per ladder."""
    red, blue = (0xD6, 0x27, 0x28), (0x1F, 0x77, 0xB4)
    out = {}
    for k, rung in enumerate(rungs):
        t = k / max(len(rungs) - 1, 1)
        rgb = (round(a + t * (b - a)) for a, b in zip(red, blue, strict=True))
        out[rung] = Style("#" + "".join(hex(c)[2:].zfill(2) for c in rgb), marker)
    return out


# experiments/configs/ladder.toml: each part a ladder of cumulative improvements
REGISTRY.update(_ladder(("r0-paper", "r1+division-free", "r2+propagated-variances", "r3+L300",
                         "r4+position-solve", "r5+heading-solve", "r6+local-anchors",
                         "r7+gauss-newton-step"), "h"))
REGISTRY.update(_ladder(("g0-paper-triangles", "g1+absolute-rows", "g2+linear-best"), "d"))
REGISTRY.update(_ladder(("o0-no-removal", "o1-paper-removal", "o2+longer-paths",
                         "o3+verification", "o4+iqr-floor", "o5+repeated-passes",
                         "o6+linear-best"), "P"))

_PALETTE = ("#393b79", "#637939", "#8c6d31", "#843c39", "#7b4173", "#3182bd", "#e6550d",
            "#31a354", "#756bb1", "#636363", "#9c9ede", "#cedb9c", "#e7ba52", "#e7969c")
_MARKERS = ("o", "s", "^", "v", "D", "P", "X", "<", ">", "h", "*", "p")


def method_style(base: str) -> Style:
    """The style of a method base name (registered entry, else a stable hash of the name)."""
    if base in REGISTRY:
        return REGISTRY[base]
    h = int(hashlib.sha256(base.encode()).hexdigest(), 16)
    return Style(_PALETTE[h % len(_PALETTE)], _MARKERS[(h // 97) % len(_MARKERS)])


_VARIANT_LINESTYLES = ("--", ":", "-.")


class StyleBook:
    """The styles of one figure: each label gets its method base's style, except that a label
    whose (colour, marker) another label of the figure already holds (two settings of one
    method, e.g. `lago/diagonal=marginal` and `lago/diagonal=conditional`) keeps the colour and
    gets the first marker (and a line style) no other label of that colour holds, so no two
    labels of a figure share both colour and marker."""

    def __init__(self) -> None:
        self._given: dict[str, Style] = {}
        self._used: set[tuple[str, str]] = set()

    def __call__(self, label: str, base: str) -> Style:
        if label in self._given:
            return self._given[label]
        style = method_style(base)
        if (style.color, style.marker) in self._used:
            free = [m for m in _MARKERS if (style.color, m) not in self._used]
            n_same = sum(1 for c, _ in self._used if c == style.color)
            if free:
                style = Style(style.color, free[0],
                              _VARIANT_LINESTYLES[(n_same - 1) % len(_VARIANT_LINESTYLES)])
        self._used.add((style.color, style.marker))
        self._given[label] = style
        return style
