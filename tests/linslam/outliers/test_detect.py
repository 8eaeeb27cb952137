"""The removal decision (`linslam.outliers.detect`): fences, support, policies, back-end hook."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from linslam import se2
from linslam.config import to_dict
from linslam.errors import InputError
from linslam.graph import EdgeKind
from linslam.linear.backend import solve_linear
from linslam.linear.config import best_preset
from linslam.methods import get_method, verification_estimator
from linslam.metrics import trajectory_error
from linslam.outliers import (
    OutlierKnobs,
    detection_scores,
    prior_probabilities,
    remove_outliers,
)
from tests.linslam.linear.builders import graph_from_truth, random_walk

#: the estimator of the verified graph the registry passes to the removal
VERIFY = verification_estimator()

SIGMA = np.array([0.02, 0.02, 0.01])
INFO = np.diag(1 / SIGMA**2)


def consecutive_closures(n: int, seed: int, noise: bool = True, spans=(1, 2, 3)):
    """Edges (k, k + d) for every d in `spans`: each closure has short paths beside it."""
    rng = np.random.default_rng(seed)
    truth = random_walk(n, rng)
    k = np.arange(n)
    i = np.concatenate([k[:-d] for d in spans])
    j = np.concatenate([k[d:] for d in spans])
    return graph_from_truth(truth, i, j, INFO, noise_rng=rng if noise else None)


def plant(graph, edges, rng):
    """Replace the measurements of `edges` by far-off junk and label them outliers."""
    meas = graph.measurement.copy()
    junk = np.c_[rng.uniform(2, 4, (len(edges), 2)), np.full(len(edges), 0.5)]
    meas[edges] = se2.compose(meas[edges], junk)
    kind = graph.kinds().copy()
    kind[edges] = EdgeKind.OUTLIER
    return graph.replace(measurement=meas, kind=kind)


@pytest.mark.parametrize("policy", ["keep", "drop", "verify"])
def test_noise_free_graph_loses_no_edge(policy):
    graph = consecutive_closures(60, seed=0, noise=False)
    for L in (3, 5):
        res = remove_outliers(
            graph, OutlierKnobs(outlier_unsupported=policy, outlier_max_length=L), VERIFY
        )
        assert len(res.rejected) == 0
        assert res.kept.all()
        assert np.all(res.fences.support >= 1)
        assert np.nanmax(res.fences.excess) <= 0


@pytest.mark.parametrize("policy", ["keep", "drop", "verify"])
def test_pure_odometry_chain_is_unverifiable_and_untouched(policy):
    rng = np.random.default_rng(1)
    truth = random_walk(30, rng)
    graph = graph_from_truth(truth, np.arange(29), np.arange(1, 30), INFO, noise_rng=rng)
    res = remove_outliers(
        graph, OutlierKnobs(outlier_unsupported=policy, outlier_max_length=5), VERIFY
    )
    assert np.all(res.fences.support == 0)
    assert res.unsupported.all() and not res.flagged.any()
    assert res.kept.all() and len(res.rejected) == 0
    assert np.isnan(res.fences.excess).all()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_planted_outlier_is_found_by_its_support_and_fences(seed):
    rng = np.random.default_rng(seed)
    graph = consecutive_closures(50, seed)
    bad = np.array([60 + seed * 5])  # a (k, k + 2) closure
    graph = plant(graph, bad, rng)
    res = remove_outliers(graph, OutlierKnobs(), estimate=VERIFY)
    assert res.rejected.tolist() == bad.tolist()
    e = int(bad[0])
    assert res.fences.support[e] >= 3  # parallel-free, so 2- and 3-edge paths
    assert res.fences.support_by_length[e, 0] == 0
    d = np.r_[graph.measurement[e, :2], 0.0]
    outside = (d < res.fences.lower[e]) | (d > res.fences.upper[e])
    assert outside[:2].any()  # the translation was corrupted
    assert res.fences.excess[e, outside].min() > 0
    # every other edge lies inside all its fences
    others = np.delete(np.arange(graph.n_edges), bad)
    assert np.nanmax(res.fences.excess[others]) <= 0
    assert res.precision == 1.0 and res.recall == 1.0


def test_unsupported_loop_follows_the_policy_but_odometry_never_drops():
    rng = np.random.default_rng(3)
    truth = random_walk(40, rng)
    i = np.r_[np.arange(39), 5]
    j = np.r_[np.arange(1, 40), 30]
    graph = graph_from_truth(truth, i, j, INFO, noise_rng=rng)
    keep = remove_outliers(graph, OutlierKnobs(outlier_unsupported="keep"), estimate=VERIFY)
    drop = remove_outliers(graph, OutlierKnobs(outlier_unsupported="drop"), estimate=VERIFY)
    verify = remove_outliers(graph, OutlierKnobs(outlier_unsupported="verify"), estimate=VERIFY)
    assert keep.kept.all()
    assert drop.rejected.tolist() == [39]
    assert drop.unsupported.all()
    assert verify.kept.all() and np.flatnonzero(np.isfinite(verify.chi2)).tolist() == [39]


def test_removal_never_disconnects_the_graph():
    # two chains joined only by an unsupported closure: dropping it would split the graph
    rng = np.random.default_rng(4)
    truth = random_walk(20, rng)
    i = np.r_[np.arange(9), np.arange(10, 19), 3]
    j = np.r_[np.arange(1, 10), np.arange(11, 20), 15]
    graph = graph_from_truth(truth, i, j, INFO, noise_rng=rng)
    res = remove_outliers(graph, OutlierKnobs(outlier_unsupported="drop"), estimate=VERIFY)
    assert res.kept.all() and res.n_restored == 1


def test_iterating_stops_at_a_fixed_point():
    rng = np.random.default_rng(5)
    graph = plant(consecutive_closures(60, 5), np.array([70, 71, 140]), rng)
    res = remove_outliers(graph, OutlierKnobs(outlier_iterate=True), estimate=VERIFY)
    assert 1 <= res.passes <= 10
    assert set(res.rejected.tolist()) >= {70, 71, 140}
    assert res.precision == 1.0


def test_three_level_prior_rule():
    graph = consecutive_closures(10, 0, noise=False, spans=(1,))
    s = np.array([0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.01, 0.02, 0.05])
    info = np.stack([np.eye(3) / v**2 for v in s])
    graph = graph.replace(information=info)
    knobs = OutlierKnobs(outlier_sigma_thres1=0.03, outlier_sigma_thres2=0.15)
    p = prior_probabilities(graph, knobs)
    np.testing.assert_allclose(p, [0.1, 0.1, 0.2, 0.2, 0.3, 0.3, 0.1, 0.1, 0.2])
    p = prior_probabilities(graph, dataclasses.replace(knobs, outlier_prior_high=0.9))
    assert p[4] == 0.9


def test_detection_scores_against_labels():
    graph = consecutive_closures(10, 0, noise=False, spans=(1, 2))
    kind = graph.kinds().copy()
    kind[[10, 12]] = EdgeKind.OUTLIER
    graph = graph.replace(kind=kind)
    assert detection_scores(graph, np.array([10, 11])) == (0.5, 0.5)
    assert detection_scores(graph, np.array([], dtype=np.int64)) == (None, 0.0)
    assert detection_scores(graph.replace(kind=None), np.array([1])) == (None, None)


def test_knobs_are_declared_once_and_shared():
    fields = [f.name for f in dataclasses.fields(OutlierKnobs)]
    for name in ("linear-best", "gtsam-lm"):
        assert list(to_dict(get_method(name).config()))[: len(fields)] == fields
    cfg = get_method("linear-best").config(
        {"outlier_removal": "true", "outlier_unsupported": "keep"}
    )
    assert cfg.outlier_removal and cfg.outlier_unsupported == "keep"
    with pytest.raises(InputError, match="outlier_unsupported"):
        get_method("gtsam-lm").config({"outlier_unsupported": "maybe"})
    with pytest.raises(InputError, match="outlier_max_paths"):
        get_method("gtsam-lm").config({"outlier_max_paths": "0"})


def test_linear_solve_on_the_kept_edges():
    rng = np.random.default_rng(6)
    graph = plant(consecutive_closures(80, 6), np.array([100, 120, 200]), rng)
    plain = solve_linear(graph, best_preset())
    method = get_method("linear-best")
    est = method.solve(graph, method.config({"outlier_removal": "true"}))
    assert est.diagnostics["rejected_edges"] == [100, 120, 200]
    assert est.diagnostics["precision"] == 1.0 and est.diagnostics["recall"] == 1.0
    assert "outlier_removal" in est.phases
    assert est.solve_s >= est.phases["outlier_removal"]
    assert est.config["outlier_removal"] is True
    kept = np.setdiff1d(np.arange(graph.n_edges), [100, 120, 200])
    clean = solve_linear(graph.with_edges(kept), best_preset())
    np.testing.assert_allclose(est.poses, clean.poses, atol=1e-9)
    ate = trajectory_error(est.poses, graph.truth).ate_rmse
    assert ate < 0.2 * trajectory_error(plain.poses, graph.truth).ate_rmse


@pytest.mark.parametrize("seed", [0, 1])
def test_incremental_pass_equals_a_full_enumeration(seed):
    from linslam.outliers.detect import _affected, _alternatives
    from linslam.outliers.paths import alternatives

    rng = np.random.default_rng(seed)
    graph = consecutive_closures(70, seed, spans=(1, 2, 3, 5))
    prior = rng.choice([0.1, 0.2, 0.3], graph.n_edges)
    knobs = OutlierKnobs(outlier_max_paths=2, outlier_max_length=4)
    full = np.ones(graph.n_edges, dtype=bool)
    first = alternatives(graph, full, prior, 2, 16, 4)
    support = full.copy()
    support[rng.choice(graph.n_edges, 25, replace=False)] = False
    affected = _affected(graph, support, full, first, knobs)
    assert affected is not None and len(affected) > 0
    fast = _alternatives(graph, support, first, affected, prior, knobs)
    ref = alternatives(graph, support, prior, 2, 16, 4)

    def rows(a):
        return sorted(zip(a.edge.tolist(), map(tuple, a.path.tolist()), strict=True))

    assert rows(fast) == rows(ref)
    # losing only edges that no selected path uses changes nothing: the fixed point
    unused = np.setdiff1d(np.arange(graph.n_edges), first.path[first.path >= 0])
    support = full.copy()
    support[unused[:3]] = False
    assert len(_affected(graph, support, full, first, knobs)) == 0
    assert rows(alternatives(graph, support, prior, 2, 16, 4)) == rows(first)
