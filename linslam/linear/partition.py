"""Local anchors: rotations from anchored solves on hop cells of the graph, then aligned
(BEYOND THE PAPER; `RefineOptions.local_anchor_hops`).

An anchored solution is accurate near its anchor only: the anchored virtual-point solution
shrinks with the distance from its anchor, and far frames take their rotations from vectors
that are the sum of many loops' inconsistencies, so on large graphs some far edges' relative
rotations come out wrong by more than pi and the heading solve (`linslam.linear.headings`)
lands with those edges' multiples of 2 pi in the wrong basin. Here the graph is cut into
cells each within `radius` hops of its own seed (`hop_cells`), the headings of every cell
are solved anchored at its seed (`anchored_synchronisation` on the cell's edges: the complex
relaxation of the rotation measurements, the rotation-only counterpart of the anchored
virtual-point solve), and the cells' frames are then aligned by the same anchored solve on
the cell graph, whose edges average every crossing edge between two cells
(`local_anchor_headings`). `local_anchor_basin` runs the heading solve from both this estimate
and Procedure 9's and keeps the minimiser of lower rotation cost: the heading solve's result
depends only on the multiples of 2 pi its start gives, so where the two agree nothing changes.
`linslam.linear.backend.solve_linear` skips the global solve on such graphs and starts from the
local anchors' headings alone; `local_anchor_basin` serves a stage solved already.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, dijkstra

from linslam import se2
from linslam.graph import PoseGraph
from linslam.linear.headings import heading_solve, heading_weights, rotation_cost
from linslam.linear.sparse_solve import Solver, factorize
from linslam.linear.structure import Ordering, node_adjacency, node_ordering
from linslam.types import ComplexArray, FloatArray, IntArray


@dataclass(frozen=True)
class HopCells:
    """A partition of the nodes into connected cells, each around a seed."""

    cell: IntArray
    """Cell of each node (n,), 0..n_cells - 1; cell k is seeded at `seeds[k]`."""
    seeds: IntArray
    """Seed node of each cell (n_cells,), sorted."""
    hops: FloatArray
    """Hops from each node to its cell's seed (n,)."""
    first: int
    """The seed the cells were grown from."""

    @property
    def n_cells(self) -> int:
        """Number of cells."""
        return len(self.seeds)


def hops_from(A: sp.csr_matrix, root: int) -> FloatArray:
    """Hops from `root` to every node of the connected graph with adjacency `A`: the depths of
    its breadth-first tree, by pointer jumping (each round adds the depth of the ancestor
    reached so far and jumps to that ancestor's, so about log2 of the depth rounds)."""
    _, parent = breadth_first_order(A, root, directed=True, return_predecessors=True)
    up = parent.astype(np.int64)
    up[root] = root
    depth = np.ones(len(up), dtype=np.int64)  # hops to `up`, the parent to begin with
    depth[root] = 0
    while np.any(up != root):
        depth = depth + depth[up]
        up = up[up]
    return depth.astype(np.float64)


def hop_cells(graph: PoseGraph, first_seed: int, radius: int) -> HopCells:
    """Cells within `radius` hops of their seeds: the Voronoi cells (in hops) of a seed set
    grown by farthest insertion from `first_seed`, every cell whose farthest node is beyond
    `radius` adding that node as a seed each round, until none is. A node's cell is its
    nearest seed's by breadth-first search from all seeds at once, so every cell is connected
    (each node's shortest path to its seed stays in the cell)."""
    if radius < 1:
        raise ValueError(f"hop_cells: radius must be >= 1, got {radius}")
    # the ordering's cached node adjacency (a symmetric pattern: its CSC arrays are its CSR
    # arrays; the diagonal's self-loops change no hop count)
    M = node_adjacency(graph.i, graph.j, graph.n_poses)
    A = sp.csr_matrix((M.data, M.indices, M.indptr), shape=M.shape)
    seeds = np.array([first_seed], dtype=np.int64)
    hops = hops_from(A, first_seed)
    if hops.max() <= radius:  # the common case on small graphs: one breadth-first search
        return HopCells(np.zeros(graph.n_poses, dtype=np.int64), seeds, hops, first_seed)
    while True:
        hops, _, source = dijkstra(A, directed=True, indices=seeds, unweighted=True,
                                   min_only=True, return_predecessors=True)
        cell = np.searchsorted(seeds, source)
        # the farthest node of each cell: the last of its cell's run when sorted by hops
        order = np.lexsort((hops, cell))
        last = order[np.r_[np.flatnonzero(np.diff(cell[order])), len(order) - 1]]
        far = last[hops[last] > radius]
        if len(far) == 0:
            return HopCells(cell.astype(np.int64), seeds, hops, first_seed)
        seeds = np.union1d(seeds, far)


def anchored_synchronisation(
    i: IntArray,
    j: IntArray,
    angle: FloatArray,
    weight: FloatArray,
    n: int,
    fixed: IntArray,
    solver: Solver = "auto",
    what: str = "the anchored rotation synchronisation",
    order: IntArray | None = None,
) -> ComplexArray:
    """argmin over z (n,) of sum_e weight_e |z_j - e^{i angle_e} z_i|^2 with z = 1 at the
    `fixed` nodes (at least one in every connected component of the edges): one sparse
    Hermitian solve. Rotation-invariant: a common rotation of the frames multiplies the free
    z by it once the fixed nodes are turned the same way. Duplicate (i, j) pairs add up.
    `order` (a permutation of the n nodes): the elimination order, used as it is (no ordering
    of the solver's own); None: the solver orders the matrix."""
    r = se2.unit_complex(angle)
    is_fixed = np.zeros(n, dtype=bool)
    is_fixed[fixed] = True
    free = np.flatnonzero(~is_fixed) if order is None else order[~is_fixed[order]]
    index = np.full(n, -1, dtype=np.int64)
    index[free] = np.arange(len(free))
    fi, fj = is_fixed[i], is_fixed[j]
    both = ~fi & ~fj
    # M = sum_e w (e_j - r e_i)(e_j - r e_i)^H over the free unknowns, upper and lower parts
    ii, jj = index[i], index[j]
    rows = np.concatenate([ii[~fi], jj[~fj], jj[both], ii[both]])
    cols = np.concatenate([ii[~fi], jj[~fj], ii[both], jj[both]])
    vals = np.concatenate([weight[~fi], weight[~fj], -(weight * r)[both],
                           -(weight * np.conj(r))[both]]).astype(np.complex128)
    N = len(free)
    M = sp.csc_matrix((vals, (rows, cols)), shape=(N, N))
    # the fixed ends (z = 1) move to the right: z_j = r for i fixed, z_i = conj(r) for j fixed
    from_i, from_j = fi & ~fj, fj & ~fi
    to_j, to_i = (weight * r)[from_i], (weight * np.conj(r))[from_j]
    b = (np.bincount(jj[from_i], to_j.real, N) + 1j * np.bincount(jj[from_i], to_j.imag, N)
         + np.bincount(ii[from_j], to_i.real, N) + 1j * np.bincount(ii[from_j], to_i.imag, N))
    z = np.ones(n, dtype=np.complex128)
    z[free] = factorize(M, solver, what, preordered=order is not None).solve(b)
    return z


def local_anchor_headings(
    graph: PoseGraph, cells: HopCells, solver: Solver = "auto", ordering: Ordering = "auto"
) -> FloatArray:
    """Headings (n,) from local anchors: each of `cells` solved anchored at its seed on its own
    edges, the cells' frames aligned by the anchored solve of the cell graph (the first seed's
    cell held), each crossing edge one measurement of its two cells' relative rotation at the
    local headings. Weights: the headings' marginal information (`heading_weights`). The first
    seed keeps heading 0. The cells' system is block-diagonal; it is eliminated cell by cell,
    each cell's nodes in the graph's fill-reducing order (`structure.node_ordering`, which
    the later one-unknown-per-node solves share), so no ordering of its own is computed."""
    i, j, z = graph.i, graph.j, graph.measurement[:, 2]
    w = heading_weights(graph.information)
    ci, cj = cells.cell[i], cells.cell[j]
    inside = ci == cj
    order = node_ordering(i, j, graph.n_poses, ordering)
    order = order[np.argsort(cells.cell[order], kind="stable")]
    local = np.angle(anchored_synchronisation(
        i[inside], j[inside], z[inside], w[inside], graph.n_poses, cells.seeds, solver,
        "the local anchors' rotation synchronisation", order))
    if cells.n_cells == 1:
        return np.asarray(local, dtype=np.float64)
    cross = ~inside
    # theta = local + alpha[cell]: theta_j - theta_i = z measures alpha_cj - alpha_ci
    cell_angle = z[cross] - local[j[cross]] + local[i[cross]]
    held = np.array([cells.cell[cells.first]])
    alpha = np.angle(anchored_synchronisation(
        ci[cross], cj[cross], cell_angle, w[cross], cells.n_cells, held, solver,
        "the local anchors' cell alignment"))
    return np.asarray(se2.wrap_angle(local + alpha[cells.cell]), dtype=np.float64)


@dataclass(frozen=True)
class Basin:
    """The heading solve from the better of two rotation estimates."""

    theta: FloatArray
    """The heading solve's minimiser (n,) in the kept estimate's basin."""
    local_kept: bool
    """True when the local anchors' estimate was kept."""
    costs: tuple[float, float]
    """The rotation cost (`headings.rotation_cost`) of the minimiser from the given
    estimate, then from the local anchors' one."""
    n_cells: int
    """Cells of the partition."""


def local_anchor_basin(
    graph: PoseGraph,
    theta: FloatArray,
    anchor: int,
    radius: int,
    solver: Solver = "auto",
    ordering: Ordering = "auto",
    cells: HopCells | None = None,
) -> Basin | None:
    """The heading solve from `theta` and from the local anchors' headings within `radius`
    hops (`hop_cells` from `anchor`, turned to `theta`'s heading at the anchor), with one
    factorization, keeping the minimiser of lower
    rotation cost (`theta`'s on a tie: the two differ only when their multiples of 2 pi do).
    None when every node is within `radius` hops of `anchor`: the partition is one cell, whose
    anchored solve is the one `theta` already came from, and nothing is solved. `cells`:
    `hop_cells(graph, anchor, radius)` when the caller has it."""
    if cells is None or cells.first != anchor:
        cells = hop_cells(graph, anchor, radius)
    if cells.n_cells == 1:
        return None
    local = local_anchor_headings(graph, cells, solver, ordering)
    # in `theta`'s frame (the anchor's heading held where `theta` has it): with absolute GPS
    # rows that frame is the fixes', which the position solve needs
    local = se2.wrap_angle(local + (theta[anchor] - local[anchor]))
    solved = heading_solve(graph, np.stack([theta, local], axis=1), anchor, solver, ordering)
    costs = rotation_cost(graph, solved)
    kept = bool(costs[1] < costs[0])
    return Basin(solved[:, int(kept)], kept, (float(costs[0]), float(costs[1])), cells.n_cells)
