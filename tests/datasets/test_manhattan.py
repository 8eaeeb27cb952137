"""The Manhattan-like generator: grid geometry, walls, loop closures, determinism, speed."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

from datasets.assemble import close_pairs, streams
from datasets.manhattan import ManhattanConfig, generate_manhattan, walk
from linslam import se2
from linslam.errors import InputError
from linslam.graph import EdgeKind


def _arrays(g):
    return (g.i, g.j, g.measurement, g.information, g.truth, g.kind)


def test_same_seed_gives_identical_arrays_and_other_seeds_differ():
    a, b, c = generate_manhattan(seed=5), generate_manhattan(seed=5), generate_manhattan(seed=6)
    for x, y in zip(_arrays(a), _arrays(b), strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a.truth, c.truth)


def test_truth_lies_on_the_grid_and_every_move_is_one_step():
    config = ManhattanConfig(n_poses=800, step=2.5)
    truth = generate_manhattan(config, seed=1).truth
    np.testing.assert_allclose(truth[:, :2] / 2.5, np.round(truth[:, :2] / 2.5), atol=1e-12)
    quarter = truth[:, 2] / (np.pi / 2)
    np.testing.assert_allclose(quarter, np.round(quarter), atol=1e-12)
    rel = se2.between(truth[:-1], truth[1:])
    np.testing.assert_allclose(np.hypot(rel[:, 0], rel[:, 1]), 2.5, atol=1e-12)
    # the robot moves forward along its new heading (turn first, then move)
    np.testing.assert_allclose(truth[1:, :2] - truth[:-1, :2],
                               2.5 * np.column_stack([np.cos(truth[1:, 2]),
                                                      np.sin(truth[1:, 2])]), atol=1e-12)


def test_turns_happen_only_at_intersections():
    config = ManhattanConfig(n_poses=2000, block=4)
    truth = generate_manhattan(config, seed=2).truth
    turned = np.flatnonzero(np.abs(se2.wrap_angle(np.diff(truth[:, 2]))) > 1e-9)
    cells = np.rint(truth[turned, :2]).astype(int)
    assert len(turned) > 100
    assert np.all(cells % 4 == 0)


def test_turn_frequencies_match_the_configured_probabilities():
    config = ManhattanConfig(n_poses=40_001, block=1, world_size=None,
                             p_left=0.2, p_right=0.1, p_back=0.05)
    truth = walk(config, np.random.default_rng(3))
    quarter = np.rint(se2.wrap_angle(np.diff(truth[:, 2])) / (np.pi / 2)).astype(int) % 4
    n = len(quarter)
    for code, p in ((0, 0.65), (1, 0.2), (3, 0.1), (2, 0.05)):
        observed = np.mean(quarter == code)
        assert abs(observed - p) < 5 * np.sqrt(p * (1 - p) / n), (code, observed, p)


def test_walls_keep_the_robot_inside_the_world():
    config = ManhattanConfig(n_poses=5000, world_size=24.0)
    truth = walk(config, np.random.default_rng(4))
    assert np.abs(truth[:, :2]).max() <= 12.0
    assert np.abs(truth[:, :2]).max() == 12.0  # and it does reach them


def test_edges_labels_and_connectivity():
    g = generate_manhattan(seed=7)
    assert g.n_poses == 3500
    assert g.components()[0] == 1
    odo = g.kind == EdgeKind.ODOMETRY
    np.testing.assert_array_equal(g.i[odo], np.arange(3499))
    np.testing.assert_array_equal(g.j[odo], np.arange(1, 3500))
    loop = g.kind == EdgeKind.LOOP
    assert np.all(g.i[loop] < g.j[loop])
    assert np.all(g.j[loop] - g.i[loop] >= ManhattanConfig().lc_min_gap)
    d = np.linalg.norm(g.truth[g.i[loop], :2] - g.truth[g.j[loop], :2], axis=1)
    assert d.max() <= ManhattanConfig().lc_radius
    assert np.all(np.diff(np.maximum(g.i, g.j)) >= 0)  # edges in the order a front-end emits


def test_loop_closure_count_matches_its_expectation():
    """The count is a sum of independent Bernoulli draws over the candidate pairs."""
    config = ManhattanConfig()
    for seed in (0, 1, 2):
        g = generate_manhattan(config, seed)
        a, b = close_pairs(g.truth[:, :2], config.lc_radius, config.lc_min_gap)
        d = np.linalg.norm(g.truth[a, :2] - g.truth[b, :2], axis=1)
        p = config.lc_prob * np.exp(-((d / config.lc_falloff) ** config.lc_shape))
        count = int(np.sum(g.kind == EdgeKind.LOOP))
        assert abs(count - p.sum()) < 5 * np.sqrt(np.sum(p * (1 - p))), (count, p.sum())


def test_default_loop_closures_per_pose_resemble_m3500():
    """M3500: 1954 loop closures on 3500 poses (0.558 per pose); the count varies a lot with
    how often a walk crosses itself, so the mean over ten seeds is checked."""
    counts = [int(np.sum(generate_manhattan(seed=s).kind == EdgeKind.LOOP)) for s in range(10)]
    assert 0.4 < np.mean(counts) / 3500 < 0.7, counts


def test_constant_probability_and_radius_zero():
    config = ManhattanConfig(n_poses=1500, lc_radius=0.0, lc_prob=1.0, lc_falloff=None)
    g = generate_manhattan(config, seed=8)
    loop = g.kind == EdgeKind.LOOP
    # every revisit of a cell (at least lc_min_gap poses later) is closed, and only those
    a, b = close_pairs(g.truth[:, :2], 0.0, config.lc_min_gap)
    assert int(loop.sum()) == len(a) > 0
    np.testing.assert_array_equal(g.truth[g.i[loop], :2], g.truth[g.j[loop], :2])


def test_noise_free_measurements_are_exact_relative_poses():
    g = generate_manhattan(seed=9)
    T = se2.between(g.truth[g.i], g.truth[g.j])
    e = se2.log(se2.between(g.measurement, T))
    sigma = np.sqrt(np.diag(np.linalg.inv(g.information[0])))
    np.testing.assert_allclose(sigma, 0.0224)
    assert np.all(np.abs(e) < 8 * sigma)


def test_n_poses_3500_generates_well_under_a_second():
    generate_manhattan(seed=0)
    t0 = time.perf_counter()
    generate_manhattan(seed=10)
    assert time.perf_counter() - t0 < 1.0


@pytest.mark.parametrize(
    "change",
    [dict(n_poses=1), dict(step=0.0), dict(p_left=0.6, p_right=0.6), dict(lc_prob=1.5),
     dict(world_size=4.0), dict(block=0)],
)
def test_invalid_configs_raise_input_error(change):
    with pytest.raises(InputError):
        dataclasses.replace(ManhattanConfig(), **change)


def test_streams_are_independent_of_the_count_requested():
    a = streams(3, 3)[1].random(5)
    b = streams(3, 5)[1].random(5)
    np.testing.assert_array_equal(a, b)


def test_cell_sampler_draws_the_same_distribution_as_the_pair_sampler():
    from datasets.manhattan import closures_by_cells, draw_pairs, walk

    config = ManhattanConfig(n_poses=3000)
    truth = walk(config, np.random.default_rng(0))
    counts = {"pairs": [], "cells": []}
    for seed in range(12):
        for name, fn in (("pairs", draw_pairs), ("cells", closures_by_cells)):
            a, b = fn(truth, config, np.random.default_rng(seed))
            d = np.linalg.norm(truth[a, :2] - truth[b, :2], axis=1)
            assert np.all(d <= config.lc_radius + 1e-9) and np.all(b - a >= config.lc_min_gap)
            assert np.all(np.diff(b) >= 0)  # sorted by (b, a)
            assert len(set(zip(a.tolist(), b.tolist(), strict=True))) == len(a)  # no repeats
            counts[name].append(len(a))
    # the same walk, the same acceptance probabilities: the counts agree within their spread
    # (binomial, sd ~ sqrt(mean)); 12 draws each give a standard error of about sd / 3.5
    mp, mc = np.mean(counts["pairs"]), np.mean(counts["cells"])
    assert abs(mp - mc) < 4 * np.sqrt(mp) / np.sqrt(6)


def test_cell_sampler_with_probability_one_finds_every_close_pair():
    from datasets.assemble import close_pairs
    from datasets.manhattan import closures_by_cells, walk

    config = ManhattanConfig(n_poses=600, lc_prob=1.0, lc_falloff=None)
    truth = walk(config, np.random.default_rng(1))
    a, b = closures_by_cells(truth, config, np.random.default_rng(0))
    ra, rb = close_pairs(truth[:, :2], config.lc_radius, config.lc_min_gap)
    assert np.array_equal(a, ra) and np.array_equal(b, rb)


def test_the_world_grows_with_the_trajectory():
    from datasets.manhattan import world_side

    assert world_side(ManhattanConfig(n_poses=3500)) == 140.0
    assert world_side(ManhattanConfig(n_poses=14000)) == pytest.approx(280.0)
    assert world_side(ManhattanConfig(n_poses=14000, density_poses=None)) == 140.0


@pytest.mark.slow
def test_large_worlds_keep_the_closure_density():
    g = generate_manhattan(ManhattanConfig(n_poses=60_000), 0)  # the "cells" sampler
    loops = g.n_edges - (g.n_poses - 1)
    assert loops <= round(0.6 * g.n_poses)
    assert 1.4 < g.n_edges / g.n_poses <= 1.6 + 1e-9
    fixed = ManhattanConfig(n_poses=20_000, density_poses=None, lc_per_pose=None)
    grown = ManhattanConfig(n_poses=20_000, lc_per_pose=None)
    dense = generate_manhattan(fixed, 0).n_edges
    assert generate_manhattan(grown, 0).n_edges < dense
