"""Small pose graphs with known truth for the linear back-end's tests.

Measurements are `between(truth_i, truth_j)`, optionally perturbed on the right,
z <- z Exp(delta) with delta ~ N(0, I^-1) (the noise model of g2o and GTSAM).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from linslam import se2
from linslam.graph import PoseGraph
from linslam.types import FloatArray, IntArray


def graph_from_truth(
    truth: FloatArray,
    i: NDArray,
    j: NDArray,
    information: FloatArray | None = None,
    noise_rng: np.random.Generator | None = None,
    name: str = "test",
    with_initial: bool = False,
) -> PoseGraph:
    """A graph whose measurements are exact (or noisy when `noise_rng` is given)."""
    i = np.asarray(i, dtype=np.int64)
    j = np.asarray(j, dtype=np.int64)
    m = len(i)
    if information is None:
        information = np.tile(np.diag([100.0, 100.0, 1000.0]), (m, 1, 1))
    information = np.broadcast_to(information, (m, 3, 3)).copy()
    z = se2.between(truth[i], truth[j])
    if noise_rng is not None:
        cov = np.linalg.inv(information)
        Lc = np.linalg.cholesky(cov)
        delta = np.einsum("mab,mb->ma", Lc, noise_rng.standard_normal((m, 3)))
        z = se2.compose(z, se2.exp(delta))
    return PoseGraph(
        n_poses=len(truth),
        i=i,
        j=j,
        measurement=z,
        information=information,
        truth=truth.copy(),
        initial=truth.copy() if with_initial else None,
        name=name,
    )


def random_walk(n: int, rng: np.random.Generator, step: float = 1.0) -> FloatArray:
    """Poses of a wandering robot: forward steps with random turns."""
    T = np.zeros((n, 3))
    T[0] = [rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-np.pi, np.pi)]
    for k in range(1, n):
        u = np.array([step * rng.uniform(0.5, 1.5), rng.normal(0, 0.2), rng.normal(0, 0.4)])
        T[k] = se2.compose(T[k - 1], u)
    return T


def chain(n: int, rng: np.random.Generator, **kw) -> PoseGraph:
    """An odometry chain (a tree: no loops)."""
    truth = random_walk(n, rng)
    k = np.arange(n - 1)
    return graph_from_truth(truth, k, k + 1, name="chain", **kw)


def grid_with_loops(rows: int, cols: int, **kw) -> PoseGraph:
    """A serpentine tour of a grid with headings in multiples of pi/2, plus loop closures
    between poses on the same spot or on neighbouring spots of adjacent rows."""
    xy = []
    for r in range(rows):
        cs = range(cols) if r % 2 == 0 else range(cols - 1, -1, -1)
        xy += [(c, r) for c in cs]
    xy_arr = np.array(xy, dtype=float)
    heading = np.zeros(len(xy_arr))
    d = np.diff(xy_arr, axis=0)
    heading[1:] = np.arctan2(d[:, 1], d[:, 0])
    truth = np.column_stack([xy_arr, heading])
    n = len(truth)
    i, j = list(range(n - 1)), list(range(1, n))
    pos = {tuple(p): k for k, p in enumerate(xy)}
    for k, (c, r) in enumerate(xy):
        other = pos.get((c, r + 1))
        if other is not None and abs(other - k) > 1:
            i.append(k)
            j.append(other)
    return graph_from_truth(truth, np.array(i), np.array(j), name="grid", **kw)


def tree_with_chords(n: int, n_chords: int, rng: np.random.Generator, **kw) -> PoseGraph:
    """A random tree of poses scattered in the plane plus random chords between near poses."""
    truth = np.zeros((n, 3))
    parent = np.zeros(n, dtype=np.int64)
    for k in range(1, n):
        parent[k] = rng.integers(0, k)
        u = np.array([rng.normal(0, 2), rng.normal(0, 2), rng.uniform(-np.pi, np.pi)])
        truth[k] = se2.compose(truth[parent[k]], u)
    i, j = list(parent[1:]), list(range(1, n))
    seen = set(zip(i, j, strict=True))
    while len(i) < n - 1 + n_chords:
        a, b = (int(x) for x in rng.integers(0, n, 2))
        if a != b and (a, b) not in seen:
            seen.add((a, b))
            i.append(a)
            j.append(b)
    return graph_from_truth(truth, np.array(i), np.array(j), name="tree", **kw)


def special_steps(L: float) -> list[FloatArray]:
    """Relative poses whose virtual points coincide at axis length L, and degenerate motions:
    j_x on i_x, j_x on i_y, j_y on i_x, j_y on i_y, the identity (both coincide), a zero-length
    edge with a turn (a pure rotation) and a pure half turn."""
    out = []
    for theta in (np.pi / 2, -2.0):
        r = np.exp(1j * theta)
        for t in (L - L * r, 1j * L - L * r, L - 1j * L * r, 1j * L - 1j * L * r):
            out.append(np.array([t.real, t.imag, theta]))
    out += [np.zeros(3), np.array([0.0, 0.0, 0.7]), np.array([0.0, 0.0, np.pi - 1e-3])]
    return out


def coincident_graph(L: float, rng: np.random.Generator, **kw) -> PoseGraph:
    """A chain made of `special_steps(L)` and ordinary steps, closed by loop edges that repeat
    the special relative poses between non-consecutive poses too."""
    steps = special_steps(L)
    motions = []
    for s in steps:
        motions.append(s)
        motions.append(np.array([rng.uniform(0.5, 2), rng.normal(0, 0.3), rng.normal(0, 0.5)]))
    n = len(motions) + 1
    truth = np.zeros((n, 3))
    for k, u in enumerate(motions):
        truth[k + 1] = se2.compose(truth[k], u)
    i, j = list(range(n - 1)), list(range(1, n))
    # loops: every 3rd pose to the one 4 ahead, and a few long-range chords
    for k in range(0, n - 4, 3):
        i.append(k)
        j.append(k + 4)
    i += [0, 2, n - 1]
    j += [n - 1, n - 3, 5]
    # extra poses placed at a special relative pose from existing ones, closing loops to them
    extra = []
    for k, s in enumerate(steps):
        base = (2 * k) % n
        extra.append((base, se2.compose(truth[base], s)))
    truth = np.vstack([truth] + [p[None] for _, p in extra])
    for e, (base, _) in enumerate(extra):
        new = n + e
        i += [base, (base + 1) % n]
        j += [new, new]
    return graph_from_truth(truth, np.array(i), np.array(j), name="coincident", **kw)


def adjacency(i: IntArray, j: IntArray, n: int) -> sp.csr_matrix:
    """The symmetric 0/1 node adjacency (n, n) of the edges (i, j), without the diagonal: the
    plain reference the partition's hop counts are checked against."""
    ones = np.ones(2 * len(i))
    A = sp.csr_matrix((ones, (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n))
    A.data[:] = 1.0
    return A


def rotation_matrices(theta: FloatArray) -> FloatArray:
    """R(theta), shape (..., 2, 2)."""
    c, s = np.cos(theta), np.sin(theta)
    R = np.empty((*np.shape(theta), 2, 2))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = c, -s, s, c
    return R
