"""Intel-like pose graphs: an office floor driven with short steps and frequent local revisits.

The floor is modelled on the Intel Research Lab (Seattle) map: a square corridor ring around a
central block, a cross corridor through the block, and dead-end side rooms off the ring (the
spurs of the Intel map), laid out per seed. The robot follows a random route on this corridor
graph (at a junction it keeps going, at a door it enters the room with some probability and
comes back out, now and then it turns round in a corridor) and drives it with short steps: it
steers towards a jittered waypoint with a bounded turn per step and slows down while it turns,
like Intel's odometry (mean step 0.30 m, median 0.33 m, many short steps in turns).

A loop closure joins the new pose to its nearest earlier pose within `lc_radius` that is at
least `lc_min_gap` poses back, with probability `lc_prob`: at most one per pose, as in
`intel.g2o` (785 closures on 1728 poses, none of them with a second closure at the same pose).

Defaults match Intel's statistics (seeds 0-19): 782 closures on average (range 725-829), mean
step 0.304 m (Intel 0.298), median closure length 0.20 m (0.22). The default noise (0.015 m,
0.005 rad) is about Intel's residual spread at its optimum scaled up by sqrt(3m / (3m - 3n))
for the degrees of freedom the fit absorbs: 0.013 / 0.009 m and 0.005 rad on odometry,
0.024 / 0.015 m and 0.006 rad on loop closures. Intel's written information matrices claim
about 0.08 m and 0.08 rad, far more than its residuals show.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from datasets.assemble import (
    FloatArray,
    IntArray,
    check_n_poses,
    close_pairs,
    generate_graph,
    nearest_per_later,
    noise_field,
)
from datasets.noise import NoiseModel
from linslam.errors import InputError
from linslam.graph import PoseGraph


@dataclass(frozen=True)
class IntelConfig:
    """Parameters of the Intel-like generator."""

    n_poses: int = 1728
    """Number of poses."""
    ring_size: float = 19.0
    """Side of the square corridor ring, metres (Intel's ring is about 19 m x 19 m)."""
    cross_corridor: bool = True
    """Add a corridor through the central block joining two opposite sides of the ring."""
    door_spacing: float = 3.5
    """Mean distance between side-room doors along the ring, metres."""
    room_depth: tuple[float, float] = (1.5, 4.0)
    """Range of the depth of a side room (length of its spur), metres."""
    p_room: float = 0.15
    """Probability of entering a side room when passing its door."""
    p_uturn: float = 0.0
    """Probability of turning round at a corridor node (instead of going on)."""
    p_straight: float = 0.75
    """Probability of keeping straight on at a junction (else a random way on)."""
    step_mean: float = 0.34
    """Step length when driving straight, metres."""
    step_sd: float = 0.05
    """Standard deviation of the straight step length, metres."""
    max_turn: float = 0.8
    """Largest heading change per step, radians."""
    slow_in_turns: float = 0.8
    """Fraction by which the step shrinks at the largest turn (0: no slowing down)."""
    waypoint_jitter: float = 0.4
    """Standard deviation of the lateral offset of each waypoint, metres."""
    lc_radius: float = 2.0
    """Largest distance between the poses of a loop closure, metres."""
    lc_prob: float = 0.56
    """Probability that a pose with an earlier pose in range gets a loop closure."""
    lc_min_gap: int = 10
    """Loop closures skip the last `lc_min_gap - 1` poses."""
    noise: NoiseModel = noise_field(0.015, 0.015, 0.005)
    """Noise on every edge (odometry and loop closures)."""

    def __post_init__(self) -> None:
        check_n_poses("intel", self)
        if not (self.ring_size > 4 and self.door_spacing > 0 and self.step_mean > 0):
            raise InputError("intel: need ring_size > 4, door_spacing > 0, step_mean > 0")
        if not 0 < self.room_depth[0] <= self.room_depth[1]:
            raise InputError("intel: room_depth must be (low, high) with 0 < low <= high")
        if not all(0 <= p <= 1 for p in (self.p_room, self.p_uturn, self.p_straight, self.lc_prob)):
            raise InputError("intel: probabilities must lie in [0, 1]")
        if not 0 < self.max_turn <= np.pi or not 0 <= self.slow_in_turns < 1:
            raise InputError("intel: need 0 < max_turn <= pi and 0 <= slow_in_turns < 1")
        if self.lc_min_gap < 2 or self.lc_radius < 0:
            raise InputError("intel: need lc_min_gap >= 2 and lc_radius >= 0")


@dataclass(frozen=True)
class Floor:
    """The corridor graph: node positions, adjacency lists and which nodes are doors/rooms."""

    xy: FloatArray
    """(k, 2) node positions, metres."""
    neighbours: tuple[tuple[int, ...], ...]
    """Adjacent nodes of each node."""
    room: tuple[int, ...]
    """For each node, the room node behind it when it is a door, else -1."""


def floor_plan(config: IntelConfig, rng: np.random.Generator) -> Floor:
    """The ring (corners, doors), the cross corridor and the side rooms of one seed."""
    h = config.ring_size / 2
    corners = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    nodes: list[np.ndarray] = []
    ring: list[int] = []
    door_room: dict[int, np.ndarray] = {}
    cross_ends: list[int] = []
    cross_t = 0.25  # the cross corridor runs from 1/4 along the bottom to 3/4 along the top
    for side in range(4):
        a, b = corners[side], corners[(side + 1) % 4]
        along = (b - a) / np.linalg.norm(b - a)
        outward = np.array([along[1], -along[0]])  # the ring runs anticlockwise
        nodes.append(a)
        ring.append(len(nodes) - 1)
        gaps = rng.uniform(0.6, 1.4, size=64) * config.door_spacing
        ts = np.cumsum(gaps) / config.ring_size
        ts = ts[(ts > 0.08) & (ts < 0.92)]
        marks = [(t, "door") for t in ts]
        if config.cross_corridor and side in (0, 2):
            marks.append((cross_t if side == 0 else 1 - cross_t, "cross"))
        for t, what in sorted(marks):
            p = a + t * (b - a)
            nodes.append(p)
            ring.append(len(nodes) - 1)
            if what == "cross":
                cross_ends.append(len(nodes) - 1)
            else:
                # most rooms lie outside the ring, a few open onto the central block
                sign = 1.0 if rng.random() < 0.8 else -1.0
                depth = rng.uniform(*config.room_depth)
                door_room[len(nodes) - 1] = p + sign * depth * outward
    adj: dict[int, set[int]] = {k: set() for k in range(len(nodes))}
    for a, b in zip(ring, ring[1:] + ring[:1], strict=True):
        adj[a].add(b)
        adj[b].add(a)
    if len(cross_ends) == 2:
        adj[cross_ends[0]].add(cross_ends[1])
        adj[cross_ends[1]].add(cross_ends[0])
    room = [-1] * len(nodes)
    for door, p in door_room.items():
        nodes.append(p)
        k = len(nodes) - 1
        adj[k] = {door}
        room[door] = k
        room.append(-1)
    neighbours = tuple(tuple(sorted(adj[k] - {room[k]})) if room[k] >= 0 else tuple(sorted(adj[k]))
                       for k in range(len(nodes)))
    return Floor(np.array(nodes), neighbours, tuple(room))


def _next_node(
    floor: Floor, at: int, came: int, ref: int, config: IntelConfig, rng: np.random.Generator
) -> int:
    """The node after `at`, reached from `came`; "straight on" is the direction ref -> at."""
    if floor.room[at] >= 0 and came != floor.room[at] and rng.random() < config.p_room:
        return floor.room[at]
    options = [k for k in floor.neighbours[at] if k != came]
    if not options or rng.random() < config.p_uturn:
        return came
    if len(options) > 1 and rng.random() < config.p_straight:
        heading = floor.xy[at] - floor.xy[ref]
        d = floor.xy[options] - floor.xy[at]
        cos = d @ heading / (np.linalg.norm(d, axis=1) * np.linalg.norm(heading) + 1e-300)
        return options[int(np.argmax(cos))]
    return options[int(rng.integers(len(options)))]


def drive(config: IntelConfig, rng: np.random.Generator) -> FloatArray:
    """True poses (n, 3) of one drive over the floor of this seed."""
    floor = floor_plan(config, rng)
    n = config.n_poses
    start = 0  # the first ring corner; head along the first side
    came, target = start, floor.neighbours[start][0]
    before_room = start
    goal = floor.xy[target]
    x, y = (float(v) for v in floor.xy[start])
    theta = math.atan2(goal[1] - y, goal[0] - x)
    poses = np.empty((n, 3))
    poses[0] = (x, y, theta)
    step_noise = rng.standard_normal(n) * config.step_sd
    for k in range(1, n):  # sequential by nature: a few float operations per pose
        dx, dy = goal[0] - x, goal[1] - y
        while dx * dx + dy * dy < (0.5 * config.step_mean) ** 2:
            # leaving a room, "straight on" continues the way the robot went before it
            ref = before_room if came == floor.room[target] else came
            nxt = _next_node(floor, target, came, ref, config, rng)
            if nxt == floor.room[target]:
                before_room = came
            came, target = target, nxt
            goal = floor.xy[target] + rng.normal(0.0, config.waypoint_jitter, 2)
            dx, dy = goal[0] - x, goal[1] - y
        turn = (math.atan2(dy, dx) - theta + math.pi) % (2 * math.pi) - math.pi
        turn = min(max(turn, -config.max_turn), config.max_turn)
        theta = (theta + turn + math.pi) % (2 * math.pi) - math.pi
        slow = 1.0 - config.slow_in_turns * abs(turn) / config.max_turn
        step = max(0.02, (config.step_mean + step_noise[k]) * slow)
        step = min(step, math.hypot(dx, dy))
        x, y = x + step * math.cos(theta), y + step * math.sin(theta)
        poses[k] = (x, y, theta)
    return poses


def loop_closures(
    truth: FloatArray, config: IntelConfig, rng: np.random.Generator
) -> tuple[IntArray, IntArray]:
    """At most one closure per pose: to its nearest earlier pose in range, with `lc_prob`."""
    a, b = close_pairs(truth[:, :2], config.lc_radius, config.lc_min_gap)
    a, b = nearest_per_later(a, b, truth[:, :2])
    keep = rng.random(len(a)) < config.lc_prob
    return a[keep], b[keep]


def generate_intel(config: IntelConfig | None = None, seed: int = 0) -> PoseGraph:
    """An Intel-like graph with truth and edge labels, deterministic per seed."""
    return generate_graph("intel", config or IntelConfig(), seed, drive, loop_closures)
