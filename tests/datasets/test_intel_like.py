"""The Intel-like generator: floor plan, short steps, one loop closure per pose at most."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from datasets.intel_like import IntelConfig, floor_plan, generate_intel
from linslam import se2
from linslam.errors import InputError
from linslam.graph import EdgeKind


def test_same_seed_gives_identical_arrays():
    a, b = generate_intel(seed=3), generate_intel(seed=3)
    for name in ("i", "j", "measurement", "information", "truth", "kind"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.array_equal(a.truth, generate_intel(seed=4).truth)


def test_floor_plan_rooms_are_dead_ends_off_the_ring():
    config = IntelConfig()
    floor = floor_plan(config, np.random.default_rng(0))
    rooms = [r for r in floor.room if r >= 0]
    assert len(rooms) >= 12
    for door, room in enumerate(floor.room):
        if room >= 0:
            assert floor.neighbours[room] == (door,)
            depth = np.linalg.norm(floor.xy[room] - floor.xy[door])
            assert config.room_depth[0] - 1e-9 <= depth <= config.room_depth[1] + 1e-9
    ring = [k for k in range(len(floor.xy)) if k not in rooms]
    assert np.abs(floor.xy[ring]).max() <= config.ring_size / 2 + 1e-9


def test_graph_is_valid_connected_and_labelled():
    config = IntelConfig()
    g = generate_intel(config, seed=1)
    assert g.n_poses == 1728 and g.components()[0] == 1
    odo = g.kind == EdgeKind.ODOMETRY
    np.testing.assert_array_equal(g.j[odo], g.i[odo] + 1)
    assert odo.sum() == 1727
    loop = ~odo
    later = g.j[loop]
    assert len(np.unique(later)) == len(later)  # at most one closure per pose, as in intel.g2o
    assert np.all(g.j[loop] - g.i[loop] >= config.lc_min_gap)
    d = np.linalg.norm(g.truth[g.i[loop], :2] - g.truth[g.j[loop], :2], axis=1)
    assert d.max() <= config.lc_radius


def test_closure_joins_the_nearest_earlier_pose_in_range():
    config = IntelConfig(n_poses=600)
    g = generate_intel(config, seed=2)
    loop = g.kind == EdgeKind.LOOP
    xy = g.truth[:, :2]
    for a, b in zip(g.i[loop][:50], g.j[loop][:50], strict=True):
        earlier = np.arange(b - config.lc_min_gap + 1)
        nearest = earlier[np.argmin(np.linalg.norm(xy[earlier] - xy[b], axis=1))]
        assert np.linalg.norm(xy[a] - xy[b]) == pytest.approx(np.linalg.norm(xy[nearest] - xy[b]))


def test_steps_are_short_and_bounded_in_turn():
    config = IntelConfig()
    truth = generate_intel(config, seed=5).truth
    rel = se2.between(truth[:-1], truth[1:])
    step = np.hypot(rel[:, 0], rel[:, 1])
    assert 0.25 < step.mean() < 0.35  # Intel: 0.298 m
    assert np.abs(rel[:, 2]).max() <= config.max_turn + 1e-12
    back = se2.between(truth[1:], truth[:-1])  # it turned, then moved along its new heading
    np.testing.assert_allclose(back[:, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(-back[:, 0], step, atol=1e-12)


def test_loop_closure_counts_are_in_intels_range():
    counts = [int(np.sum(generate_intel(seed=s).kind == EdgeKind.LOOP)) for s in range(5)]
    assert all(650 < c < 920 for c in counts), counts  # Intel: 785 on 1728 poses


@pytest.mark.parametrize(
    "change",
    [dict(n_poses=1), dict(ring_size=2.0), dict(room_depth=(2.0, 1.0)), dict(p_room=2.0),
     dict(slow_in_turns=1.0), dict(lc_min_gap=1)],
)
def test_invalid_configs_raise_input_error(change):
    with pytest.raises(InputError):
        dataclasses.replace(IntelConfig(), **change)
