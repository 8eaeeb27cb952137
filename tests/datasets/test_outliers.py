"""Outlier injection: counts, labels, policies, and that the injected edges really are wrong."""

from __future__ import annotations

import numpy as np
import pytest

from datasets.intel_like import IntelConfig, generate_intel
from datasets.outliers import CHI2_3_999, OutlierConfig, inject_outliers
from linslam import se2
from linslam.cost import edge_residuals
from linslam.errors import InputError
from linslam.graph import EdgeKind


@pytest.fixture(scope="module")
def graph():
    return generate_intel(IntelConfig(n_poses=1000), seed=3)


def _chi2_at_truth(g):
    e = edge_residuals(g, g.truth)
    return np.einsum("mi,mij,mj->m", e, g.information, e)


def test_chi2_constant_is_the_999_point():
    from scipy import stats

    assert CHI2_3_999 == pytest.approx(stats.chi2.ppf(0.999, 3), rel=1e-12)


@pytest.mark.parametrize("policy", ["random", "local", "group", "local-group"])
def test_labels_mark_exactly_the_injected_edges_and_they_are_wrong(graph, policy):
    out = inject_outliers(graph, OutlierConfig(policy=policy, count=57),
                          np.random.default_rng(1))
    m = graph.n_edges
    assert out.n_edges == m + 57
    # the original edges are untouched and keep their labels
    np.testing.assert_array_equal(out.i[:m], graph.i)
    np.testing.assert_array_equal(out.measurement[:m], graph.measurement)
    np.testing.assert_array_equal(out.kind[:m], graph.kind)
    np.testing.assert_array_equal(np.flatnonzero(out.kind == EdgeKind.OUTLIER),
                                  np.arange(m, m + 57))
    chi2 = _chi2_at_truth(out)
    assert np.all(chi2[m:] >= CHI2_3_999)
    assert np.median(chi2[:m]) < 5  # inliers: chi2(3), median 2.37
    assert np.all(out.j[m:] - out.i[m:] >= 2)
    assert out.components()[0] == 1


def test_local_pairs_stay_within_the_window(graph):
    out = inject_outliers(graph, OutlierConfig(policy="local", count=200, local_window=15),
                          np.random.default_rng(2))
    span = out.j[graph.n_edges:] - out.i[graph.n_edges:]
    assert span.min() >= 2 and span.max() <= 15


@pytest.mark.parametrize("policy", ["group", "local-group"])
def test_groups_are_consecutive_pairs_sharing_one_transform(graph, policy):
    out = inject_outliers(graph, OutlierConfig(policy=policy, count=25, group_size=10),
                          np.random.default_rng(3))
    m = graph.n_edges
    i, j, z, info = out.i[m:], out.j[m:], out.measurement[m:], out.information[m:]
    for start, size in ((0, 10), (10, 10), (20, 5)):  # the last group is cut to the count
        sl = slice(start, start + size)
        np.testing.assert_array_equal(i[sl], i[start] + np.arange(size))
        np.testing.assert_array_equal(j[sl], j[start] + np.arange(size))
        np.testing.assert_array_equal(z[sl], np.broadcast_to(z[start], (size, 3)))
        np.testing.assert_array_equal(info[sl], np.broadcast_to(info[start], (size, 3, 3)))


def test_ratio_counts_against_loops_or_edges(graph):
    loops = int(np.sum(graph.kind == EdgeKind.LOOP))
    out = inject_outliers(graph, OutlierConfig(ratio=0.2), np.random.default_rng(4))
    assert np.sum(out.kind == EdgeKind.OUTLIER) == round(0.2 * loops)
    out = inject_outliers(graph, OutlierConfig(ratio=0.05, ratio_of="edges"),
                          np.random.default_rng(4))
    assert np.sum(out.kind == EdgeKind.OUTLIER) == round(0.05 * graph.n_edges)
    assert inject_outliers(graph, OutlierConfig(), np.random.default_rng(4)) is graph


def test_information_like_inliers_or_fixed(graph):
    out = inject_outliers(graph, OutlierConfig(count=40), np.random.default_rng(5))
    inlier_infos = graph.information[graph.kind == EdgeKind.LOOP].reshape(-1, 9)
    for info in out.information[graph.n_edges:].reshape(-1, 9):
        assert np.any(np.all(inlier_infos == info, axis=1))
    fixed = inject_outliers(graph, OutlierConfig(count=5, information="fixed"),
                            np.random.default_rng(5))
    np.testing.assert_array_equal(fixed.information[graph.n_edges:],
                                  np.broadcast_to(np.diag([42.7, 42.7, 42.7]), (5, 3, 3)))


def test_false_measurements_claim_nearby_poses(graph):
    out = inject_outliers(graph, OutlierConfig(count=3000), np.random.default_rng(6))
    z = out.measurement[graph.n_edges:]
    np.testing.assert_allclose(z.std(axis=0), [0.3, 0.3, np.deg2rad(10)], rtol=0.1)
    assert np.all(np.abs(z[:, 2]) < np.pi)
    # the residual definition agrees with the chi2 used for rejection
    T = se2.between(out.truth[out.i], out.truth[out.j])
    np.testing.assert_allclose(edge_residuals(out, out.truth), se2.log(se2.between(
        out.measurement, T)))


def test_deterministic_per_seed(graph):
    a = inject_outliers(graph, OutlierConfig(count=30, policy="group"), np.random.default_rng(7))
    b = inject_outliers(graph, OutlierConfig(count=30, policy="group"), np.random.default_rng(7))
    np.testing.assert_array_equal(a.i, b.i)
    np.testing.assert_array_equal(a.measurement, b.measurement)


def test_impossible_request_raises_input_error(graph):
    with pytest.raises(InputError):
        inject_outliers(graph, OutlierConfig(count=5, min_chi2=1e12), np.random.default_rng(8))
    with pytest.raises(InputError):
        OutlierConfig(count=-1)
