"""The pose-graph model: `PoseGraph`, its edge labels and GPS fixes, and its validation.

A `PoseGraph` holds n poses indexed 0..n-1 and m edges as arrays. Edge e says that the pose of
`j[e]` in the frame of `i[e]` was measured as `measurement[e]` = (dx, dy, dtheta), with 3x3
information `information[e]` (order x, y, theta). Files may use any vertex ids; readers remap
them to 0..n-1 and keep the original ids in `vertex_ids`, so writers give them back.

Construction validates everything a back-end relies on and raises `GraphError` (an
`InputError`) naming the offending edge, so readers can point at the file line.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, shortest_path

from linslam.errors import GraphError
from linslam.types import BoolArray, FloatArray, IntArray


class EdgeKind(enum.IntEnum):
    """What an edge is: the labels of the `edge,kind` CSV."""

    ODOMETRY = 0
    LOOP = 1
    OUTLIER = 2

    @property
    def label(self) -> str:
        return self.name.lower()

    @classmethod
    def parse(cls, text: str) -> EdgeKind:
        try:
            return cls[text.strip().upper()]
        except KeyError:
            raise ValueError(
                f"unknown edge kind {text!r} (expected odometry, loop or outlier)"
            ) from None


@dataclass(frozen=True, eq=False)
class GpsFixes:
    """GPS fixes attached to poses.

    Geodetic fixes carry `lat`/`lon` in degrees; a back-end works in a planar frame obtained by
    projecting them (`linslam.geo`). `planar`, when given, holds positions already in the graph's
    planar frame (metres) and is what back-ends use directly.
    """

    node: IntArray
    """Pose index (0..n-1) of each fix, shape (k,)."""
    lat: FloatArray
    """Latitude in degrees, shape (k,)."""
    lon: FloatArray
    """Longitude in degrees, shape (k,)."""
    sigma_m: FloatArray
    """Standard deviation of each fix's horizontal error in metres, shape (k,)."""
    planar: FloatArray | None = None
    """Optional (k, 2) positions in the planar frame of the graph, in metres."""

    def __post_init__(self) -> None:
        k = len(self.node)
        for name in ("lat", "lon", "sigma_m"):
            arr = getattr(self, name)
            if arr.shape != (k,):
                raise GraphError(f"GPS {name} has shape {arr.shape}, expected ({k},)")
            if not np.all(np.isfinite(arr)):
                raise GraphError(f"GPS {name} has a non-finite value")
        if np.any(self.sigma_m <= 0):
            bad = int(np.flatnonzero(self.sigma_m <= 0)[0])
            raise GraphError(f"GPS fix {bad} has sigma_m {self.sigma_m[bad]!r} <= 0")
        if self.planar is not None and self.planar.shape != (k, 2):
            raise GraphError(f"GPS planar has shape {self.planar.shape}, expected ({k}, 2)")

    def __len__(self) -> int:
        return len(self.node)


def _as_float(a: object, shape: tuple[int, ...], name: str) -> FloatArray:
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.shape != shape:
        raise GraphError(f"{name} has shape {arr.shape}, expected {shape}")
    return arr


@dataclass(frozen=True, eq=False)
class PoseGraph:
    """An SE(2) pose graph with optional truth, labels, initial guess and GPS fixes."""

    n_poses: int
    """Number of poses n; poses are indexed 0..n-1."""
    i: IntArray
    """Source pose of each edge, shape (m,)."""
    j: IntArray
    """Target pose of each edge, shape (m,)."""
    measurement: FloatArray
    """Pose of j in the frame of i as (dx, dy, dtheta), shape (m, 3)."""
    information: FloatArray
    """Information matrix of each measurement (order x, y, theta), shape (m, 3, 3), SPD."""
    vertex_ids: IntArray | None = None
    """Original vertex id of each pose as written in the file, shape (n,); None means 0..n-1."""
    initial: FloatArray | None = None
    """Poses given by the file's vertex lines, shape (n, 3); None when the file has none."""
    truth: FloatArray | None = None
    """Ground-truth poses, shape (n, 3), for generated graphs."""
    kind: NDArray[np.int8] | None = None
    """`EdgeKind` code of each edge, shape (m,); None means derived from indices (see kinds())."""
    gps: GpsFixes | None = None
    """GPS fixes attached to poses, if any."""
    fixed: IntArray | None = None
    """Poses fixed by the file (g2o `FIX`), as indices; the first is the default anchor."""
    name: str = ""
    """Where the graph came from (file name or generator), for messages and reports."""
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = int(self.n_poses)
        object.__setattr__(self, "n_poses", n)
        if n < 1:
            raise GraphError("graph has no poses")
        # private read-only copies: the edge list is the key of the solvers' structure caches
        # (`linslam.linear.structure.edges_key` remembers its digest by the array objects)
        i = np.array(self.i, dtype=np.int64)
        j = np.array(self.j, dtype=np.int64)
        i.setflags(write=False)
        j.setflags(write=False)
        m = len(i)
        if j.shape != (m,) or i.ndim != 1:
            raise GraphError(f"edge arrays i {i.shape} and j {j.shape} differ")
        object.__setattr__(self, "i", i)
        object.__setattr__(self, "j", j)
        meas = _as_float(self.measurement, (m, 3), "measurement")
        info = _as_float(self.information, (m, 3, 3), "information")
        object.__setattr__(self, "measurement", meas)
        object.__setattr__(self, "information", info)
        for name, shape in (("initial", (n, 3)), ("truth", (n, 3))):
            val = getattr(self, name)
            if val is not None:
                arr = _as_float(val, shape, name)
                if not np.all(np.isfinite(arr)):
                    bad = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
                    raise GraphError(f"{name} pose {bad} is not finite")
                object.__setattr__(self, name, arr)
        if self.vertex_ids is not None:
            ids = np.ascontiguousarray(self.vertex_ids, dtype=np.int64)
            if ids.shape != (n,):
                raise GraphError(f"vertex_ids has shape {ids.shape}, expected ({n},)")
            if len(np.unique(ids)) != n:
                raise GraphError("duplicate vertex ids")
            object.__setattr__(self, "vertex_ids", ids)
        if self.kind is not None:
            kind = np.ascontiguousarray(self.kind, dtype=np.int8)
            if kind.shape != (m,):
                raise GraphError(f"kind has shape {kind.shape}, expected ({m},)")
            if np.any((kind < 0) | (kind > 2)):
                raise GraphError("edge kind codes must be 0 (odometry), 1 (loop) or 2 (outlier)")
            object.__setattr__(self, "kind", kind)
        if self.fixed is not None:
            fixed = np.ascontiguousarray(self.fixed, dtype=np.int64)
            if np.any((fixed < 0) | (fixed >= n)):
                raise GraphError("a fixed pose index is out of range")
            object.__setattr__(self, "fixed", fixed)
        if self.gps is not None and len(self.gps):
            if np.any((self.gps.node < 0) | (self.gps.node >= n)):
                bad = int(np.flatnonzero((self.gps.node < 0) | (self.gps.node >= n))[0])
                raise GraphError(f"GPS fix {bad} names pose {self.gps.node[bad]}, out of range")
        validate_edges(n, i, j, meas, info)

    # ----- derived quantities ---------------------------------------------------------------

    @property
    def n_edges(self) -> int:
        return len(self.i)

    @property
    def ids(self) -> IntArray:
        """Original vertex ids (0..n-1 when the file used those)."""
        return self.vertex_ids if self.vertex_ids is not None else np.arange(self.n_poses)

    def kinds(self) -> NDArray[np.int8]:
        """Edge kinds: the stored labels, or odometry for j = i + 1 and loop otherwise."""
        if self.kind is not None:
            return self.kind
        return np.where(self.j == self.i + 1, EdgeKind.ODOMETRY, EdgeKind.LOOP).astype(np.int8)

    @property
    def anchor(self) -> int:
        """The pose a solver fixes by default: the first `FIX`ed pose, else pose 0."""
        return int(self.fixed[0]) if self.fixed is not None and len(self.fixed) else 0

    def central_pose(self) -> int:
        """A pose near the centre of the graph in hops (of the anchor's component), from five
        O(n + m) breadth-first searches (cached): from the anchor to the farthest pose s_1,
        then farthest-point sampling of s_2..s_4 (each the pose farthest from those chosen,
        ties to the largest total distance; s_1 and s_2 nearly span the diameter, as in a
        double sweep); the result minimises the largest distance to s_1..s_4 (ties: the
        total). The middle of s_1-s_2 alone is not central on a grid: every pose of the
        anti-diagonal is as far from two opposite corners."""
        if "central_pose" not in self._cache:
            n = self.n_poses
            adj = coo_matrix((np.ones(self.n_edges), (self.i, self.j)), shape=(n, n)).tocsr()

            def hops(source: int) -> FloatArray:
                d = shortest_path(adj, directed=False, unweighted=True, indices=source)
                return np.where(np.isfinite(d), d, -1.0)  # -1: another component

            # integer hop counts: lexicographic keys as key_1 * (4 n + 1) + key_2, exact
            big = 4.0 * n + 1.0
            d_anchor = hops(self.anchor)
            other = d_anchor < 0
            nearest, total, reach = d_anchor, np.zeros(n), np.zeros(n)
            for k in range(4):
                d = hops(int(np.argmax(nearest * big + total)))
                nearest = d if k == 0 else np.minimum(nearest, d)
                total, reach = total + d, np.maximum(reach, d)
            reach[other] = np.inf
            self._cache["central_pose"] = int(np.argmin(reach * big + total))
        return int(self._cache["central_pose"])

    def components(self) -> tuple[int, IntArray]:
        """(number of connected components, component label of each pose)."""
        if "components" not in self._cache:
            n = self.n_poses
            adj = coo_matrix((np.ones(self.n_edges), (self.i, self.j)), shape=(n, n))
            self._cache["components"] = connected_components(adj, directed=False)
        return self._cache["components"]

    def component_sizes(self) -> IntArray:
        """Sizes of the connected components, largest first."""
        _, labels = self.components()
        return np.sort(np.bincount(labels))[::-1]

    def duplicate_edges(self) -> IntArray:
        """Indices of edges repeating an earlier edge exactly (pair, measurement, information)."""
        return self.duplicates()[0]

    def duplicates(self) -> tuple[IntArray, IntArray]:
        """(edges repeating an earlier edge exactly, the first edge each repeats), in order."""
        if self.n_edges == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        rows = np.concatenate(
            [self.i[:, None], self.j[:, None], self.measurement, self.information.reshape(-1, 9)],
            axis=1,
        )
        _, first, inverse = np.unique(rows, axis=0, return_index=True, return_inverse=True)
        dup = np.ones(self.n_edges, dtype=bool)
        dup[first] = False
        repeats = np.flatnonzero(dup)
        return repeats, first[inverse.reshape(-1)[repeats]].astype(np.int64)

    def edge_lines(self) -> IntArray | None:
        """The 1-based line of each edge in the file the graph was read from, for messages;
        None for a graph not read from a file (kept through `with_edges` and `replace`)."""
        return self._cache.get("edge_lines")

    def remember_edge_lines(self, lines: IntArray) -> None:
        """Record the file line of each edge (readers call this); see `edge_lines`."""
        lines = np.asarray(lines, dtype=np.int64)
        if lines.shape != (self.n_edges,):
            raise GraphError(f"edge lines have shape {lines.shape}, expected ({self.n_edges},)")
        self._cache["edge_lines"] = lines

    def with_edges(self, keep: BoolArray | IntArray) -> PoseGraph:
        """A copy keeping only the selected edges (a boolean mask or indices)."""
        sel = keep if isinstance(keep, np.ndarray) else np.asarray(keep)
        lines = self.edge_lines()
        return replace(
            self,
            i=self.i[sel],
            j=self.j[sel],
            measurement=self.measurement[sel],
            information=self.information[sel],
            kind=None if self.kind is None else self.kind[sel],
            _cache={} if lines is None else {"edge_lines": lines[sel]},
        )

    def replace(self, **changes: object) -> PoseGraph:
        """A validated copy with some fields changed (edge lines kept when the edges are)."""
        lines = self.edge_lines()
        same_edges = not {"i", "j", "measurement", "information"} & set(changes)
        cache = {"edge_lines": lines} if lines is not None and same_edges else {}
        return replace(self, _cache=cache, **changes)  # type: ignore[arg-type]


MAX_INFORMATION_CONDITION = 1e12
"""Largest condition number (largest / smallest eigenvalue) accepted for an information matrix.

Several back-ends invert the information (the linear back-end's equation variances, LAGO's
diagonal sigmas, the EKF's covariances); at a condition number of 1e12 the inverse keeps only
about 4 of double precision's 16 digits, and beyond it an eigenvalue computed as positive may
not be. Such matrices are refused as ill-conditioned (with the condition number) rather than
solved to a result that cannot be trusted."""


def validate_edges(
    n: int, i: IntArray, j: IntArray, measurement: FloatArray, information: FloatArray
) -> None:
    """Raise `GraphError` (with the edge index) for the first edge that breaks the rules:
    an end that is not a pose, a self-loop, a non-finite value, a non-symmetric information
    matrix, one that is not positive definite (smallest eigenvalue <= 0) or one whose condition
    number is at least `MAX_INFORMATION_CONDITION`."""
    m = len(i)
    if m == 0:
        return
    out = (i < 0) | (i >= n) | (j < 0) | (j >= n)
    if out.any():
        e = int(np.flatnonzero(out)[0])
        raise GraphError(f"edge {i[e]}-{j[e]} names a pose that does not exist", edge=e)
    loops = i == j
    if loops.any():
        e = int(np.flatnonzero(loops)[0])
        raise GraphError(f"edge {i[e]}-{j[e]} is a self-loop", edge=e)
    bad = ~np.isfinite(measurement).all(axis=1)
    if bad.any():
        e = int(np.flatnonzero(bad)[0])
        raise GraphError(f"edge {i[e]}-{j[e]} has a non-finite measurement", edge=e)
    bad = ~np.isfinite(information).reshape(m, 9).all(axis=1)
    if bad.any():
        e = int(np.flatnonzero(bad)[0])
        raise GraphError(f"edge {i[e]}-{j[e]} has a non-finite information matrix", edge=e)
    asym = np.abs(information - information.transpose(0, 2, 1)).reshape(m, 9).max(axis=1)
    scale = np.abs(information).reshape(m, 9).max(axis=1)
    bad = asym > 1e-9 * np.maximum(scale, 1.0)
    if bad.any():
        e = int(np.flatnonzero(bad)[0])
        raise GraphError(f"edge {i[e]}-{j[e]} has a non-symmetric information matrix", edge=e)
    eig = np.linalg.eigvalsh(information)
    eig_min, eig_max = eig[:, 0], eig[:, -1]
    bad = ~(eig_min > 0)
    if bad.any():
        e = int(np.flatnonzero(bad)[0])
        raise GraphError(
            f"edge {i[e]}-{j[e]} information matrix is not positive definite "
            f"(smallest eigenvalue {eig_min[e]:.3g})",
            edge=e,
        )
    with np.errstate(over="ignore"):
        condition = eig_max / eig_min
    bad = ~(condition < MAX_INFORMATION_CONDITION)
    if bad.any():
        e = int(np.flatnonzero(bad)[0])
        raise GraphError(
            f"edge {i[e]}-{j[e]} information matrix is ill-conditioned (condition number "
            f"{condition[e]:.3g} >= {MAX_INFORMATION_CONDITION:.0e}; eigenvalues "
            f"{eig_min[e]:.3g} .. {eig_max[e]:.3g})",
            edge=e,
        )


def require_connected(graph: PoseGraph, method: str) -> None:
    """Raise `SolverInputError` naming the component sizes when the graph is disconnected."""
    from linslam.errors import SolverInputError

    count, _ = graph.components()
    if count > 1:
        sizes = graph.component_sizes()
        shown = ", ".join(str(s) for s in sizes[:8]) + (", ..." if count > 8 else "")
        raise SolverInputError(
            f"{method}: graph {graph.name or ''} is disconnected: {count} components of sizes "
            f"{shown} poses; solve each component separately"
        )
