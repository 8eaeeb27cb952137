"""Why the earlier linear-best (L = 30, the paper's scalar variance) is metres off on
manhattan.g2o while L = 100 is not (the `knobs` experiment's finding), as a check of the
mechanism on the real file.

manhattan.g2o has 862 loop closures between poses less than 0.1 m apart whose translation
information is nearly singular (eigenvalues ~44 and 1e5-6e6). The scalar ("paper") edge
variance cannot express that; the linear stage's rotations are then far enough off that the
one Gauss-Newton step is cut to 1/8 and most of the error stays. Giving those edges ordinary
odometry information removes the failure: the same preset is then accurate and its step is
taken in full. Several Gauss-Newton steps from the L = 30 estimate reach the optimum, so it lies
in the optimum's basin: one step is the limit, not the start.
"""

from __future__ import annotations

import numpy as np
import pytest

from linslam import io
from linslam.linear.backend import solve_linear
from linslam.linear.config import LinearConfig
from linslam.linear.gauss_newton import gauss_newton_step
from linslam.metrics import trajectory_error


def near_coincident_anisotropic(g):
    loop = np.abs(g.j - g.i) != 1
    t = np.hypot(g.measurement[:, 0], g.measurement[:, 1])
    ev = np.linalg.eigvalsh(g.information[:, :2, :2])
    return loop & (t < 0.1) & (ev[:, 1] > 100 * ev[:, 0])


def old_best_preset() -> LinearConfig:
    """linear-best before it was re-chosen: L = 30, scalar variance, one Gauss-Newton step."""
    return LinearConfig(axis_length=30.0, equation_form="division_free", edge_variance="paper",
                        position_refinement="gauss-newton", gauss_newton_steps=1)


def optimum(graph):
    from linslam.optimum import best_known_optimum

    return best_known_optimum(graph, cache_dir=False).poses


@pytest.mark.slow
def test_near_coincident_loop_information_causes_the_L30_failure(shared_data):
    pytest.importorskip("gtsam")
    g = io.read_graph(shared_data / "manhattan.g2o")
    special = near_coincident_anisotropic(g)
    assert special.sum() == 862
    opt = optimum(g)
    est = solve_linear(g, old_best_preset())
    assert trajectory_error(est.poses, opt).ate_rmse > 0.5
    assert est.diagnostics["gn_step"] <= 0.25
    # the same graph with ordinary (odometry) information on those edges
    odometry = np.abs(g.j - g.i) == 1
    info = g.information.copy()
    info[special] = np.median(g.information[odometry], axis=0)
    h = g.replace(information=info)
    est_h = solve_linear(h, old_best_preset())
    assert trajectory_error(est_h.poses, optimum(h)).ate_rmse < 0.1
    assert est_h.diagnostics["gn_step"] == 1.0
    # more Gauss-Newton steps from the failing estimate reach the optimum (same basin)
    poses = est.poses
    for _ in range(12):
        poses = gauss_newton_step(g, poses, g.anchor)[0]
    assert trajectory_error(poses, opt).ate_rmse < 0.01
