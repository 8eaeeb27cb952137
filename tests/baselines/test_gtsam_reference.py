"""GTSAM LM reaches the reference optima of DESIGN.md on the real data sets."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.gtsam_optim import GaussNewtonConfig, LMConfig, solve_gn, solve_lm
from linslam.cost import graph_cost
from linslam.io import read_graph
from tests.baselines.test_gtsam_graph import gtsam_error_without_prior

#: GTSAM graph.error at the optimum: full information, prior on pose 0, LM from a spanning tree
REFERENCE = {"intel.g2o": 22.502, "manhattan.g2o": 1774.5, "city10000.g2o": 255.99}


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_lm_reaches_the_reference_optimum(shared_data, name):
    graph = read_graph(shared_data / name)
    est = solve_lm(graph)
    assert est.status == "converged", est.message
    assert est.cost == pytest.approx(REFERENCE[name], rel=1e-3)
    # our numpy cost is GTSAM's error: the prior (at the anchor's initial pose) adds ~0
    assert est.diagnostics["edge_cost"] == pytest.approx(est.cost, rel=1e-9)
    assert graph_cost(graph, est.poses) == pytest.approx(
        gtsam_error_without_prior(graph, est.poses), rel=1e-12
    )
    h = np.array(est.cost_history)
    assert h[0] > 100 * h[-1] and np.all(np.diff(h) <= 0)


@pytest.mark.parametrize("name", ["intel.g2o", "manhattan.g2o"])
def test_gauss_newton_and_lago_lm_reach_it_too(shared_data, name):
    graph = read_graph(shared_data / name)
    assert solve_gn(graph, GaussNewtonConfig()).cost == pytest.approx(REFERENCE[name], rel=1e-3)
    with pytest.warns(UserWarning, match="diagonal"):  # real data: correlated information
        est = solve_lm(graph, LMConfig(initial="lago"), method="lago+lm")
    assert est.cost == pytest.approx(REFERENCE[name], rel=1e-3)
