"""PoseGraph validation, components, duplicates, remapped ids."""

from __future__ import annotations

import numpy as np
import pytest

from linslam.errors import GraphError, SolverError
from linslam.graph import EdgeKind, GpsFixes, PoseGraph, require_connected


def chain(n=4):
    i, j = np.arange(n - 1), np.arange(1, n)
    z = np.tile([1.0, 0.0, 0.1], (n - 1, 1))
    return i, j, z, np.tile(np.eye(3), (n - 1, 1, 1))


def test_valid_chain():
    g = PoseGraph(4, *chain())
    assert g.n_edges == 3 and g.components()[0] == 1
    assert np.array_equal(g.kinds(), [EdgeKind.ODOMETRY] * 3)
    assert np.array_equal(g.ids, np.arange(4))


@pytest.mark.parametrize(
    "mutate, text",
    [
        (lambda i, j, z, I: (i, np.array([1, 2, 9]), z, I), "does not exist"),
        (lambda i, j, z, I: (i, np.array([0, 2, 3]), z, I), "self-loop"),
        (lambda i, j, z, I: (i, j, np.where(np.eye(3)[:1].repeat(3, 0) > 0, np.nan, z), I),
         "non-finite measurement"),
        (lambda i, j, z, I: (i, j, z, I * np.array([1, 1, -1])[None, :, None]),
         "not symmetric|not positive definite"),
        (lambda i, j, z, I: (i, j, z, np.where(np.eye(3) > 0, 1.0, 0.0) * [1, 1, 0] + 0 * I),
         "not positive definite"),
    ],
)
def test_invalid_edges_raise_with_edge_index(mutate, text):
    with pytest.raises(GraphError, match=text) as info:
        PoseGraph(4, *mutate(*chain()))
    assert info.value.edge is not None


def test_nonsymmetric_information():
    i, j, z, info = chain()
    info = info.copy()
    info[1, 0, 1] = 0.5
    with pytest.raises(GraphError, match="non-symmetric") as err:
        PoseGraph(4, i, j, z, info)
    assert err.value.edge == 1


def test_inf_information():
    i, j, z, info = chain()
    info = info.copy()
    info[2, 2, 2] = np.inf
    with pytest.raises(GraphError, match="non-finite information") as err:
        PoseGraph(4, i, j, z, info)
    assert err.value.edge == 2


def test_duplicate_vertex_ids():
    with pytest.raises(GraphError, match="duplicate vertex ids"):
        PoseGraph(4, *chain(), vertex_ids=np.array([0, 5, 5, 7]))


def test_components_and_refusal():
    i = np.array([0, 2, 3])
    j = np.array([1, 3, 4])
    z = np.tile([1.0, 0, 0], (3, 1))
    g = PoseGraph(5, i, j, z, np.tile(np.eye(3), (3, 1, 1)))
    assert g.components()[0] == 2
    assert list(g.component_sizes()) == [3, 2]
    with pytest.raises(SolverError, match="2 components of sizes 3, 2"):
        require_connected(g, "test")


def test_duplicate_edges_found():
    i, j, z, info = chain()
    g = PoseGraph(4, np.r_[i, 1], np.r_[j, 2], np.r_[z, z[1:2]], np.r_[info, info[1:2]])
    assert list(g.duplicate_edges()) == [3]
    z_other = np.r_[z, z[1:2] + 0.01]
    parallel = PoseGraph(4, np.r_[i, 1], np.r_[j, 2], z_other, np.r_[info, info[:1]])
    assert len(parallel.duplicate_edges()) == 0
    assert g.with_edges(np.array([True, True, True, False])).n_edges == 3


def test_gps_validation():
    with pytest.raises(GraphError, match="sigma_m"):
        GpsFixes(np.array([0]), np.array([30.0]), np.array([120.0]), np.array([0.0]))
    gps = GpsFixes(np.array([7]), np.array([30.0]), np.array([120.0]), np.array([1.0]))
    with pytest.raises(GraphError, match="out of range"):
        PoseGraph(4, *chain(), gps=gps)


def test_kind_labels_override():
    kind = np.array([0, 2, 1], dtype=np.int8)
    g = PoseGraph(4, *chain(), kind=kind)
    assert np.array_equal(g.kinds(), kind)
    assert EdgeKind.parse("outlier") == EdgeKind.OUTLIER
    with pytest.raises(ValueError):
        EdgeKind.parse("bogus")


def test_ill_conditioned_information_is_named_with_its_condition_number():
    i, j, z, info = chain()
    info = info.copy()
    info[2] = np.diag([1e12, 1.0, 1.0])
    with pytest.raises(GraphError, match=r"ill-conditioned \(condition number 1e\+12") as err:
        PoseGraph(4, i, j, z, info)
    assert err.value.edge == 2 and "not positive definite" not in str(err.value)
    info[2] = np.diag([1e11, 1.0, 1.0])  # below the limit: accepted
    assert PoseGraph(4, i, j, z, info).n_edges == 3
    info[2] = np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # eigenvalue -1
    with pytest.raises(GraphError, match=r"not positive definite \(smallest eigenvalue -1\)"):
        PoseGraph(4, i, j, z, info)


def test_duplicates_name_the_edge_each_repeats_and_lines_follow_the_edges():
    i, j, z, info = chain()
    g = PoseGraph(4, np.r_[i, 1, 0], np.r_[j, 2, 1], np.r_[z, z[1:2], z[:1]],
                  np.r_[info, info[1:2], info[:1]])
    repeats, first = g.duplicates()
    assert list(repeats) == [3, 4] and list(first) == [1, 0]
    assert g.edge_lines() is None
    g.remember_edge_lines(np.array([10, 11, 12, 20, 21]))
    assert list(g.with_edges(np.array([0, 3])).edge_lines()) == [10, 20]
    assert list(g.replace(name="x").edge_lines()) == [10, 11, 12, 20, 21]
    assert g.replace(measurement=g.measurement + 1e-3).edge_lines() is None
    with pytest.raises(GraphError, match="edge lines"):
        g.remember_edge_lines(np.array([1, 2]))


def test_central_pose_is_near_the_graph_centre():
    import scipy.sparse as sp
    from scipy.sparse.csgraph import shortest_path

    from tests.linslam.linear.builders import chain, grid_with_loops, tree_with_chords

    rng = np.random.default_rng(0)
    assert chain(21, rng).central_pose() == 10
    assert chain(20, rng).central_pose() in (9, 10)
    for g in (grid_with_loops(5, 5), grid_with_loops(6, 9), tree_with_chords(300, 100, rng)):
        n = g.n_poses
        adj = sp.coo_matrix((np.ones(g.n_edges), (g.i, g.j)), shape=(n, n))
        eccentricity = shortest_path(adj, directed=False, unweighted=True).max(axis=1)
        assert eccentricity[g.central_pose()] == eccentricity.min()  # the radius
    # a second component does not move it: a 21-pose chain plus a separate edge
    two = chain(23, rng).with_edges(np.r_[np.arange(20), 21])
    assert two.central_pose() == 10
