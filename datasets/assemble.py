"""Shared steps of the generators: loop-closure candidates and turning a trajectory into a graph.

A generator produces true poses and the pose pairs that are measured (the odometry chain and its
loop closures); `assemble` composes the true relative poses, draws the noise and labels the
edges, all vectorised; `generate_graph` runs the three steps on their own random streams. Edges
are ordered as a front-end emits them: by the later pose, the odometry edge that reaches it
first, then its loop closures (earlier pose i < later pose j). What the generators' configs
share (the noise field, the pose-count check) is here too.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, Protocol, TypeVar

import numpy as np
from scipy.spatial import cKDTree

from datasets.noise import NoiseModel
from linslam import se2
from linslam.errors import InputError
from linslam.graph import EdgeKind, PoseGraph
from linslam.types import FloatArray, IntArray


class GeneratorConfig(Protocol):
    """What `generate_graph` needs of a generator's config."""

    @property
    def n_poses(self) -> int: ...

    @property
    def noise(self) -> NoiseModel: ...


C = TypeVar("C", bound=GeneratorConfig)


def noise_field(sigma_x: float, sigma_y: float, sigma_theta: float) -> Any:
    """A config's `noise` field defaulting to Gaussian noise of these sigmas."""
    return dataclasses.field(
        default_factory=lambda: NoiseModel.from_sigmas(sigma_x, sigma_y, sigma_theta)
    )


def check_n_poses(generator: str, config: GeneratorConfig) -> None:
    """An `InputError` for a graph of fewer than two poses."""
    if config.n_poses < 2:
        raise InputError(f"{generator}: n_poses must be >= 2, got {config.n_poses}")


def streams(seed: int, count: int) -> list[np.random.Generator]:
    """Independent generators derived from one seed (trajectory, noise, GPS, outliers, ...).

    Separate streams keep the base graph identical when an option that draws later (GPS,
    outliers) changes.
    """
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(count)]


def close_pairs(positions: FloatArray, radius: float, min_gap: int) -> tuple[IntArray, IntArray]:
    """Pose pairs (earlier a, later b) within `radius` metres and at least `min_gap` apart.

    Sorted by (b, a). The KD-tree finds every pair in one call.
    """
    tree = cKDTree(positions)
    pairs = tree.query_pairs(radius * (1 + 1e-12), output_type="ndarray").astype(np.int64)
    if len(pairs) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    a = pairs.min(axis=1)
    b = pairs.max(axis=1)
    keep = b - a >= min_gap
    a, b = a[keep], b[keep]
    order = np.lexsort((a, b))
    return a[order], b[order]


def nearest_per_later(
    a: IntArray, b: IntArray, positions: FloatArray
) -> tuple[IntArray, IntArray]:
    """For each later pose b, its nearest earlier candidate a (ties to the older pose)."""
    if len(a) == 0:
        return a, b
    d = np.linalg.norm(positions[a] - positions[b], axis=1)
    order = np.lexsort((a, d, b))
    first = np.ones(len(order), dtype=bool)
    first[1:] = b[order][1:] != b[order][:-1]
    sel = order[first]
    return a[sel], b[sel]


def assemble(
    truth: FloatArray,
    loop_i: IntArray,
    loop_j: IntArray,
    noise: NoiseModel,
    rng: np.random.Generator,
    name: str,
) -> PoseGraph:
    """The graph of the odometry chain 0-1-...-(n-1) plus loop closures (loop_i < loop_j)."""
    n = len(truth)
    odo = np.arange(n - 1, dtype=np.int64)
    i = np.concatenate([odo, np.asarray(loop_i, np.int64)])
    j = np.concatenate([odo + 1, np.asarray(loop_j, np.int64)])
    kind = np.concatenate(
        [np.full(n - 1, EdgeKind.ODOMETRY), np.full(len(loop_i), EdgeKind.LOOP)]
    ).astype(np.int8)
    # the odometry edge into j comes before the loop closures found at j
    order = np.lexsort((i, kind, j))
    i, j, kind = i[order], j[order], kind[order]
    measurement, information, _ = noise.apply(rng, se2.between(truth[i], truth[j]))
    return PoseGraph(
        n_poses=n,
        i=i,
        j=j,
        measurement=measurement,
        information=information,
        truth=truth,
        kind=kind,
        name=name,
    )


def generate_graph(
    generator: str,
    config: C,
    seed: int,
    trajectory: Callable[[C, np.random.Generator], FloatArray],
    loop_closures: Callable[[FloatArray, C, np.random.Generator], tuple[IntArray, IntArray]],
) -> PoseGraph:
    """The graph of `trajectory`'s true poses and `loop_closures`' pairs, named
    "GENERATOR(seed=S)": the trajectory, the closures and the noise each draw from their own
    stream of `seed` (`streams(seed, 3)`, in that order)."""
    rng_path, rng_loops, rng_noise = streams(seed, 3)
    truth = trajectory(config, rng_path)
    loop_i, loop_j = loop_closures(truth, config, rng_loops)
    return assemble(truth, loop_i, loop_j, config.noise, rng_noise, f"{generator}(seed={seed})")
