"""Spanning-tree initial guess: compose measurements along a tree of the graph.

The tree is a minimum spanning tree in which odometry edges are cheaper than loop closures, so
the odometry chain is followed wherever it exists and loop closures bridge the places where it
breaks. Poses are then composed from the root by pointer jumping (log2(depth) vectorised rounds),
not by a Python walk over the nodes.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree

from linslam import se2
from linslam.graph import EdgeKind, PoseGraph
from linslam.types import FloatArray


def spanning_tree_edges(graph: PoseGraph, root: int | None = None) -> tuple[NDArray, NDArray]:
    """(parent of each pose, edge index joining it to its parent); -1 for roots.

    Each connected component is rooted at its smallest pose index, the graph's anchor for its
    own component.
    """
    n, m = graph.n_poses, graph.n_edges
    parent = np.full(n, -1, dtype=np.int64)
    parent_edge = np.full(n, -1, dtype=np.int64)
    if m == 0:
        return parent, parent_edge
    lo = np.minimum(graph.i, graph.j)
    hi = np.maximum(graph.i, graph.j)
    kinds = graph.kinds()
    # odometry edges cost 1, others 2; the index breaks ties so every weight is unique
    weight = np.where(kinds == EdgeKind.ODOMETRY, 1.0, 2.0) + np.arange(m) / (2.0 * m)
    key = lo * n + hi
    order = np.lexsort((weight, key))
    first = np.ones(m, dtype=bool)
    first[1:] = key[order][1:] != key[order][:-1]
    best = order[first]  # the cheapest edge of each pose pair
    W = coo_matrix((weight[best], (lo[best], hi[best])), shape=(n, n)).tocsr()
    tree = minimum_spanning_tree(W).tocoo()
    best_key = key[best]
    key_sort = np.argsort(best_key)
    # a virtual pose n joined to the root of every component: one BFS roots the whole forest
    first_root = graph.anchor if root is None else root
    _, labels = graph.components()
    comp_roots = np.unique(labels, return_index=True)[1]
    comp_roots[labels[first_root]] = first_root
    rows = np.concatenate([tree.row, np.full(len(comp_roots), n)])
    cols = np.concatenate([tree.col, comp_roots])
    forest = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n + 1, n + 1)).tocsr()
    _, pred = breadth_first_order(forest, n, directed=False)
    pred = pred[:n]
    parent[:] = np.where((pred >= 0) & (pred < n), pred, -1)
    child = np.flatnonzero(parent >= 0)
    ck = np.minimum(child, parent[child]) * n + np.maximum(child, parent[child])
    pos = np.searchsorted(best_key[key_sort], ck)
    parent_edge[child] = best[key_sort[pos]]
    return parent, parent_edge


def spanning_tree_guess(graph: PoseGraph, root: int | None = None) -> FloatArray:
    """Initial poses (n, 3) by composing measurements along the spanning tree.

    The root of each component sits at the origin; in the anchor's component that is the
    anchor pose (the file's own pose for the anchor when the file gives one).
    """
    parent, parent_edge = spanning_tree_edges(graph, root)
    n = graph.n_poses
    # T_parent_child for every non-root pose; identity for roots
    T_up = np.zeros((n, 3))
    child = np.flatnonzero(parent >= 0)
    e = parent_edge[child]
    z = graph.measurement[e]
    forward = graph.i[e] == parent[child]
    T_up[child] = np.where(forward[:, None], z, se2.inverse(z))
    anc = np.where(parent >= 0, parent, np.arange(n))
    # pointer jumping: T_up[v] becomes the pose of v in the frame of anc[v], anc[v] -> root
    while True:
        active = anc != anc[anc]
        if not active.any():
            break
        a = anc[active]
        T_up[active] = se2.compose(T_up[a], T_up[active])
        anc[active] = anc[a]
    anchor = graph.anchor if root is None else root
    if graph.initial is not None:
        return se2.compose(graph.initial[anchor], T_up)
    return T_up
