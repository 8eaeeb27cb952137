"""Unsupported loop closures tested against the verified graph (`linslam.outliers.verify`)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2 as chi2_distribution

from linslam import se2
from linslam.errors import InputError
from linslam.graph import EdgeKind
from linslam.linear.gauss_newton import assemble_normal
from linslam.linear.sparse_solve import factorize
from linslam.linear.structure import block_pattern
from linslam.methods import verification_estimator
from linslam.outliers import OutlierKnobs, remove_outliers
from linslam.outliers import verify as verify_module
from linslam.outliers.verify import relative_covariances, verify_unsupported
from tests.linslam.linear.builders import graph_from_truth, grid_with_loops, random_walk

#: the estimator of the verified graph the registry passes to the removal
VERIFY = verification_estimator()

SIGMA = np.array([0.02, 0.02, 0.01])
INFO = np.diag(1 / SIGMA**2)


def long_loop(seed: int, noise: bool = True):
    """An odometry chain of 40 poses with genuine closures (5, 30) and (12, 38): each closes a
    cycle of more than 5 edges, so no short path can verify it."""
    rng = np.random.default_rng(seed)
    truth = random_walk(40, rng)
    i = np.r_[np.arange(39), 5, 12]
    j = np.r_[np.arange(1, 40), 30, 38]
    return graph_from_truth(truth, i, j, INFO, noise_rng=rng if noise else None)


@pytest.mark.parametrize("blocks", [1 << 24, 40])
def test_relative_covariances_match_a_dense_inverse(monkeypatch, blocks):
    monkeypatch.setattr(verify_module, "RHS_BLOCK_ENTRIES", blocks)  # 40: one edge per block
    rng = np.random.default_rng(0)
    graph = grid_with_loops(4, 5, noise_rng=rng)
    n, anchor = graph.n_poses, 0
    poses = se2.compose(graph.truth, se2.exp(0.05 * rng.standard_normal((n, 3))))
    e, A_i, A_j = se2.residual_jacobians(poses[graph.i], poses[graph.j], graph.measurement)
    H, _ = assemble_normal(graph.i, graph.j, A_i, A_j, graph.information, e, n)
    free = np.r_[0:3 * anchor, 3 * anchor + 3:3 * n]
    H_inv = np.linalg.inv(H.toarray()[np.ix_(free, free)])
    ti, tj = np.array([0, 3, 7, 19]), np.array([19, 12, 8, 2])
    z = se2.between(poses[ti], poses[tj])
    _, J_i, J_j = se2.residual_jacobians(poses[ti], poses[tj], z)
    pattern = block_pattern(graph.i, graph.j, n, 3, anchor, "auto")
    fact = factorize(pattern.matrix(np.asarray(
        np.concatenate([A_i, A_j], 2).transpose(0, 2, 1) @ graph.information
        @ np.concatenate([A_i, A_j], 2))), preordered=True)
    got = relative_covariances(J_i, J_j, ti, tj, fact.solve, pattern.index)
    for k in range(len(ti)):
        J = np.zeros((3, 3 * n))
        J[:, 3 * ti[k]:3 * ti[k] + 3] = J_i[k]
        J[:, 3 * tj[k]:3 * tj[k] + 3] = J_j[k]
        want = J[:, free] @ H_inv @ J[:, free].T
        np.testing.assert_allclose(got[k], want, rtol=1e-8, atol=1e-12)


def test_genuine_statistic_follows_chi2_with_three_degrees_of_freedom():
    # the closure (5, 30) is tested against the graph without it: a linear-Gaussian test at
    # this noise level, so over noise draws its statistic is chi2(3) (mean 3)
    stats = []
    for seed in range(200):
        graph = long_loop(seed)
        res = remove_outliers(graph, OutlierKnobs(), estimate=VERIFY)
        assert np.isfinite(res.chi2[39]) and np.isfinite(res.chi2[40])
        stats.append(res.chi2[39])
    stats_arr = np.array(stats)
    assert abs(stats_arr.mean() - 3.0) < 0.6  # std of the mean: sqrt(6 / 200) = 0.17
    assert np.mean(stats_arr > chi2_distribution.ppf(0.95, 3)) < 0.12  # 5 % expected


def test_noise_free_unsupported_closures_are_exact():
    res = remove_outliers(long_loop(1, noise=False), OutlierKnobs(), estimate=VERIFY)
    assert res.kept.all()
    assert np.nanmax(res.chi2) < 1e-12


def test_false_unsupported_closure_is_rejected_and_genuine_ones_kept():
    for seed in range(5):
        graph = long_loop(seed)
        rng = np.random.default_rng(100 + seed)
        # a false closure claiming that poses 8 and 35 coincide, Vertigo-style
        z = np.r_[rng.normal(0, 0.3, 2), rng.normal(0, 0.17)]
        graph = graph.replace(
            i=np.r_[graph.i, 8], j=np.r_[graph.j, 35],
            measurement=np.vstack([graph.measurement, z]),
            information=np.concatenate([graph.information, INFO[None]]),
            kind=np.r_[graph.kinds(), EdgeKind.OUTLIER].astype(np.int8),
        )
        keep = remove_outliers(graph, OutlierKnobs(outlier_unsupported="keep"), estimate=VERIFY)
        drop = remove_outliers(graph, OutlierKnobs(outlier_unsupported="drop"), estimate=VERIFY)
        res = remove_outliers(graph, OutlierKnobs(outlier_unsupported="verify"), estimate=VERIFY)
        assert keep.rejected.tolist() == []
        assert drop.rejected.tolist() == [39, 40, 41]
        assert res.rejected.tolist() == [41]
        assert res.precision == 1.0 and res.recall == 1.0
        threshold = chi2_distribution.ppf(1 - 1e-4, 3)
        assert res.chi2[41] > threshold >= max(res.chi2[39], res.chi2[40])
        assert np.isnan(res.chi2[:39]).all()  # odometry is never tested


def test_verification_reports_the_verified_graph_and_its_threshold():
    graph = long_loop(2)
    kept = np.ones(graph.n_edges, dtype=bool)
    kept[[39, 40]] = False
    check = verify_unsupported(graph, kept, np.array([39, 40]), 1e-3, VERIFY)
    assert check.threshold == pytest.approx(chi2_distribution.ppf(0.999, 3))
    assert check.accepted.tolist() == (check.chi2 <= check.threshold).tolist()
    # the chain alone fits its odometry exactly: cost ~ 0 after the Gauss-Newton step
    assert check.cost_verified < 1e-9


@pytest.mark.parametrize("alpha", [0.0, 1.0, -0.1, float("nan")])
def test_alpha_out_of_range_is_refused(alpha):
    with pytest.raises(InputError, match="outlier_verify_alpha"):
        OutlierKnobs(outlier_verify_alpha=alpha)


def test_verification_refuses_a_disconnected_graph_by_name():
    from linslam.errors import SolverInputError

    rng = np.random.default_rng(4)
    truth = random_walk(50, rng)
    i = np.r_[np.arange(24), np.arange(25, 49), 2]
    j = np.r_[np.arange(1, 25), np.arange(26, 50), 20]  # (2, 20): unsupported, so tested
    graph = graph_from_truth(truth, i, j, INFO, noise_rng=rng)
    with pytest.raises(SolverInputError, match="outlier removal.*verify.*disconnected"):
        remove_outliers(graph, OutlierKnobs(), estimate=VERIFY)
    drop = remove_outliers(graph, OutlierKnobs(outlier_unsupported="drop"), estimate=VERIFY)
    assert drop.rejected.tolist() == [48]
