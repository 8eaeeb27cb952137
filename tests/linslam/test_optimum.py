"""The best-known optimum: the lowest-cost start wins, every start is recorded, the disk cache
is keyed by the graph's content and never trusted when corrupt."""

from __future__ import annotations

import json

import numpy as np
import pytest

from datasets.generate import generate
from linslam import optimum as optimum_mod
from linslam import se2
from linslam.cost import graph_cost
from linslam.errors import InputError, SolverError
from linslam.graph import EdgeKind
from linslam.io import read_g2o, write_g2o
from linslam.methods import get_method
from linslam.optimum import (
    BestKnownOptimum,
    OptimumConfig,
    best_known_optimum,
    cache_paths,
    default_cache_dir,
    graph_hash,
    is_flat,
)

#: two starts that reach the same minimum on small well-conditioned graphs: cheap cache tests
CHEAP = OptimumConfig(starts=("spanning-tree", "lago"))


@pytest.fixture(scope="module")
def trap_graph():
    """A 300-pose Manhattan-like graph with 0.2 rad rotation noise on which LM from the spanning
    tree stops at cost 285.4 and from LAGO at 190.6, while from FAST-Sync or linear-best it
    reaches 122.7 (found by a search over generator seeds and noise levels)."""
    return generate("manhattan", n=300, seed=2, noise_r=0.2)


@pytest.fixture(scope="module")
def trap_optimum(trap_graph):
    return best_known_optimum(trap_graph, cache_dir=False)


@pytest.fixture(scope="module")
def small_graph():
    return generate("manhattan", n=80, seed=1)


def test_lowest_cost_start_wins_and_every_start_is_recorded(trap_graph, trap_optimum):
    opt = trap_optimum
    starts = OptimumConfig().starts
    assert set(opt.start_costs) | set(opt.start_errors) == set(starts)
    assert not opt.start_errors
    lowest = min(opt.start_costs.values())
    # the winner is the first start (in config order) that reached the lowest cost
    tied = [k for k in starts if opt.start_costs[k] <= lowest * (1 + 1e-9)]
    assert opt.start == tied[0]
    assert opt.f_star == pytest.approx(lowest, rel=1e-9)
    assert opt.f_star == pytest.approx(graph_cost(trap_graph, opt.poses), rel=1e-12)
    # the trap: LM from the spanning tree (what gtsam-lm does) stops in a worse minimum
    assert opt.start_costs["spanning-tree"] > 2.0 * opt.f_star
    assert opt.start != "spanning-tree"
    lm = get_method("gtsam-lm")
    plain = lm.solve(trap_graph, lm.config({"use_gps": "false"}))
    assert graph_cost(trap_graph, plain.poses) > 2.0 * opt.f_star
    # that worse minimum is metres away from the best one; the best one is 0 from itself
    assert opt.start_ate["spanning-tree"] > 0.01 * opt.extent
    assert opt.start_ate[opt.start] == 0.0
    assert set(opt.start_ate) == set(opt.start_costs)
    assert not opt.flat  # the other minima are far worse in cost: not a flat optimum
    for name in opt.start_costs:
        assert opt.start_initial_costs[name] >= opt.start_costs[name]
        assert opt.start_status[name] in ("converged", "max_iterations", "failed")


def test_optimum_is_a_minimum_in_the_anchor_gauge(trap_graph, trap_optimum):
    poses = trap_optimum.poses
    np.testing.assert_allclose(poses[trap_graph.anchor], 0.0, atol=1e-12)
    # LM started at the optimum cannot lower its cost
    lm = get_method("gtsam-lm")
    again = lm.solve(trap_graph, lm.config(OptimumConfig().lm_overrides()), initial=poses)
    assert graph_cost(trap_graph, again.poses) >= trap_optimum.f_star * (1 - 1e-9)


def test_odometry_start_equal_to_spanning_tree_shares_its_run(trap_optimum):
    # the spanning tree prefers odometry: on an unbroken chain both starts are the same poses
    opt = trap_optimum
    assert opt.start_costs["odometry"] == opt.start_costs["spanning-tree"]
    assert opt.start_iterations["odometry"] == opt.start_iterations["spanning-tree"]


def test_failed_start_is_recorded_and_all_failed_is_a_solver_error(small_graph):
    kind = small_graph.kinds().copy()
    kind[np.flatnonzero(kind == EdgeKind.ODOMETRY)[10]] = EdgeKind.LOOP  # the chain breaks
    broken = small_graph.replace(kind=kind)
    cfg = OptimumConfig(starts=("odometry", "spanning-tree"))
    opt = best_known_optimum(broken, cfg, cache_dir=False)
    assert "odometry" in opt.start_errors and "chain breaks" in opt.start_errors["odometry"]
    assert opt.start == "spanning-tree" and list(opt.start_costs) == ["spanning-tree"]
    with pytest.raises(SolverError, match="every start failed"):
        best_known_optimum(broken, OptimumConfig(starts=("odometry",)), cache_dir=False)


def test_unknown_start_and_bad_config_are_input_errors(small_graph):
    with pytest.raises(InputError, match="unknown method"):
        best_known_optimum(small_graph, OptimumConfig(starts=("nope",)), cache_dir=False)
    with pytest.raises(InputError):
        OptimumConfig(starts=())
    with pytest.raises(InputError):
        OptimumConfig(flat_cost_tolerance=float("nan"))


def test_cache_round_trip_reads_without_running_lm(small_graph, tmp_path, monkeypatch):
    calls = []
    compute = optimum_mod.compute_optimum

    def counting(graph, config=None):
        calls.append(1)
        return compute(graph, config)

    monkeypatch.setattr(optimum_mod, "compute_optimum", counting)
    first = best_known_optimum(small_graph, CHEAP, cache_dir=tmp_path)
    assert len(calls) == 1 and not first.from_cache
    json_path, g2o_path = cache_paths(small_graph, CHEAP, tmp_path)
    record = json.loads(json_path.read_text())
    assert record["graph_hash"] == first.graph_hash and record["f_star"] == first.f_star
    assert read_g2o(g2o_path).n_poses == small_graph.n_poses

    def no_lm(*_args, **_kwargs):
        raise AssertionError("LM ran although the cache holds the optimum")

    monkeypatch.setattr(optimum_mod, "compute_optimum", no_lm)
    second = best_known_optimum(small_graph, CHEAP, cache_dir=tmp_path)
    assert second.from_cache
    np.testing.assert_array_equal(second.poses, first.poses)
    for name in ("f_star", "start", "start_costs", "start_ate", "flat", "extent", "graph_hash",
                 "gtsam_version", "start_status", "start_iterations", "config"):
        assert getattr(second, name) == getattr(first, name), name
    # the vertex poses, GPS and truth are not part of the key: a graph carrying an estimate
    # as its vertices has the same cached optimum
    moved = small_graph.replace(initial=se2.compose([1.0, 2.0, 0.3], small_graph.truth))
    assert best_known_optimum(moved, CHEAP, cache_dir=tmp_path).from_cache


@pytest.mark.parametrize("damage", ["garbage", "f_star", "pose", "missing_g2o", "other_graph"])
def test_corrupt_cache_entry_is_recomputed(small_graph, tmp_path, damage):
    good = best_known_optimum(small_graph, CHEAP, cache_dir=tmp_path)
    json_path, g2o_path = cache_paths(small_graph, CHEAP, tmp_path)
    if damage == "garbage":
        json_path.write_text("{not json")
    elif damage == "f_star":
        record = json.loads(json_path.read_text())
        record["f_star"] *= 0.5
        json_path.write_text(json.dumps(record))
    elif damage == "pose":
        poses = good.poses.copy()
        poses[3, 0] += 0.25
        write_g2o(g2o_path, read_g2o(g2o_path), poses)
    elif damage == "missing_g2o":
        g2o_path.unlink()
    else:
        record = json.loads(json_path.read_text())
        record["graph_hash"] = "0" * 64
        json_path.write_text(json.dumps(record))
    with pytest.warns(UserWarning, match="recomputing"):
        again = best_known_optimum(small_graph, CHEAP, cache_dir=tmp_path)
    assert not again.from_cache
    np.testing.assert_allclose(again.poses, good.poses, atol=1e-9)
    # and the entry was rewritten: the next call trusts it
    assert best_known_optimum(small_graph, CHEAP, cache_dir=tmp_path).from_cache


def test_cache_key_follows_the_objective(small_graph, tmp_path):
    base = graph_hash(small_graph)
    info = small_graph.information.copy()
    info[5] *= 2.0
    assert graph_hash(small_graph.replace(information=info)) != base
    meas = small_graph.measurement.copy()
    meas[7, 0] += 1e-9
    assert graph_hash(small_graph.replace(measurement=meas)) != base
    assert graph_hash(small_graph.replace(fixed=np.array([3]))) != base  # the anchor
    assert graph_hash(small_graph.replace(vertex_ids=np.arange(80) + 100)) != base
    assert graph_hash(small_graph.replace(initial=small_graph.truth, truth=None)) == base
    paths = cache_paths(small_graph, CHEAP, tmp_path)
    assert cache_paths(small_graph.replace(information=info), CHEAP, tmp_path) != paths
    assert cache_paths(small_graph, OptimumConfig(), tmp_path) != paths  # and the config
    assert optimum_mod.gtsam_version() in paths[0].name


def test_cache_folder_from_the_environment(monkeypatch, tmp_path, small_graph):
    monkeypatch.setenv("LINSLAM_CACHE", str(tmp_path / "lc"))
    assert default_cache_dir() == tmp_path / "lc" / "optima"
    monkeypatch.delenv("LINSLAM_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "xdg" / "linslam" / "optima"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert default_cache_dir() == tmp_path / "home" / ".cache" / "linslam" / "optima"
    monkeypatch.setenv("LINSLAM_CACHE", str(tmp_path / "lc"))
    best_known_optimum(small_graph, CHEAP)  # cache_dir=None: the user's cache folder
    assert len(list((tmp_path / "lc" / "optima").glob("*.json"))) == 1
    assert best_known_optimum(small_graph, CHEAP).from_cache
    assert not best_known_optimum(small_graph, CHEAP, cache_dir=False).from_cache


def test_flat_flag_on_constructed_minima():
    costs = {"a": 100.0, "b": 100.05, "c": 120.0}
    # b is within 0.1 % of f* and 2 m away on a 100 m map (> 1 %): flat
    assert is_flat(100.0, costs, {"a": 0.0, "b": 2.0, "c": 50.0}, extent=100.0)
    # b agrees in ATE (0.5 m < 1 m); c is far away but 20 % worse in cost: not flat
    assert not is_flat(100.0, costs, {"a": 0.0, "b": 0.5, "c": 50.0}, extent=100.0)
    # b 0.2 % worse in cost: no longer agrees in cost
    assert not is_flat(100.0, {"a": 100.0, "b": 100.2}, {"a": 0.0, "b": 5.0}, 100.0)
    # thresholds are the caller's
    assert is_flat(100.0, {"a": 100.0, "b": 100.2}, {"a": 0.0, "b": 5.0}, 100.0,
                   cost_tolerance=3e-3)
    assert not is_flat(100.0, costs, {"a": 0.0, "b": 2.0}, 100.0, ate_fraction=0.05)


def test_optimum_record_fields():
    fields = set(BestKnownOptimum.__dataclass_fields__)
    assert {"poses", "f_star", "start", "start_costs", "start_ate", "flat", "extent",
            "graph_hash", "gtsam_version"} <= fields


def test_unwritable_cache_folder_only_costs_the_caching(small_graph, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    with pytest.warns(UserWarning, match="could not cache"):
        opt = best_known_optimum(small_graph, CHEAP, cache_dir=blocker / "optima")
    assert opt.start in opt.start_costs and not opt.from_cache


def test_intels_best_known_optimum_is_its_known_optimum(shared_data):
    """DESIGN.md: GTSAM's optimum of intel.g2o is 22.502, and every start reaches it."""
    from datasets.registry import load

    intel = load("intel", shared_data)
    opt = best_known_optimum(intel, cache_dir=False)
    assert opt.f_star == pytest.approx(22.502, abs=1e-3)
    assert not opt.start_errors and not opt.flat
    assert opt.start == "spanning-tree"  # ties within round-off go to the first start
    for name, cost in opt.start_costs.items():
        assert cost == pytest.approx(opt.f_star, rel=1e-9), name
        assert opt.start_ate[name] < 1e-5, name


@pytest.mark.slow
@pytest.mark.parametrize(("name", "f_star"), [("manhattan", 1774.5), ("city10000", 255.99)])
def test_real_graphs_best_known_optimum(shared_data, name, f_star):
    from datasets.registry import load

    opt = best_known_optimum(load(name, shared_data), cache_dir=False)
    assert opt.f_star == pytest.approx(f_star, abs=0.05)
    assert not opt.start_errors and not opt.flat


@pytest.mark.parametrize("name", ["spanning-tree", "odometry", "bfs-tree"])
def test_constructed_starts_recover_noise_free_poses_exactly(name):
    g = generate("intel", n=120, seed=4)
    exact = g.replace(measurement=se2.between(g.truth[g.i], g.truth[g.j]))
    poses = optimum_mod.start_poses(exact, name)
    # composing exact measurements along any tree gives the truth up to a rigid motion
    moved = se2.compose(se2.between(poses[0], exact.truth[0]), poses)
    np.testing.assert_allclose(moved[:, :2], exact.truth[:, :2], atol=1e-9)
    np.testing.assert_allclose(se2.wrap_angle(moved[:, 2] - exact.truth[:, 2]), 0.0, atol=1e-9)


def test_bfs_tree_start_escapes_the_spanning_tree_trap(trap_optimum):
    # measured: on this graph the breadth-first tree's start reaches the best minimum
    opt = trap_optimum
    assert opt.start_costs["bfs-tree"] == pytest.approx(opt.f_star, rel=1e-9)
    assert opt.start == "bfs-tree"  # the first start (in config order) to reach it


# ----- issue 20, item 5: the code's version in the key, an estimate below f* ---------------------


def test_cache_key_and_record_name_the_code_version(small_graph, tmp_path):
    json_path, _ = cache_paths(small_graph, CHEAP, tmp_path)
    version = optimum_mod.code_version()
    assert f"-code{version}" in json_path.name
    assert len(version) == 16 and version == optimum_mod.code_version()
    best_known_optimum(small_graph, CHEAP, cache_dir=tmp_path)
    assert json.loads(json_path.read_text())["code_version"] == version


def test_entry_of_other_code_is_recomputed(small_graph, tmp_path):
    best_known_optimum(small_graph, CHEAP, cache_dir=tmp_path)
    json_path, _ = cache_paths(small_graph, CHEAP, tmp_path)
    record = json.loads(json_path.read_text())
    record["code_version"] = "0" * 16
    json_path.write_text(json.dumps(record))
    with pytest.warns(optimum_mod.OptimumCacheWarning, match="code_version"):
        assert not best_known_optimum(small_graph, CHEAP, cache_dir=tmp_path).from_cache


def test_estimate_below_f_star_recomputes_with_it_as_a_start(small_graph, tmp_path):
    good = best_known_optimum(small_graph, CHEAP, cache_dir=tmp_path)
    json_path, g2o_path = cache_paths(small_graph, CHEAP, tmp_path)
    # a self-consistent but poisoned entry: a worse point with its own cost as f*
    worse = good.poses + np.random.default_rng(0).normal(0, 0.2, good.poses.shape)
    write_g2o(g2o_path, read_g2o(g2o_path), worse)
    record = json.loads(json_path.read_text())
    record.update(f_star=graph_cost(small_graph, worse),
                  poses_sha256=optimum_mod.hashlib.sha256(g2o_path.read_bytes()).hexdigest())
    json_path.write_text(json.dumps(record))
    poisoned = best_known_optimum(small_graph, CHEAP, cache_dir=tmp_path)
    assert poisoned.from_cache and poisoned.f_star > good.f_star  # trusted on its own
    messages: list[str] = []
    fixed = best_known_optimum(small_graph, CHEAP, cache_dir=tmp_path, estimate=good.poses,
                               estimate_name="mine", warn=messages.append)
    (message,) = messages
    assert "mine has cost" in message and str(json_path) in message
    assert fixed.f_star == pytest.approx(good.f_star, rel=1e-9) and "mine" in fixed.start_costs
    again = best_known_optimum(small_graph, CHEAP, cache_dir=tmp_path, estimate=good.poses,
                               warn=messages.append)
    assert again.from_cache and len(messages) == 1  # the better optimum was stored


def test_estimate_at_or_above_f_star_changes_nothing(small_graph, tmp_path):
    good = best_known_optimum(small_graph, CHEAP, cache_dir=tmp_path)
    messages: list[str] = []
    same = best_known_optimum(small_graph, CHEAP, cache_dir=tmp_path,
                              estimate=good.poses * (1 + 1e-12), warn=messages.append)
    worse = best_known_optimum(small_graph, CHEAP, cache_dir=False,
                               estimate=good.poses + 0.1, warn=messages.append)
    assert messages == [] and same.from_cache and "estimate" not in worse.start_costs


def test_shonan_is_a_default_start_and_a_refused_one_is_recorded(small_graph, monkeypatch):
    import dataclasses

    from baselines.shonan import ShonanConfig
    from linslam import methods

    assert "shonan" in OptimumConfig().starts
    cfg = OptimumConfig(starts=("spanning-tree", "shonan"))
    opt = best_known_optimum(small_graph, cfg, cache_dir=False)
    assert opt.start_costs["shonan"] == pytest.approx(opt.f_star, rel=1e-9)
    shonan = get_method("shonan")
    limited = dataclasses.replace(shonan, default_config=lambda: ShonanConfig(max_poses=10))
    monkeypatch.setitem(methods._REGISTRY, "shonan", limited)
    opt = best_known_optimum(small_graph, cfg, cache_dir=False)
    assert "shonan" not in opt.start_costs
    assert "max_poses=10" in opt.start_errors["shonan"]
    assert opt.start == "spanning-tree"
