"""GPS synthesis: schedules, error statistics, dropouts, multipath, projection round trip."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from datasets.gps import GpsConfig, attach_gps, scheduled_nodes, synthesize_gps_labelled
from datasets.manhattan import ManhattanConfig, generate_manhattan
from linslam.errors import InputError
from linslam.geo import HANGZHOU, LocalProjection


@pytest.fixture(scope="module")
def graph():
    return generate_manhattan(ManhattanConfig(n_poses=3000), seed=1)


def test_every_kth_pose():
    np.testing.assert_array_equal(scheduled_nodes(25, GpsConfig(every=10)), [0, 10, 20])


def test_rate_on_a_pose_timeline():
    # 10 Hz keyframes, 1 Hz GPS: every 10th pose
    c = GpsConfig(rate_hz=1.0, keyframe_hz=10.0)
    np.testing.assert_array_equal(scheduled_nodes(31, c), [0, 10, 20, 30])
    # 3 Hz GPS on 10 Hz keyframes: the poses nearest to t = k/3 s
    c = GpsConfig(rate_hz=3.0, keyframe_hz=10.0)
    np.testing.assert_array_equal(scheduled_nodes(11, c), [0, 3, 7, 10])
    # at or above the keyframe rate every pose gets one fix
    c = GpsConfig(rate_hz=20.0, keyframe_hz=10.0)
    np.testing.assert_array_equal(scheduled_nodes(6, c), np.arange(6))


def test_round_trip_truth_latlon_planar_within_a_millimetre(graph):
    config = GpsConfig(every=7, sigma_m=1e-9)
    fixes, _ = synthesize_gps_labelled(graph.truth, config, np.random.default_rng(0))
    back = LocalProjection(*HANGZHOU).to_planar(fixes.lat, fixes.lon)
    np.testing.assert_allclose(back, graph.truth[fixes.node, :2], atol=1e-3)
    np.testing.assert_allclose(back, fixes.planar, atol=1e-3)
    assert np.abs(back - fixes.planar).max() < 1e-6  # in fact far better


def test_round_trip_kilometres_away_at_another_origin():
    truth = np.array([[0.0, 0.0, 0.0], [5000.0, -3000.0, 0.0], [-12000.0, 8000.0, 1.0]])
    config = GpsConfig(every=1, sigma_m=1e-9, origin_lat=-33.9, origin_lon=18.4)
    fixes, _ = synthesize_gps_labelled(truth, config, np.random.default_rng(0))
    back = LocalProjection(-33.9, 18.4).to_planar(fixes.lat, fixes.lon)
    np.testing.assert_allclose(back, truth[:, :2], atol=1e-3)
    assert fixes.lat[0] == pytest.approx(-33.9, abs=1e-12)
    assert fixes.lon[0] == pytest.approx(18.4, abs=1e-12)


def test_error_is_gaussian_with_sigma_per_axis(graph):
    config = GpsConfig(every=1, sigma_m=2.5)
    fixes, _ = synthesize_gps_labelled(graph.truth, config, np.random.default_rng(1))
    err = fixes.planar - graph.truth[fixes.node, :2]
    chi2 = float(np.sum(err**2) / 2.5**2)
    p = stats.chi2.sf(chi2, err.size)
    assert 1e-3 < p < 1 - 1e-3
    np.testing.assert_array_equal(fixes.sigma_m, 2.5)


def test_dropout_rate(graph):
    config = GpsConfig(every=1, dropout=0.3)
    fixes, _ = synthesize_gps_labelled(graph.truth, config, np.random.default_rng(2))
    n = graph.n_poses
    assert abs(len(fixes) / n - 0.7) < 5 * np.sqrt(0.21 / n)
    assert np.all(np.diff(fixes.node) > 0)


def test_multipath_offsets_have_the_configured_length(graph):
    config = GpsConfig(every=1, sigma_m=1e-6, multipath_prob=0.1, multipath_m=30.0)
    fixes, multipath = synthesize_gps_labelled(graph.truth, config, np.random.default_rng(3))
    dist = np.linalg.norm(fixes.planar - graph.truth[fixes.node, :2], axis=1)
    np.testing.assert_allclose(dist[multipath], 30.0, atol=1e-4)
    assert np.all(dist[~multipath] < 1e-4)
    n = len(fixes)
    assert abs(multipath.mean() - 0.1) < 5 * np.sqrt(0.09 / n)


def test_attach_gps_and_determinism(graph):
    a = attach_gps(graph, GpsConfig(every=5), np.random.default_rng(4))
    b = attach_gps(graph, GpsConfig(every=5), np.random.default_rng(4))
    assert a.gps is not None and b.gps is not None
    np.testing.assert_array_equal(a.gps.lat, b.gps.lat)
    np.testing.assert_array_equal(a.gps.node, np.arange(0, graph.n_poses, 5))
    with pytest.raises(InputError):
        attach_gps(graph.replace(truth=None), GpsConfig(), np.random.default_rng(0))


@pytest.mark.parametrize(
    "kwargs",
    [dict(every=0), dict(every=None), dict(sigma_m=0.0), dict(dropout=1.0),
     dict(rate_hz=-1.0), dict(multipath_prob=2.0)],
)
def test_invalid_configs_raise_input_error(kwargs):
    with pytest.raises(InputError):
        GpsConfig(**kwargs)


def test_linear_recurrence_matches_the_loop():
    from datasets.gps import linear_recurrence

    rng = np.random.default_rng(5)
    a, u = rng.uniform(0, 1, 37), rng.normal(size=(37, 2))
    x, expect = np.zeros(2), []
    for k in range(37):
        x = a[k] * x + u[k]
        expect.append(x.copy())
    np.testing.assert_allclose(linear_recurrence(a, u), np.array(expect), atol=1e-14)


def test_gauss_markov_is_stationary_with_the_right_correlation():
    from datasets.gps import gauss_markov

    rng = np.random.default_rng(6)
    t = np.cumsum(rng.uniform(0.5, 1.5, 100_000))  # irregular times (dropouts, rates)
    b = gauss_markov(t, 2.0, 20.0, rng)
    assert abs(b.std() / 2.0 - 1) < 0.03 and abs(b.mean()) < 0.1
    # correlation at lag dt is exp(-dt/tau)
    lag = 20
    dt = np.median(t[lag:] - t[:-lag])
    r = np.corrcoef(b[:-lag, 0], b[lag:, 0])[0, 1]
    assert abs(r - np.exp(-dt / 20.0)) < 0.03
    # the first sample is already stationary
    first = np.array([gauss_markov(np.array([0.0, 1.0]), 2.0, 20.0, np.random.default_rng(s))[0]
                      for s in range(2000)])
    assert abs(first.std() / 2.0 - 1) < 0.05


def test_gauss_markov_errors_are_correlated_and_white_draws_unchanged(graph):
    white = GpsConfig(every=2, sigma_m=0.5)
    gm = GpsConfig(every=2, sigma_m=0.5, error="gauss-markov", bias_sigma_m=3.0, tau_s=50.0)
    a, _ = synthesize_gps_labelled(graph.truth, white, np.random.default_rng(7))
    b, _ = synthesize_gps_labelled(graph.truth, gm, np.random.default_rng(7))
    ea = a.planar - graph.truth[a.node, :2]
    eb = b.planar - graph.truth[b.node, :2]
    bias = eb - ea  # white draws come first, so the difference is the bias alone
    assert np.corrcoef(bias[:-1, 0], bias[1:, 0])[0, 1] > 0.9
    np.testing.assert_allclose(b.sigma_m, np.hypot(0.5, 3.0))
    np.testing.assert_allclose(a.sigma_m, 0.5)
    with pytest.raises(InputError, match="tau_s"):
        GpsConfig(error="gauss-markov", tau_s=0.0)
    with pytest.raises(InputError, match="error"):
        GpsConfig(error="pink")  # type: ignore[arg-type]
