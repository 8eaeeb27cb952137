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

from dataclasses import dataclass, field

import numpy as np

from datasets.assemble import FloatArray, IntArray, assemble, close_pairs, streams
from datasets.noise import NoiseModel
from linslam.errors import InputError
from linslam.graph import PoseGraph
from linslam.se2 import wrap_angle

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
    lc_min_gap: int = 4
    """Loop closures skip the last `lc_min_gap - 1` poses (M3500's shortest closure spans 4)."""
    noise: NoiseModel = field(
        default_factory=lambda: NoiseModel.from_sigmas(0.0224, 0.0224, 0.0224)
    )
    """Noise on every edge (odometry and loop closures)."""

    def __post_init__(self) -> None:
        if self.n_poses < 2:
            raise InputError(f"manhattan: n_poses must be >= 2, got {self.n_poses}")
        if not self.step > 0 or self.block < 1:
            raise InputError("manhattan: need step > 0 and block >= 1")
        if self.world_size is not None and self.world_size < 2 * self.step * self.block:
            raise InputError("manhattan: world_size must hold at least one block each way")
        probs = (self.p_left, self.p_right, self.p_back)
        if min(probs) < 0 or sum(probs) > 1 + 1e-12:
            raise InputError("manhattan: turn probabilities must be >= 0 and sum to <= 1")
        if not 0 <= self.lc_prob <= 1 or self.lc_radius < 0 or self.lc_min_gap < 2:
            raise InputError("manhattan: need 0 <= lc_prob <= 1, lc_radius >= 0, lc_min_gap >= 2")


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
        half = block * int(np.floor(config.world_size / (2 * config.step * block) + 1e-9))
    p_straight = max(0.0, 1.0 - config.p_left - config.p_right - config.p_back)
    p = np.array([p_straight, config.p_left, config.p_right, config.p_back])
    actions = rng.choice(4, size=n_dec, p=p / p.sum())
    fallback = rng.random((n_dec, 4))  # random order of the other choices at a wall
    heading = np.zeros(n_dec, dtype=np.int64)
    x = y = h = 0
    for k in range(n_dec):  # sequential by nature; integer work only
        for a in (actions[k], *np.argsort(fallback[k])):
            hn = (h + _TURN[a]) % 4
            xn, yn = x + block * _DIR[hn, 0], y + block * _DIR[hn, 1]
            if -half <= xn <= half and -half <= yn <= half:
                break
        x, y, h = xn, yn, hn
        heading[k] = h
    move = np.repeat(heading, block)[: n - 1]  # heading of the move from pose k to k + 1
    cell = np.zeros((n, 2), dtype=np.int64)
    cell[1:] = np.cumsum(_DIR[move], axis=0)
    theta = np.concatenate([[0.0], wrap_angle(move * (np.pi / 2))])
    return np.column_stack([cell * config.step, theta])


def loop_closures(
    truth: FloatArray, config: ManhattanConfig, rng: np.random.Generator
) -> tuple[IntArray, IntArray]:
    """Loop-closure pairs (earlier, later) drawn among the poses within `lc_radius`."""
    a, b = close_pairs(truth[:, :2], config.lc_radius, config.lc_min_gap)
    d = np.linalg.norm(truth[a, :2] - truth[b, :2], axis=1)
    prob = np.full(len(a), config.lc_prob)
    if config.lc_falloff is not None:
        prob *= np.exp(-((d / config.lc_falloff) ** config.lc_shape))
    keep = rng.random(len(a)) < prob
    return a[keep], b[keep]



def generate_manhattan(config: ManhattanConfig | None = None, seed: int = 0) -> PoseGraph:
    """A Manhattan-like graph with truth and edge labels, deterministic per seed."""
    config = config or ManhattanConfig()
    rng_walk, rng_loops, rng_noise = streams(seed, 3)
    truth = walk(config, rng_walk)
    loop_i, loop_j = loop_closures(truth, config, rng_loops)
    return assemble(truth, loop_i, loop_j, config.noise, rng_noise, f"manhattan(seed={seed})")
