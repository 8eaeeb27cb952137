"""Robust LM kernels (`baselines.gtsam_robust`), and every robust method's `rejected_edges`."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from baselines.gtsam_gnc import GncConfig, solve_gnc
from baselines.gtsam_optim import LMConfig, solve_lm
from baselines.gtsam_robust import (
    DcsLMConfig,
    cauchy_weight,
    dcs_weight,
    huber_weight,
    solve_lm_cauchy,
    solve_lm_dcs,
    solve_lm_huber,
)
from linslam.cost import edge_costs
from linslam.graph import EdgeKind
from linslam.methods import get_method, solve, verification_estimator
from linslam.outliers import OutlierKnobs, remove_outliers
from tests.baselines.test_gtsam_gnc import planted_graph
from tests.baselines.test_gtsam_graph import pose_diff, relative_to_first

D = np.array([0.0, 0.3, 0.99, 1.0, 1.7, 2.5, 7.0, 30.0, 1e3])


@pytest.mark.parametrize(
    "make, weight, k",
    [
        (gtsam.noiseModel.mEstimator.Huber.Create, huber_weight, 1.345),
        (gtsam.noiseModel.mEstimator.Cauchy.Create, cauchy_weight, 2.3849),
        (gtsam.noiseModel.mEstimator.DCS.Create, dcs_weight, 1.0),
        (gtsam.noiseModel.mEstimator.DCS.Create, dcs_weight, 3.0),
    ],
)
def test_numpy_weights_equal_gtsams(make, weight, k):
    kernel = make(k)
    expect = [kernel.weight(float(d)) for d in D[1:]]
    np.testing.assert_allclose(weight(D[1:], k), expect, rtol=1e-12)
    assert weight(D[:1], k)[0] == pytest.approx(1.0)


@pytest.fixture(scope="module")
def planted():
    return planted_graph(1)


@pytest.mark.parametrize(
    "solver", [solve_lm_cauchy, solve_lm_dcs, solve_gnc], ids=["cauchy", "dcs", "gnc"]
)
def test_robust_methods_report_the_planted_outliers(planted, solver):
    graph, bad = planted
    est = solver(graph)
    d = est.diagnostics
    rejected = d["rejected_edges"]
    assert rejected == sorted(rejected) and all(isinstance(e, int) for e in rejected)
    assert set(bad.tolist()) <= set(rejected)
    assert d["n_rejected"] == len(rejected)
    assert d["recall"] == 1.0
    assert d["precision"] == pytest.approx(len(bad) / len(rejected))
    assert d["weights"].shape == (graph.n_edges,)
    np.testing.assert_array_equal(
        np.flatnonzero(d["weights"] < (0.5 if solver is solve_gnc else 0.1)), rejected
    )

#: the estimator of the verified graph the registry passes to the removal
VERIFY = verification_estimator()


def test_kernel_weights_are_those_at_the_result(planted):
    graph, bad = planted
    est = solve_lm_dcs(graph, DcsLMConfig(kernel_k=2.0))
    d = np.sqrt(2 * edge_costs(graph, est.poses))
    np.testing.assert_allclose(est.diagnostics["weights"], dcs_weight(d, 2.0))
    assert est.diagnostics["weights"][bad].max() < 1e-3


def test_huber_reports_rejections_with_its_own_threshold(planted):
    graph, bad = planted
    est = solve_lm_huber(graph)
    w = est.diagnostics["weights"]
    assert est.diagnostics["rejected_edges"] == np.flatnonzero(w < 0.1).tolist()


def test_gnc_honours_odometry_as_known_inliers_by_default(planted):
    graph, _ = planted
    est = solve_gnc(graph)
    odo = graph.kinds() == EdgeKind.ODOMETRY
    np.testing.assert_array_equal(est.diagnostics["weights"][odo], 1.0)
    assert GncConfig().known_inliers == "prior+odometry"


def test_outlier_removal_in_front_of_lm_solves_on_the_kept_edges(planted):
    graph, bad = planted
    method = get_method("gtsam-lm")
    config = method.config({"outlier_removal": "true", "relative_error_tol": "1e-10"})
    est = method.solve(graph, config)
    removal = remove_outliers(graph, config.removal, estimate=VERIFY)
    assert est.diagnostics["rejected_edges"] == removal.rejected.tolist()
    assert set(bad.tolist()) <= set(removal.rejected.tolist())
    kept = solve_lm(graph.with_edges(removal.kept), LMConfig(relative_error_tol=1e-10))
    assert pose_diff(relative_to_first(est.poses), relative_to_first(kept.poses)) < 1e-9
    assert "outlier_removal" in est.phases


def test_removal_in_front_of_a_robust_method_maps_its_rejections_back(planted):
    graph, bad = planted
    knobs = dict(outlier_removal=True, outlier_unsupported="keep")
    est = solve(graph, "gtsam-lm-cauchy", {k: str(v).lower() for k, v in knobs.items()})
    removal = remove_outliers(graph, OutlierKnobs(**knobs), estimate=VERIFY)
    w = est.diagnostics["weights"]
    assert w.shape == (graph.n_edges,)
    assert np.all(w[~removal.kept] == 0)
    union = set(removal.rejected.tolist()) | set(np.flatnonzero(w < 0.1).tolist())
    assert est.diagnostics["rejected_edges"] == sorted(union)


def test_registered_robust_methods_take_the_outlier_knobs(planted):
    graph, bad = planted
    for name in ("gtsam-lm-dcs", "gtsam-gnc", "gtsam-lm"):
        est = solve(graph, name, {"outlier_removal": "true", "outlier_iterate": "true"})
        assert set(bad.tolist()) <= set(est.diagnostics["rejected_edges"]), name
