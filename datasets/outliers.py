"""Vertigo-style false loop closures, labelled `EdgeKind.OUTLIER` so detection can be scored.

Policies (after Suenderhauf's Vertigo `generateDataset.py`):

- `random`: two poses anywhere in the graph;
- `local`: two poses at most `local_window` apart in index (a front-end confusing similar
  places a few metres apart);
- `group`: clusters of `group_size` mutually consistent false closures between consecutive pose
  pairs (a + k, b + k), all with the same wrong relative transform, as a front-end produces
  when it mistakes one whole stretch for another;
- `local-group`: groups whose first pair is local.

As in Vertigo, a false closure claims that the two poses nearly coincide: its measurement is
drawn from N(0, diag(measurement_sigma^2)) (default 0.3 m, 0.3 m, 10 degrees), once per group.
Pairs are never adjacent (b - a >= 2). When the graph has ground truth, a candidate group is
kept only if every edge of it is inconsistent with the truth: its chi-square at the truth
(r^T I r with r the cost residual) is at least `min_chi2` (default the 99.9 % point of chi2(3)).

How many: `count` outlier edges, or `ratio` times the number of loop closures
(`ratio_of="loops"`, the usual "outlier ratio" of robust SLAM papers) or of all edges
(`ratio_of="edges"`), rounded. Groups hold `group_size` edges except the last, which is cut so
the total is exact. Information: `like-inliers` copies the information of a random inlier loop
closure (odometry edge if the graph has none), once per group, so the outliers cannot be told
apart by their covariance, as with real front-ends; `fixed` uses `fixed_information` (upper
triangle, Vertigo's default 42.7 I).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from datasets.assemble import FloatArray, IntArray
from linslam import se2
from linslam.errors import InputError
from linslam.graph import EdgeKind, PoseGraph

OutlierPolicy = Literal["random", "local", "group", "local-group"]

#: 99.9 % point of chi2 with 3 degrees of freedom (scipy.stats.chi2.ppf(0.999, 3))
CHI2_3_999 = 16.26623619623813


@dataclass(frozen=True)
class OutlierConfig:
    """What false loop closures to inject."""

    policy: OutlierPolicy = "random"
    """random, local, group or local-group (module docstring)."""
    count: int | None = None
    """Number of outlier edges; overrides `ratio`."""
    ratio: float | None = None
    """Outlier edges per loop closure (or per edge, see `ratio_of`)."""
    ratio_of: Literal["loops", "edges"] = "loops"
    """What `ratio` is relative to: the inlier loop closures or all edges."""
    group_size: int = 10
    """Edges per group for the group policies."""
    local_window: int = 20
    """Largest index distance of a local pair (Vertigo: 20)."""
    measurement_sigma: tuple[float, float, float] = (0.3, 0.3, float(np.deg2rad(10.0)))
    """Standard deviations of the false measurement around the identity (x, y, theta)."""
    information: Literal["like-inliers", "fixed"] = "like-inliers"
    """Information of the outliers: a random inlier loop closure's, or `fixed_information`."""
    fixed_information: tuple[float, float, float, float, float, float] = (
        42.7, 0.0, 0.0, 42.7, 0.0, 42.7,
    )
    """Upper triangle I11 I12 I13 I22 I23 I33 for information="fixed"."""
    min_chi2: float = CHI2_3_999
    """Smallest chi-square at the truth of a kept outlier edge (needs truth; 0 disables)."""

    def __post_init__(self) -> None:
        if self.count is not None and self.count < 0:
            raise InputError(f"outliers: count must be >= 0, got {self.count}")
        if self.ratio is not None and not self.ratio >= 0:
            raise InputError(f"outliers: ratio must be >= 0, got {self.ratio!r}")
        if self.group_size < 1 or self.local_window < 2:
            raise InputError("outliers: need group_size >= 1 and local_window >= 2")
        if min(self.measurement_sigma) <= 0:
            raise InputError("outliers: measurement_sigma must be > 0")

    def n_outliers(self, graph: PoseGraph) -> int:
        """The number of outlier edges this config asks for on `graph`."""
        if self.count is not None:
            return self.count
        if self.ratio is None:
            return 0
        base = graph.n_edges if self.ratio_of == "edges" else int(
            np.sum(graph.kinds() == EdgeKind.LOOP)
        )
        return int(round(self.ratio * base))


def _info_matrix(u: tuple[float, ...]) -> FloatArray:
    a, b, c, d, e, f = u
    return np.array([[a, b, c], [b, d, e], [c, e, f]], dtype=np.float64)


def _candidates(
    n: int, g: int, k: int, config: OutlierConfig, rng: np.random.Generator
) -> tuple[IntArray, IntArray]:
    """k candidate first pairs (a, b), a < b - 1, with room for g consecutive pairs."""
    top = n - g  # a + g - 1 and b + g - 1 must stay below n
    if config.policy in ("local", "local-group"):
        a = rng.integers(0, max(top - 2, 1), size=k)
        b = a + rng.integers(2, config.local_window + 1, size=k)
        return a, b
    a = rng.integers(0, top, size=k)
    b = rng.integers(0, top, size=k)
    a, b = np.minimum(a, b), np.maximum(a, b)
    return a, np.where(b - a < 2, a + 2, b)


def inject_outliers(
    graph: PoseGraph,
    config: OutlierConfig,
    rng: np.random.Generator,
    truth: ArrayLike | None = None,
) -> PoseGraph:
    """The graph with false loop closures appended (labelled OUTLIER).

    `truth` defaults to `graph.truth`; without either, the consistency check is skipped.
    """
    total = config.n_outliers(graph)
    if total == 0:
        return graph
    n = graph.n_poses
    grouped = config.policy in ("group", "local-group")
    g = config.group_size if grouped else 1
    n_groups = -(-total // g)
    if n < g + 3:
        raise InputError(f"outliers: graph with {n} poses is too small for groups of {g}")
    T = graph.truth if truth is None else np.asarray(truth, np.float64)
    kinds = graph.kinds()
    inlier_pool = np.flatnonzero(kinds == EdgeKind.LOOP)
    if len(inlier_pool) == 0:
        inlier_pool = np.flatnonzero(kinds != EdgeKind.OUTLIER)
    offsets = np.arange(g)
    chosen_a: list[IntArray] = []
    chosen_z: list[FloatArray] = []
    chosen_I: list[FloatArray] = []
    have = 0
    for _ in range(50):  # rejection rounds; each is vectorised over many candidates
        k = 4 * (n_groups - have) + 16
        a, b = _candidates(n, g, k, config, rng)
        z = rng.normal(0.0, 1.0, size=(k, 3)) * np.asarray(config.measurement_sigma)
        z[:, 2] = se2.wrap_angle(z[:, 2])
        if config.information == "fixed":
            info = np.broadcast_to(_info_matrix(config.fixed_information), (k, 3, 3))
        else:
            info = graph.information[rng.choice(inlier_pool, size=k)]
        ok = b + g - 1 < n
        if T is not None and config.min_chi2 > 0:
            ia = a[:, None] + offsets  # (k, g) edges of each candidate group
            ib = b[:, None] + offsets
            T_ab = se2.between(T[np.minimum(ia, n - 1)], T[np.minimum(ib, n - 1)])
            r = se2.log(se2.between(z[:, None, :], T_ab))
            chi2 = np.einsum("kgi,kij,kgj->kg", r, info, r)
            ok &= chi2.min(axis=1) >= config.min_chi2
        sel = np.flatnonzero(ok)[: n_groups - have]
        chosen_a.append(np.stack([a[sel], b[sel]], axis=1))
        chosen_z.append(z[sel])
        chosen_I.append(np.asarray(info)[sel])
        have += len(sel)
        if have == n_groups:
            break
    else:
        raise InputError(
            f"outliers: found only {have} of {n_groups} {config.policy} groups inconsistent "
            f"with the truth on {graph.name or 'the graph'}; lower min_chi2 or the count"
        )
    pairs = np.concatenate(chosen_a)
    z = np.concatenate(chosen_z)
    info = np.concatenate(chosen_I)
    i = (pairs[:, :1] + offsets).reshape(-1)[:total]
    j = (pairs[:, 1:] + offsets).reshape(-1)[:total]
    meas = np.repeat(z, g, axis=0)[:total]
    inf = np.repeat(info, g, axis=0)[:total]
    return graph.replace(
        i=np.concatenate([graph.i, i]),
        j=np.concatenate([graph.j, j]),
        measurement=np.concatenate([graph.measurement, meas]),
        information=np.concatenate([graph.information, inf]),
        kind=np.concatenate([kinds, np.full(total, EdgeKind.OUTLIER, dtype=np.int8)]),
    )
