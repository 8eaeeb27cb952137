"""Re-simulation: the real graph's topology and information with fresh noise around a truth."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from datasets import registry
from datasets.resimulate import reference_optimum, resimulate, resimulate_dataset
from linslam.cost import edge_residuals, graph_cost
from linslam.errors import InputError
from linslam.spanning import spanning_tree_guess


@pytest.fixture(scope="module")
def intel(shared_data):
    return registry.load("intel", shared_data)


@pytest.fixture(scope="module")
def gtsam_lm():
    from linslam.methods import get_method

    try:
        return get_method("gtsam-lm")
    except InputError as err:
        pytest.skip(f"gtsam-lm back-end not registered (baselines not available): {err}")


def _chi2(graph, poses):
    e = edge_residuals(graph, poses)
    return np.einsum("mi,mij,mj->m", e, graph.information, e)


def test_explicit_truth_keeps_topology_and_information(intel):
    truth = spanning_tree_guess(intel)  # any poses serve as a truth for the noise model
    g = resimulate(intel, seed=1, optimum=truth)
    np.testing.assert_array_equal(g.i, intel.i)
    np.testing.assert_array_equal(g.j, intel.j)
    np.testing.assert_array_equal(g.information, intel.information)
    np.testing.assert_array_equal(g.truth, truth)
    np.testing.assert_array_equal(g.kind, intel.kinds())
    assert g.initial is None and g.components()[0] == 1


def test_noise_follows_the_graphs_own_information(intel):
    g = resimulate(intel, seed=2, optimum=spanning_tree_guess(intel))
    chi2 = float(_chi2(g, g.truth).sum())
    p = stats.chi2.sf(chi2, 3 * g.n_edges)
    assert 1e-3 < p < 1 - 1e-3, (chi2, 3 * g.n_edges)
    # whitened residuals L^T e (I = L L^T) have identity covariance
    L = np.linalg.cholesky(g.information)
    w = np.einsum("mji,mj->mi", L, edge_residuals(g, g.truth))
    m = len(w)
    se = np.sqrt((1 + np.eye(3)) / m)
    assert np.all(np.abs(np.cov(w.T) - np.eye(3)) < 5 * se)


def test_student_t_rescales_the_information(intel):
    dof = 5.0
    g = resimulate(intel, seed=3, optimum=spanning_tree_guess(intel), dof=dof)
    np.testing.assert_allclose(g.information, intel.information * (dof - 2) / dof, rtol=1e-9)
    q = _chi2(g, g.truth)
    assert stats.kurtosis(q) > stats.kurtosis(stats.chi2.rvs(3, size=len(q), random_state=0))


def test_first_n_poses(intel):
    g = resimulate(intel, seed=4, optimum=spanning_tree_guess(intel), n=300)
    assert g.n_poses == 300 and g.truth.shape == (300, 3)
    assert g.i.max() < 300 and g.j.max() < 300 and g.components()[0] == 1
    keep = (intel.i < 300) & (intel.j < 300)
    assert g.n_edges == int(keep.sum())


def test_deterministic_and_seed_dependent(intel):
    truth = spanning_tree_guess(intel)
    a, b = resimulate(intel, 5, optimum=truth), resimulate(intel, 5, optimum=truth)
    np.testing.assert_array_equal(a.measurement, b.measurement)
    assert not np.array_equal(a.measurement, resimulate(intel, 6, optimum=truth).measurement)


def test_wrong_optimum_shape_raises(intel):
    with pytest.raises(InputError):
        resimulate(intel, 0, optimum=np.zeros((10, 3)))


def test_reference_optimum_is_intels_known_optimum(intel, gtsam_lm):
    """DESIGN.md: GTSAM LM to convergence reaches 22.502 on intel.g2o."""
    optimum = reference_optimum(intel)
    assert graph_cost(intel, optimum) == pytest.approx(22.502, abs=1e-3)


def test_resimulate_dataset_uses_the_optimum_as_truth(shared_data, gtsam_lm):
    g = resimulate_dataset("intel", seed=7, data_dir=shared_data)
    intel = registry.load("intel", shared_data)
    np.testing.assert_allclose(g.truth, reference_optimum(intel))
    assert g.name == "resimulate:intel(seed=7)"
    chi2 = float(_chi2(g, g.truth).sum())
    assert 1e-3 < stats.chi2.sf(chi2, 3 * g.n_edges) < 1 - 1e-3
