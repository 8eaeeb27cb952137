"""`generate` and `write_outputs`: every kind, determinism of bytes, files that read back."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from datasets.generate import GenerateConfig, base_graph, dead_reckoning, generate, write_outputs
from linslam import se2
from linslam.cost import edge_residuals
from linslam.errors import InputError
from linslam.graph import EdgeKind

FULL = dict(gps_every=10, gps_sigma=2.0, outliers=0.1, outlier_policy="local-group")


@pytest.fixture(scope="module")
def resim_ok(shared_data):
    from linslam.methods import get_method

    try:
        get_method("gtsam-lm")
    except InputError as err:
        pytest.skip(f"gtsam-lm back-end not registered (baselines not available): {err}")
    return shared_data


def _chi2_p(graph):
    inl = graph.kinds() != EdgeKind.OUTLIER
    e = edge_residuals(graph, graph.truth)[inl]
    chi2 = float(np.einsum("mi,mij,mj->", e, graph.information[inl], e))
    return stats.chi2.sf(chi2, e.size)


@pytest.mark.parametrize("kind", ["manhattan", "intel"])
def test_synthetic_kinds_are_valid_connected_and_consistent(kind):
    g = generate(kind, seed=11, **FULL)
    assert g.components()[0] == 1
    assert g.truth is not None and g.gps is not None and len(g.gps) == -(-g.n_poses // 10)
    kinds = g.kinds()
    assert set(np.unique(kinds)) == {EdgeKind.ODOMETRY, EdgeKind.LOOP, EdgeKind.OUTLIER}
    assert 1e-3 < _chi2_p(g) < 1 - 1e-3


@pytest.mark.parametrize("kind", ["resimulate:intel", "resimulate:manhattan"])
def test_resimulate_kinds(kind, resim_ok):
    g = generate(kind, seed=2, data_dir=str(resim_ok), **FULL)
    assert g.components()[0] == 1
    assert np.sum(g.kinds() == EdgeKind.OUTLIER) > 0 and g.gps is not None
    assert 1e-3 < _chi2_p(g) < 1 - 1e-3


def test_noise_options_set_the_written_information():
    g = generate("intel", n=300, seed=1, noise_t=0.05, noise_r=0.01)
    np.testing.assert_allclose(g.information, np.broadcast_to(
        np.diag([400.0, 400.0, 1e4]), g.information.shape))
    t = generate("intel", n=300, seed=1, noise_t=0.05, noise_r=0.01, noise_dof=5.0)
    np.testing.assert_allclose(t.information, g.information * 3 / 5)


def test_gps_and_outliers_do_not_change_the_base_graph():
    plain = generate("manhattan", n=1000, seed=3)
    full = generate("manhattan", n=1000, seed=3, **FULL)
    m = plain.n_edges
    np.testing.assert_array_equal(full.measurement[:m], plain.measurement)
    np.testing.assert_array_equal(full.truth, plain.truth)


def test_same_config_writes_identical_bytes(tmp_path):
    config = GenerateConfig(kind="intel", n=500, seed=4, **FULL)
    a = write_outputs(tmp_path / "a" / "run", generate(config))
    b = write_outputs(tmp_path / "b" / "run", generate(config))
    assert set(a) == {"graph", "truth", "gps", "labels"}
    for key in a:
        assert a[key].read_bytes() == b[key].read_bytes(), key
    c = write_outputs(tmp_path / "c" / "run", generate(config, seed=5))
    assert c["graph"].read_bytes() != a["graph"].read_bytes()


def test_written_files_read_back(tmp_path):
    from linslam.io import read_g2o, read_gps_csv, read_labels_csv, read_trajectory_csv

    g = generate("manhattan", n=800, seed=6, **FULL)
    paths = write_outputs(tmp_path / "m", g)
    back = read_g2o(paths["graph"])
    np.testing.assert_array_equal(back.i, g.i)
    np.testing.assert_array_equal(back.measurement, g.measurement)
    np.testing.assert_array_equal(back.information, g.information)
    np.testing.assert_array_equal(back.initial, dead_reckoning(g))
    ids, truth = read_trajectory_csv(paths["truth"])
    np.testing.assert_array_equal(ids, np.arange(800))
    np.testing.assert_array_equal(truth, g.truth)
    edge, kind = read_labels_csv(paths["labels"])
    np.testing.assert_array_equal(edge, np.arange(g.n_edges))
    np.testing.assert_array_equal(kind, g.kinds())
    node, lat, lon, sigma = read_gps_csv(paths["gps"])
    np.testing.assert_array_equal(node, g.gps.node)
    np.testing.assert_array_equal(lat, g.gps.lat)
    np.testing.assert_array_equal(sigma, 2.0)


def test_no_gps_file_without_gps(tmp_path):
    paths = write_outputs(tmp_path / "x", generate("intel", n=100, seed=0))
    assert "gps" not in paths and not (tmp_path / "x.gps.csv").exists()


def test_dead_reckoning_composes_the_odometry_from_the_true_start():
    g = generate("intel", n=400, seed=7, outlier_count=20)
    dr = dead_reckoning(g)
    np.testing.assert_allclose(dr[0], g.truth[0], atol=1e-12)
    odo = g.kinds() == EdgeKind.ODOMETRY
    np.testing.assert_allclose(se2.between(dr[g.i[odo]], dr[g.j[odo]]), g.measurement[odo],
                               atol=1e-9)


def test_config_errors():
    with pytest.raises(InputError, match="unknown kind"):
        GenerateConfig(kind="city")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="own information"):
        GenerateConfig(kind="resimulate:intel", noise_t=0.1)
    with pytest.raises(InputError):
        GenerateConfig(n=1)
    with pytest.raises(InputError):
        GenerateConfig(noise_r=-0.1)


def test_default_sizes():
    assert base_graph(GenerateConfig(kind="manhattan")).n_poses == 3500
    assert base_graph(GenerateConfig(kind="intel")).n_poses == 1728


@pytest.mark.parametrize("kind", ["manhattan", "intel"])
def test_noise_spread_one_is_the_default_model_bit_for_bit(kind):
    a = generate(kind, n=500, seed=3)
    b = generate(kind, n=500, seed=3, noise_spread=1.0)
    for f in ("i", "j", "measurement", "information", "truth", "kind"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f


@pytest.mark.parametrize("kind", ["manhattan", "intel"])
def test_noise_spread_gives_per_edge_information_consistent_with_the_noise(kind):
    base = generate(kind, n=1500, seed=4)
    g = generate(kind, n=1500, seed=4, noise_spread=4.0)
    assert g.components()[0] == 1
    assert np.array_equal(g.truth, base.truth) and np.array_equal(g.i, base.i)
    assert np.unique(g.information[:, 0, 0]).size == g.n_edges
    assert np.abs(g.information[:, 0, 1]).min() > 0  # correlated x-y on every edge
    assert np.array_equal(g.information, np.swapaxes(g.information, -1, -2))
    assert np.all(np.linalg.eigvalsh(g.information)[:, 0] > 0)
    assert 1e-3 < _chi2_p(g) < 1 - 1e-3


def test_noise_t_y_sets_anisotropic_information():
    g = generate("intel", n=300, seed=1, noise_t=0.15, noise_t_y=0.05, noise_r=0.01)
    np.testing.assert_allclose(g.information, np.broadcast_to(
        np.diag([1 / 0.15**2, 1 / 0.05**2, 1e4]), g.information.shape))


def test_noise_spread_options_and_errors():
    from datasets.generate import config_from_cli

    assert config_from_cli("manhattan", noise_spread=2.5).noise_spread == 2.5
    with pytest.raises(InputError):
        GenerateConfig(noise_spread=0.5)
    with pytest.raises(InputError):
        GenerateConfig(noise_t_y=0.0)
    with pytest.raises(InputError):
        GenerateConfig(kind="resimulate:intel", noise_spread=2.0)


def test_lc_prob_sets_the_manhattan_closure_rate():
    from datasets.generate import generate as gen

    few = gen("manhattan", n=600, seed=0, lc_prob=0.0)
    assert few.n_edges == 599
    with pytest.raises(InputError, match="lc_prob"):
        gen("intel", n=100, lc_prob=0.1)


def test_gps_options_are_gps_config_fields_under_their_option_names():
    """Each GpsConfig field is set by exactly one generator option, of the same type and (but
    for gps_every, whose None means no GPS) the same default."""
    import dataclasses

    from datasets.generate import GPS_OPTIONS
    from datasets.gps import GpsConfig
    from linslam.config import field_types

    gps, options = field_types(GpsConfig), field_types(GenerateConfig)
    assert sorted(GPS_OPTIONS.values()) == sorted(gps)
    defaults = GenerateConfig()
    for option, name in GPS_OPTIONS.items():
        assert options[option] == gps[name], option
        if option != "gps_every":
            assert getattr(defaults, option) == getattr(GpsConfig(), name), option
    config = GenerateConfig(gps_every=3, gps_sigma=0.5, gps_error="gauss-markov", gps_tau=9.0)
    assert config.gps_config() == dataclasses.replace(
        GpsConfig(), every=3, sigma_m=0.5, error="gauss-markov", tau_s=9.0)


def test_the_memory_guard_follows_each_generator_s_growth():
    """The guard refuses only what cannot fit: the Manhattan-like generator's memory grows
    linearly (its world grows with n), so a million poses fit a 24 GB machine, while the
    Intel-like one (fixed world, close pairs growing as n^2) is refused far sooner."""
    from datasets.generate import GenerateConfig, memory_estimate_bytes

    manhattan = [memory_estimate_bytes(GenerateConfig(kind="manhattan", n=n))
                 for n in (10_000, 100_000, 1_000_000)]
    assert manhattan[2] == pytest.approx(10 * manhattan[1]) == pytest.approx(100 * manhattan[0])
    assert manhattan[2] < 24e9
    intel = [memory_estimate_bytes(GenerateConfig(kind="intel", n=n)) for n in (10_000, 100_000)]
    assert intel[1] > 50 * intel[0]
