"""The configured refinement: position solve, Gauss-Newton steps, final position solve."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from linslam import se2
from linslam.cost import graph_cost
from linslam.linear.backend import solve_linear
from linslam.linear.config import LinearConfig, best_preset
from linslam.linear.gauss_newton import refine_positions_linear
from linslam.linear.gps import gps_equations
from linslam.linear.refinement import refine_estimate
from tests.linslam.linear.builders import tree_with_chords
from tests.linslam.linear.test_gauss_newton import correlated_information
from tests.linslam.linear.test_gps import with_gps


def rough_start(seed: int, n: int = 40, chords: int = 40, rotation_noise: float = 0.15):
    rng = np.random.default_rng(seed)
    g = tree_with_chords(n, chords, rng, information=correlated_information(rng, n - 1 + chords),
                         noise_rng=rng)
    theta = g.truth[:, 2] + rng.normal(0.0, rotation_noise, n)
    positions = se2.position_complex(g.truth) + rng.normal(0, 0.3, n) + 1j * rng.normal(0, 0.3, n)
    return g, theta, positions


@pytest.mark.parametrize("seed", range(4))
def test_the_final_position_solve_never_raises_the_cost(seed):
    g, theta, positions = rough_start(seed)
    base = dataclasses.replace(best_preset(), final_position_solve=False,
                               gauss_newton_update="pose")
    one = refine_estimate(g, base, theta, positions, 0, 0, None)
    final = refine_estimate(g, dataclasses.replace(base, final_position_solve=True), theta,
                            positions, 0, 0, None)
    assert one.cost is not None and final.cost is not None
    assert final.cost <= one.cost
    assert final.cost == pytest.approx(graph_cost(g, final.poses), rel=1e-12)
    # it is the exact position solve at the Gauss-Newton step's rotations
    np.testing.assert_allclose(se2.wrap_angle(final.poses[:, 2] - one.poses[:, 2]), 0, atol=1e-12)
    if final.diagnostics["final_position_kept"]:
        p = refine_positions_linear(g, one.poses[:, 2], 0, complex(*one.poses[0, :2]))
        np.testing.assert_allclose(final.poses[:, 0] + 1j * final.poses[:, 1], p, atol=1e-12)


def test_none_and_linear_take_no_gauss_newton_step():
    g, theta, positions = rough_start(9)
    none = refine_estimate(g, LinearConfig(), theta, positions, 0, 0, None)
    np.testing.assert_allclose(se2.wrap_angle(none.poses[:, 2] - theta), 0, atol=1e-12)
    assert none.iterations == 0
    np.testing.assert_allclose(none.poses[:, 0] + 1j * none.poses[:, 1], positions, atol=1e-12)
    linear = refine_estimate(g, LinearConfig(position_refinement="linear"), theta, positions, 0,
                             0, None)
    assert linear.iterations == 0 and linear.cost is None and not linear.diagnostics
    np.testing.assert_allclose(linear.poses[:, 0] + 1j * linear.poses[:, 1],
                               refine_positions_linear(g, theta, 0, positions[0]), atol=1e-12)


def test_the_final_position_solve_with_absolute_gps_rows():
    rng = np.random.default_rng(12)
    g = with_gps(tree_with_chords(30, 20, rng, noise_rng=rng), 30.0, 120.0, every=4)
    cfg = dataclasses.replace(best_preset(), gps_mode="absolute", gauss_newton_update="pose")
    rows = gps_equations(g, cfg).rows
    assert rows is not None
    theta = g.truth[:, 2] + rng.normal(0.0, 0.1, g.n_poses)
    start = se2.position_complex(g.truth)
    base = refine_estimate(g, dataclasses.replace(cfg, final_position_solve=False), theta, start,
                           0, None, rows)
    final = refine_estimate(g, cfg, theta, start, 0, None, rows)

    def objective(T):
        return graph_cost(g, T) + rows.cost(T[:, 0] + 1j * T[:, 1])

    assert objective(final.poses) <= objective(base.poses)
    assert final.cost is None  # the rows' objective is not the edges' cost


def test_best_preset_recovers_noise_free_graphs_exactly():
    rng = np.random.default_rng(5)
    g = tree_with_chords(40, 40, rng, information=correlated_information(rng, 79))
    est = solve_linear(g, best_preset())
    assert est.cost is not None and est.cost < 1e-16
    # the heading solve recovers noise-free headings, so the position solve is already exact
    # and the Gauss-Newton step finds nothing to lower
    assert est.diagnostics["gn_cost_before"] < 1e-16
    without = solve_linear(g, dataclasses.replace(best_preset(), heading_solve=False))
    assert without.cost is not None and without.cost < 1e-16
    # Procedure 9's rotations are exact on noise-free data too: the step starts at rounding
    # level (whether its full length lowers a cost of 1e-26 further is rounding, not asserted)
    assert without.diagnostics["gn_cost_before"] < 1e-16


@pytest.mark.parametrize("seed", range(4))
def test_a_rotation_step_is_the_exact_position_solve_at_the_steps_headings(seed):
    """gauss_newton_update "rotation": the headings move by the Gauss-Newton step's omega, the
    positions are the exact solve at them, and the cost never rises; where the pose step is
    taken whole, the result is that step followed by the final position solve."""
    g, theta, positions = rough_start(seed)
    pose = dataclasses.replace(best_preset(), gauss_newton_update="pose")
    rot = refine_estimate(g, best_preset(), theta, positions, 0, 0, None)
    ref = refine_estimate(g, pose, theta, positions, 0, 0, None)
    assert rot.cost is not None and rot.cost == pytest.approx(graph_cost(g, rot.poses), rel=1e-12)
    assert rot.cost <= rot.diagnostics["gn_cost_before"]
    p = refine_positions_linear(g, rot.poses[:, 2], 0, complex(*rot.poses[0, :2]))
    np.testing.assert_allclose(rot.poses[:, 0] + 1j * rot.poses[:, 1], p, atol=1e-9)
    assert ref.diagnostics["gn_step"] == rot.diagnostics["gn_step"] == 1.0
    d = rot.poses - ref.poses
    d[:, 2] = se2.wrap_angle(d[:, 2])
    assert np.abs(d).max() < 1e-9


@pytest.mark.parametrize("seed", [1, 2])
def test_a_rotation_step_survives_heading_errors_that_break_the_pose_step(seed):
    """300 poses, few chords, headings 0.4 rad off: the pose step's position part (first order
    in the heading errors) overshoots, it is halved and ends far above the truth's cost (an
    upper bound on the optimum); the heading step with exact positions goes below it."""
    g, theta, positions = rough_start(seed, n=300, chords=30, rotation_noise=0.4)
    steps_alone = dataclasses.replace(best_preset(), heading_solve=False)
    pose = dataclasses.replace(steps_alone, gauss_newton_update="pose")
    rot = refine_estimate(g, steps_alone, theta, positions, 0, 0, None)
    ref = refine_estimate(g, pose, theta, positions, 0, 0, None)
    assert ref.diagnostics["gn_step"] < 1.0 and rot.diagnostics["gn_step"] == 1.0
    assert rot.cost is not None and ref.cost is not None
    assert rot.cost < graph_cost(g, g.truth) < ref.cost
