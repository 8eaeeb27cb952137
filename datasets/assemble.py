"""Shared steps of the generators: loop-closure candidates and turning a trajectory into a graph.

A generator produces true poses and the pose pairs that are measured (the odometry chain and its
loop closures); `assemble` composes the true relative poses, draws the noise and labels the
edges, all vectorised. Edges are ordered as a front-end emits them: by the later pose, the
odometry edge that reaches it first, then its loop closures (earlier pose i < later pose j).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from datasets.noise import NoiseModel
from linslam import se2
from linslam.graph import EdgeKind, PoseGraph
from linslam.types import FloatArray, IntArray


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
