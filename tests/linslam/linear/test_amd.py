"""libamd's ordering called directly: a permutation with CHOLMOD's AMD fill, and the fallback
to CHOLMOD's analysis without the library."""

from __future__ import annotations

import numpy as np
import pytest

from linslam.linear import amd, structure
from linslam.linear.sparse_solve import cholmod_available
from tests.linslam.linear.builders import grid_with_loops
from tests.linslam.linear.test_structure import dense_factor_flops

needs_amd = pytest.mark.skipif(amd.amd_library() is None or not cholmod_available(),
                               reason="libamd or scikit-sparse not installed")


@needs_amd
def test_amd_orders_the_node_graph_with_cholmods_amd_fill():
    g = grid_with_loops(10, 13)
    A = structure.node_adjacency(g.i, g.j, g.n_poses)
    perm = amd.amd_order(A)
    assert perm is not None and perm.dtype == np.int64
    assert np.array_equal(np.sort(perm), np.arange(g.n_poses))
    reference = structure._cholmod.analyze(A, mode="simplicial", ordering_method="amd").P()
    assert (dense_factor_flops(g.i, g.j, g.n_poses, perm)
            == dense_factor_flops(g.i, g.j, g.n_poses, reference))
    # a fill-reducing order: far below the natural order's on a lattice with revisits
    assert (dense_factor_flops(g.i, g.j, g.n_poses, perm)
            < 0.5 * dense_factor_flops(g.i, g.j, g.n_poses, np.arange(g.n_poses)))


@needs_amd
def test_node_ordering_falls_back_to_cholmods_analysis_without_libamd(monkeypatch):
    g = grid_with_loops(8, 9)
    structure.clear_caches()
    direct = structure.node_ordering(g.i, g.j, g.n_poses, "amd")
    monkeypatch.setattr(structure, "amd_order", lambda A: None)
    structure.clear_caches()
    fallback = structure.node_ordering(g.i, g.j, g.n_poses, "amd")
    reference = structure._cholmod.analyze(structure.node_adjacency(g.i, g.j, g.n_poses),
                                           mode="simplicial", ordering_method="amd").P()
    assert np.array_equal(fallback, reference)
    assert (dense_factor_flops(g.i, g.j, g.n_poses, direct)
            == dense_factor_flops(g.i, g.j, g.n_poses, fallback))
    structure.clear_caches()


def test_amd_order_is_none_without_the_library(monkeypatch):
    monkeypatch.setattr(amd, "amd_library", lambda: None)
    g = grid_with_loops(4, 5)
    assert amd.amd_order(structure.node_adjacency(g.i, g.j, g.n_poses)) is None


@needs_amd
def test_libamd_is_found_by_search_when_its_sonames_do_not_load(monkeypatch):
    monkeypatch.setattr(amd, "SONAMES", ("libamd-not-installed.so.0",))
    amd.amd_library.cache_clear()
    try:
        assert amd.amd_library() is not None  # ctypes.util.find_library's search
        monkeypatch.setattr(amd.ctypes.util, "find_library", lambda name: None)
        amd.amd_library.cache_clear()
        assert amd.amd_library() is None
    finally:
        amd.amd_library.cache_clear()
