"""Manhattan-like pose graphs: Olson's grid world, the model of the M3500 data set.

The robot drives on the streets of a square city grid: every move is one cell of length `step`,
and intersections are `block` cells apart. Only at an intersection does it decide to go
straight or turn left, right or back (each with its own probability); a choice that would leave
the world (a square of side `world_size` centred at the start) is replaced by one of the other
choices that stays inside. A loop closure joins the new pose to an earlier pose within
`lc_radius` (at least `lc_min_gap` poses back) with probability
`lc_prob * exp(-(d / lc_falloff)^lc_shape)` at distance d: M3500's closures are mostly to the same
or a neighbouring cell and become rare beyond two cells.

Defaults reproduce M3500 (`manhattan.g2o`), whose odometry rounds to the grid exactly, so its
ground truth is recoverable and was measured: blocks of 4 cells; at its 874 intersection visits
5.1 % straight, 31.2 % left, 32.0 % right, 31.6 % back; closures accepted for 10.7 % of the
pose pairs in the same cell, 4.2 % one cell apart, 2.0 % diagonal, 0.6 % two cells apart; the
errors of every edge have a standard deviation of 0.0224 in x, y and theta. The closure
probability's fall-off (0.11, 0.95 m, shape 1.3) is the maximum-likelihood fit to M3500's
accepted/candidate pairs per distance, and the 140 m world gives M3500's revisit density
(about 1070 distinct cells and 7800 same-cell pose pairs per walk; M3500: 1069 and 8026). The
loop-closure count varies a lot with how often a walk crosses itself: 1950 on average over
seeds 0-19 (range 1016-2790; M3500: 1954). (M3500's written information matrices do not match
its actual noise; ours are the inverse covariance of the noise drawn.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from datasets.assemble import (
    FloatArray,
    IntArray,
    check_n_poses,
    close_pairs,
    generate_graph,
    noise_field,
)
from datasets.noise import NoiseModel
from linslam.errors import InputError
from linslam.graph import PoseGraph
from linslam.se2 import wrap_angle

#: `lc_sampling = "auto"` lists every close pair up to this many poses
PAIRS_UP_TO = 50_000

#: heading change (in quarter turns) of the actions straight, left, right, back
_TURN = np.array([0, 1, 3, 2])
_DIR = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]])


@dataclass(frozen=True)
class ManhattanConfig:
    """Parameters of the Manhattan-like generator."""

    n_poses: int = 3500
    """Number of poses."""
    step: float = 1.0
    """Grid spacing and length of every move, metres."""
    block: int = 4
    """Cells between intersections (1: the robot may turn at every cell)."""
    world_size: float | None = 140.0
    """Side of the square world centred at the start, metres (walls); None: unbounded."""
    density_poses: int | None = 3500
    """The world grows with the trajectory beyond this many poses: its side is
    world_size * sqrt(n_poses / density_poses) when n_poses > density_poses, so the poses per
    unit area, and with them the loop closures per pose, stay near M3500's (about 1.56 edges
    per pose) as far as the walls set it. A long walk revisits its own streets like any 2D
    random walk (visits per cell grow like log n) and stops reaching the walls of a large
    world, so the closures per pose still grow slowly (1.81 edges per pose at 300,000 poses,
    2.04 at 1,000,000); `lc_per_pose` caps them. None: the world keeps world_size whatever n
    (closures per pose then grow with n: 3.2 edges per pose at 100,000 poses)."""
    p_left: float = 0.315
    """Probability of turning left at an intersection."""
    p_right: float = 0.315
    """Probability of turning right at an intersection."""
    p_back: float = 0.315
    """Probability of turning back (U-turn) at an intersection; the rest goes straight."""
    lc_radius: float = 4.5
    """Largest distance (metres) between the poses of a loop closure."""
    lc_prob: float = 0.11
    """Probability of a loop closure with an earlier pose at distance 0."""
    lc_falloff: float | None = 0.95
    """Fall-off length (metres) of the closure probability with distance; None: constant."""
    lc_shape: float = 1.3
    """Shape k of the fall-off exp(-(d / lc_falloff)^k): 2 Gaussian, 1 exponential."""
    lc_sampling: Literal["auto", "pairs", "cells"] = "auto"
    """How loop closures are drawn (both draw every candidate pair independently with the same
    probability, so the graphs have the same distribution; they differ in the random draws).
    "pairs": list every pair within lc_radius (a KD-tree) and draw one number per pair; its
    memory grows with the pairs, quadratically in the revisits of a cell. "cells": per grid
    offset within lc_radius, count the earlier poses in the offset cell of every pose and skip
    through them with geometric gaps; memory linear in n and the closures. "auto": "pairs" up
    to 50,000 poses (the graphs of earlier versions, bit for bit), "cells" beyond."""
    lc_per_pose: float | None = 0.6
    """Beyond density_poses poses, at most this many loop closures per pose: a random subset
    of the drawn closures is kept when there are more (uniform thinning, so the distance
    distribution is kept). M3500 has 0.56; None: no cap. Graphs of up to density_poses poses
    are never thinned."""
    lc_min_gap: int = 4
    """Loop closures skip the last `lc_min_gap - 1` poses (M3500's shortest closure spans 4)."""
    noise: NoiseModel = noise_field(0.0224, 0.0224, 0.0224)
    """Noise on every edge (odometry and loop closures)."""

    def __post_init__(self) -> None:
        check_n_poses("manhattan", self)
        if not self.step > 0 or self.block < 1:
            raise InputError("manhattan: need step > 0 and block >= 1")
        if self.world_size is not None and self.world_size < 2 * self.step * self.block:
            raise InputError("manhattan: world_size must hold at least one block each way")
        probs = (self.p_left, self.p_right, self.p_back)
        if min(probs) < 0 or sum(probs) > 1 + 1e-12:
            raise InputError("manhattan: turn probabilities must be >= 0 and sum to <= 1")
        if self.density_poses is not None and self.density_poses < 1:
            raise InputError(f"manhattan: density_poses must be >= 1 or None, got "
                             f"{self.density_poses}")
        if not 0 <= self.lc_prob <= 1 or self.lc_radius < 0 or self.lc_min_gap < 2:
            raise InputError("manhattan: need 0 <= lc_prob <= 1, lc_radius >= 0, lc_min_gap >= 2")


def world_side(config: ManhattanConfig) -> float:
    """The side of the world for `config.n_poses` (see `density_poses`)."""
    assert config.world_size is not None
    if config.density_poses is None or config.n_poses <= config.density_poses:
        return float(config.world_size)
    return float(config.world_size * np.sqrt(config.n_poses / config.density_poses))


def walk(config: ManhattanConfig, rng: np.random.Generator) -> FloatArray:
    """True poses (n, 3) of the street walk, starting at an intersection at the origin facing +x.

    The loop runs over intersections (n / block decisions); the cells between them are filled
    in by a cumulative sum.
    """
    n, block = config.n_poses, config.block
    n_dec = -(-(n - 1) // block)
    if config.world_size is None:
        half = np.iinfo(np.int64).max // 4
    else:
        half = block * int(np.floor(world_side(config) / (2 * config.step * block) + 1e-9))
    p_straight = max(0.0, 1.0 - config.p_left - config.p_right - config.p_back)
    p = np.array([p_straight, config.p_left, config.p_right, config.p_back])
    actions = rng.choice(4, size=n_dec, p=p / p.sum())
    fallback = rng.random((n_dec, 4))  # random order of the other choices at a wall
    fallback_order = np.argsort(fallback, axis=1).tolist()
    turn = _TURN.tolist()
    step_x, step_y = (block * _DIR[:, 0]).tolist(), (block * _DIR[:, 1]).tolist()
    heading_list = [0] * n_dec
    x = y = h = 0
    for k, first in enumerate(actions.tolist()):  # sequential by nature; Python ints only
        for a in (first, *fallback_order[k]):
            hn = (h + turn[a]) % 4
            xn, yn = x + step_x[hn], y + step_y[hn]
            if -half <= xn <= half and -half <= yn <= half:
                break
        x, y, h = xn, yn, hn
        heading_list[k] = h
    heading = np.asarray(heading_list, dtype=np.int64)
    move = np.repeat(heading, block)[: n - 1]  # heading of the move from pose k to k + 1
    cell = np.zeros((n, 2), dtype=np.int64)
    cell[1:] = np.cumsum(_DIR[move], axis=0)
    theta = np.concatenate([[0.0], wrap_angle(move * (np.pi / 2))])
    return np.column_stack([cell * config.step, theta])


def loop_closures(
    truth: FloatArray, config: ManhattanConfig, rng: np.random.Generator
) -> tuple[IntArray, IntArray]:
    """Loop-closure pairs (earlier, later) drawn among the poses within `lc_radius`."""
    sampling = config.lc_sampling
    if sampling == "auto":
        sampling = "pairs" if len(truth) <= PAIRS_UP_TO else "cells"
    if sampling == "cells":
        a, b = closures_by_cells(truth, config, rng)
    else:
        a, b = draw_pairs(truth, config, rng)
    n = len(truth)
    cap = None if config.lc_per_pose is None else int(round(config.lc_per_pose * n))
    beyond = config.density_poses is not None and n > config.density_poses
    if beyond and cap is not None and len(a) > cap:
        keep = np.sort(rng.choice(len(a), size=cap, replace=False))
        a, b = a[keep], b[keep]
    return a, b


def draw_pairs(
    truth: FloatArray, config: ManhattanConfig, rng: np.random.Generator
) -> tuple[IntArray, IntArray]:
    """Loop closures drawn pair by pair among every pair within lc_radius (`"pairs"`)."""
    a, b = close_pairs(truth[:, :2], config.lc_radius, config.lc_min_gap)
    d = np.linalg.norm(truth[a, :2] - truth[b, :2], axis=1)
    prob = closure_probability(d, config)
    keep = rng.random(len(a)) < prob
    return a[keep], b[keep]



def closure_probability(d: FloatArray, config: ManhattanConfig) -> FloatArray:
    """Probability of a loop closure between two poses at distance d (within lc_radius)."""
    prob = np.full(np.shape(d), config.lc_prob)
    if config.lc_falloff is not None:
        prob *= np.exp(-((np.asarray(d) / config.lc_falloff) ** config.lc_shape))
    return prob


def closures_by_cells(
    truth: FloatArray, config: ManhattanConfig, rng: np.random.Generator
) -> tuple[IntArray, IntArray]:
    """Loop closures drawn cell offset by cell offset (`lc_sampling = "cells"`).

    For every grid offset o within lc_radius and every pose b, the candidates are the poses
    a <= b - lc_min_gap in the cell of b plus o: a contiguous run of the poses sorted by
    (cell, index), found by two binary searches. Each is accepted with the offset's
    probability, by skipping through the run with geometric gaps (one vectorised round per
    accepted closure of the busiest run). Sorted by (b, a) like `close_pairs`.
    """
    n = len(truth)
    cells = np.rint(truth[:, :2] / config.step).astype(np.int64)
    reach = int(np.floor(config.lc_radius / config.step + 1e-9))
    lo_xy = cells.min(axis=0) - reach
    width = int(cells[:, 1].max() - lo_xy[1] + reach + 1)

    def cell_key(c: IntArray) -> IntArray:
        return (c[:, 0] - lo_xy[0]) * width + (c[:, 1] - lo_xy[1])

    combined = cell_key(cells) * n + np.arange(n)
    order = np.argsort(combined, kind="stable")
    combined = combined[order]
    b_all = np.arange(n)
    span = np.arange(-reach, reach + 1)
    offsets = np.array([(dx, dy) for dx in span for dy in span])
    dist = config.step * np.hypot(offsets[:, 0], offsets[:, 1])
    inside = dist <= config.lc_radius * (1 + 1e-12)
    out_a, out_b = [], []
    for o, p in zip(offsets[inside], closure_probability(dist[inside], config), strict=True):
        if p <= 0:
            continue
        base = cell_key(cells + o) * n
        start = np.searchsorted(combined, base, "left")
        last = b_all - config.lc_min_gap
        stop = np.where(last >= 0, np.searchsorted(combined, base + np.maximum(last, 0), "right"),
                        start)
        run = stop > start
        cur, end, b = start[run] - 1, stop[run], b_all[run]
        while len(cur):
            cur = cur + (rng.geometric(p, len(cur)) if p < 1 else 1)
            hit = cur < end
            out_a.append(order[cur[hit]])
            out_b.append(b[hit])
            cur, end, b = cur[hit], end[hit], b[hit]
    a = np.concatenate(out_a) if out_a else np.zeros(0, np.int64)
    b = np.concatenate(out_b) if out_b else np.zeros(0, np.int64)
    key = np.lexsort((a, b))
    return a[key], b[key]


def generate_manhattan(config: ManhattanConfig | None = None, seed: int = 0) -> PoseGraph:
    """A Manhattan-like graph with truth and edge labels, deterministic per seed."""
    return generate_graph("manhattan", config or ManhattanConfig(), seed, walk, loop_closures)
