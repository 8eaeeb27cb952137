"""The linear back-end on the real data sets (skipped when they are absent)."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

from linslam.cost import graph_cost
from linslam.linear.backend import solve_linear
from linslam.linear.config import best_preset, paper_preset
from linslam.linear.equations import build_edge_equations
from linslam.linear.sparse_solve import cholmod_available
from linslam.metrics import trajectory_error

io = pytest.importorskip("linslam.io")


@pytest.mark.skipif(not cholmod_available(), reason="scikit-sparse not installed")
def test_cholmod_and_scipy_agree_on_intel(shared_data):
    g = io.read_graph(shared_data / "intel.g2o")
    for base in (paper_preset(), best_preset()):
        a = solve_linear(g, dataclasses.replace(base, solver="cholmod"))
        b = solve_linear(g, dataclasses.replace(base, solver="scipy"))
        assert np.linalg.norm(a.poses - b.poses) <= 1e-8 * np.linalg.norm(a.poses)


@pytest.mark.slow
def test_building_the_city10000_equations_takes_under_50_ms(shared_data):
    g = io.read_graph(shared_data / "city10000.g2o")
    for form, variance in (("paper", "paper"), ("division_free", "propagated")):
        times = []
        for _ in range(15):
            t = time.perf_counter()
            build_edge_equations(g, 1.0, form, 1e-9, variance)  # type: ignore[arg-type]
            times.append(time.perf_counter() - t)
        assert min(times) < 0.050


def gtsam_optimum(graph):
    from linslam.optimum import best_known_optimum

    return best_known_optimum(graph, cache_dir=False).poses


@pytest.mark.slow
@pytest.mark.parametrize("name,f_star", [("intel", 22.502), ("manhattan", 1774.5)])
def test_best_preset_is_ten_times_more_accurate_than_the_paper(shared_data, name, f_star):
    pytest.importorskip("gtsam")
    g = io.read_graph(shared_data / f"{name}.g2o")
    opt = gtsam_optimum(g)
    assert graph_cost(g, opt) == pytest.approx(f_star, rel=1e-3)  # DESIGN.md's reference
    paper = solve_linear(g, paper_preset())
    best = solve_linear(g, best_preset())
    ate_paper = trajectory_error(paper.poses, opt).ate_rmse
    ate_best = trajectory_error(best.poses, opt).ate_rmse
    assert ate_best * 10 <= ate_paper
    # no estimate beats the optimum
    assert graph_cost(g, best.poses) >= graph_cost(g, opt) * (1 - 1e-9)
