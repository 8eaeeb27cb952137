"""The delayed-state EKF back-end: exact on chains, close to LM with a loop, refusals."""

from __future__ import annotations

import time
from pathlib import Path

import gtsam
import numpy as np
import pytest

from baselines.ekf import (
    STEP_AUGMENT,
    STEP_GPS,
    STEP_UPDATE,
    EkfConfig,
    between_jacobians,
    compose_jacobians,
    memory_estimate_bytes,
    run_ekf,
    schedule,
    solve,
    tangent_frame,
)
from linslam import methods, se2
from linslam.cost import graph_cost
from linslam.errors import SolverError
from linslam.graph import GpsFixes, PoseGraph

# ----- helpers --------------------------------------------------------------------------------


def _compose_chain(start: np.ndarray, z: np.ndarray) -> np.ndarray:
    out = [np.asarray(start, dtype=float)]
    for zk in z:
        out.append(se2.compose(out[-1], zk))
    return np.array(out)


def _angle_diff(a: np.ndarray, b: np.ndarray) -> float:
    d = a - b
    d[..., 2] = se2.wrap_angle(d[..., 2])
    return float(np.abs(d).max())


def _random_info(rng: np.random.Generator, m: int) -> np.ndarray:
    """Full (non-diagonal) SPD information matrices, like intel.g2o's."""
    A = rng.normal(size=(m, 3, 3))
    return 50.0 * A @ A.transpose(0, 2, 1) + 100.0 * np.eye(3)


def _chain(seed: int, n: int = 40) -> PoseGraph:
    rng = np.random.default_rng(seed)
    z = np.c_[rng.uniform(0.5, 1.5, n - 1), rng.normal(0, 0.2, n - 1), rng.normal(0, 0.3, n - 1)]
    start = np.array([2.0, -1.0, 0.7])
    initial = _compose_chain(start, z)
    return PoseGraph(n, np.arange(n - 1), np.arange(1, n), z, _random_info(rng, n - 1),
                     initial=initial)


def _lm(graph: PoseGraph, init: np.ndarray, prior_sigma: float,
        extra: list | None = None) -> tuple[np.ndarray, gtsam.NonlinearFactorGraph, gtsam.Values]:
    """GTSAM LM to machine precision: full-information between factors, prior on the anchor."""
    fg = gtsam.NonlinearFactorGraph()
    for e in range(graph.n_edges):
        fg.add(gtsam.BetweenFactorPose2(
            int(graph.i[e]), int(graph.j[e]), gtsam.Pose2(*graph.measurement[e]),
            gtsam.noiseModel.Gaussian.Information(graph.information[e])))
    a = graph.anchor
    prior = graph.initial[a] if graph.initial is not None else np.zeros(3)
    fg.add(gtsam.PriorFactorPose2(a, gtsam.Pose2(*prior),
                                  gtsam.noiseModel.Isotropic.Sigma(3, prior_sigma)))
    for f in extra or []:
        fg.add(f)
    values = gtsam.Values()
    for k in range(graph.n_poses):
        values.insert(k, gtsam.Pose2(*init[k]))
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(0.0)
    params.setAbsoluteErrorTol(0.0)
    params.setMaxIterations(100)
    res = gtsam.LevenbergMarquardtOptimizer(fg, values, params).optimize()
    X = np.array([[res.atPose2(k).x(), res.atPose2(k).y(), res.atPose2(k).theta()]
                  for k in range(graph.n_poses)])
    return X, fg, res


def _circle_with_loop(seed: int, scale: float, n: int = 20) -> PoseGraph:
    """A noisy circle of n unit steps and one loop closure n-1 -> 0; sigmas 0.05 m, 0.01 rad
    times `scale` (the unit draws are fixed by the seed, so `scale` scales one noise draw)."""
    truth = _compose_chain(np.zeros(3), np.tile([1.0, 0.0, 2 * np.pi / n], (n - 1, 1)))
    i, j = np.r_[np.arange(n - 1), 0], np.r_[np.arange(1, n), n - 1]
    sig = scale * np.array([0.05, 0.05, 0.01])
    w = np.random.default_rng(seed).normal(size=(n, 3))
    meas = se2.compose(se2.between(truth[i], truth[j]), se2.exp(w * sig))
    info = np.tile(np.diag(1.0 / sig**2), (n, 1, 1))
    return PoseGraph(n, i, j, meas, info, truth=truth)


def _grid_truth(rng: np.random.Generator, n: int, size: int = 4) -> np.ndarray:
    """A random walk on a small grid (unit moves, quarter turns), revisiting cells often."""
    cell, h = np.zeros(2, dtype=int), 0
    dirs = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]])
    out = [np.r_[cell, 0.0]]
    for _ in range(n - 1):
        for turn in rng.permutation([0, 0, 0, 1, 3, 2]):
            nh = (h + turn) % 4
            if np.all(np.abs(cell + dirs[nh]) <= size):
                break
        h, cell = nh, cell + dirs[nh]
        out.append(np.r_[cell, h * np.pi / 2])
    T = np.array(out, dtype=float)
    T[:, 2] = se2.wrap_angle(T[:, 2])
    return T


def _grid_graph(seed: int, n: int, noise: float, reverse_some: bool = False) -> PoseGraph:
    """Grid walk with odometry and loop closures to earlier poses in the same cell."""
    rng = np.random.default_rng(seed)
    truth = _grid_truth(rng, n)
    i, j = list(range(n - 1)), list(range(1, n))
    for b in range(4, n):
        same = np.flatnonzero(np.all(truth[: b - 3, :2] == truth[b, :2], axis=1))
        if len(same) and rng.random() < 0.5:
            i.append(int(rng.choice(same)))
            j.append(b)
    i_arr, j_arr = np.array(i), np.array(j)
    if reverse_some:  # store some edges backwards, measured as j -> i
        flip = rng.random(len(i_arr)) < 0.3
        i_arr, j_arr = np.where(flip, j_arr, i_arr), np.where(flip, i_arr, j_arr)
    m = len(i_arr)
    meas = se2.between(truth[i_arr], truth[j_arr])
    if noise > 0:
        meas = se2.compose(meas, se2.exp(rng.normal(size=(m, 3)) * noise))
    info = np.tile(np.eye(3) / max(noise, 0.01) ** 2, (m, 1, 1))
    return PoseGraph(n, i_arr, j_arr, meas, info, truth=truth, initial=truth.copy())


# ----- Jacobians against finite differences ---------------------------------------------------


def _numeric_jacobian(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        diff = f(x + d) - f(x - d)
        diff[2] = se2.wrap_angle(diff[2])
        cols.append(diff / (2 * h))
    return np.stack(cols, axis=1)


@pytest.mark.parametrize("seed", range(5))
def test_jacobians_match_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = np.r_[rng.normal(size=2) * 3, rng.uniform(-np.pi, np.pi)]
    b = np.r_[rng.normal(size=2) * 3, rng.uniform(-np.pi, np.pi)]
    J_a, J_b = compose_jacobians(a, b)
    np.testing.assert_allclose(J_a, _numeric_jacobian(lambda x: se2.compose(x, b), a), atol=1e-8)
    np.testing.assert_allclose(J_b, _numeric_jacobian(lambda x: se2.compose(a, x), b), atol=1e-8)
    H_i, H_j = between_jacobians(a, b)
    np.testing.assert_allclose(H_i, _numeric_jacobian(lambda x: se2.between(x, b), a), atol=1e-8)
    np.testing.assert_allclose(H_j, _numeric_jacobian(lambda x: se2.between(a, x), b), atol=1e-8)
    # inverse(z) = between(z, 0): the Jacobian used when a pose is brought in backwards
    J_inv = between_jacobians(a, np.zeros(3))[0]
    np.testing.assert_allclose(J_inv, _numeric_jacobian(se2.inverse, a), atol=1e-8)
    # T (+) Exp(d) = T + G(T) d to first order: the map from GTSAM's tangent space
    G = tangent_frame(a)
    np.testing.assert_allclose(
        G, _numeric_jacobian(lambda d: se2.compose(a, se2.exp(d)), np.zeros(3)), atol=1e-8)


def test_jacobians_broadcast() -> None:
    rng = np.random.default_rng(9)
    a, b = rng.normal(size=(7, 3)), rng.normal(size=(7, 3))
    J_a, _ = compose_jacobians(a, b)
    H_i, H_j = between_jacobians(a, b)
    assert J_a.shape == H_i.shape == H_j.shape == (7, 3, 3)
    np.testing.assert_array_equal(H_i[3], between_jacobians(a[3], b[3])[0])


# ----- pure odometry chain: exact ------------------------------------------------------------


@pytest.mark.parametrize("seed", range(3))
def test_chain_mean_is_composed_odometry_and_the_lm_optimum(seed: int) -> None:
    g = _chain(seed)
    run = run_ekf(g)
    assert g.initial is not None
    odo = _compose_chain(g.initial[0], g.measurement)
    assert _angle_diff(run.poses, odo) < 1e-12
    # LM from a perturbed start converges to the zero-residual optimum (error ~1e-25)
    init = odo + np.random.default_rng(seed).normal(0, 0.05, odo.shape)
    X, _, _ = _lm(g, init, prior_sigma=1e-6)
    assert _angle_diff(run.poses, X) < 1e-9
    assert graph_cost(g, run.poses) < 1e-20


@pytest.mark.parametrize("prior_sigma", [1e-6, 1e-3, 0.1])
def test_chain_covariance_equals_gtsam_marginals(prior_sigma: float) -> None:
    """On a chain both linearise the same maps at the same point (zero residuals), so the
    EKF's propagated covariance equals GTSAM's marginal exactly up to rounding, after mapping
    GTSAM's tangent-space covariance to (x, y, theta) coordinates: G Sigma G^T. The figure
    measured is ~2e-11 relative (GTSAM's Cholesky of an information matrix with condition
    number up to ~1e14); 1e-9 leaves room for BLAS differences only."""
    g = _chain(0)
    run = run_ekf(g, EkfConfig(prior_sigma=prior_sigma))
    X, fg, res = _lm(g, run.poses, prior_sigma)
    marginals = gtsam.Marginals(fg, res)
    for k in (g.n_poses // 2, g.n_poses - 1):
        G = tangent_frame(X[k])
        expected = G @ marginals.marginalCovariance(k) @ G.T
        got = run.pose_covariances[k]
        assert np.abs(got - expected).max() <= 1e-9 * np.abs(expected).max()


# ----- one loop closure: close to LM ---------------------------------------------------------


def test_one_loop_closure_is_close_to_lm() -> None:
    """The EKF makes one Gauss-Newton step from the odometry linearisation; LM iterates. The
    gap is second order in the correction Delta = x_LM - x_odometry. Measured on 10 seeds with
    sigmas 0.05 m / 0.01 rad (|Delta| up to 0.5): gap / |Delta|^2 between 0.004 and 0.11 (the
    curvature of between() in the heading is the lever arm, ~3 m on this circle). The bound
    0.3 |Delta|^2 is ~3x the largest measured ratio. Scaling one noise draw by 1/2 must scale
    the gap by 1/4 (measured 0.247..0.261 on 6 seeds), which is what makes it second order."""
    n = 20
    for seed in range(10):
        g = _circle_with_loop(seed, 1.0, n)
        ekf = run_ekf(g).poses
        odo = _compose_chain(np.zeros(3), g.measurement[: n - 1])
        X, _, _ = _lm(g, odo, 1e-6)
        delta, gap = _angle_diff(X, odo), _angle_diff(X, ekf)
        assert delta > 1e-3  # the loop closure really moves the chain
        assert gap <= 0.3 * delta**2, (seed, gap, delta)
        assert graph_cost(g, ekf) >= graph_cost(g, X) - 1e-9  # LM's is the optimum
    for seed in range(3):
        gaps = []
        for scale in (1.0, 0.5):
            g = _circle_with_loop(seed, scale, n)
            odo = _compose_chain(np.zeros(3), g.measurement[: n - 1])
            X, _, _ = _lm(g, odo, 1e-6)
            gaps.append(_angle_diff(X, run_ekf(g).poses))
        assert 0.2 < gaps[1] / gaps[0] < 0.3, (seed, gaps)


# ----- exact recovery and the time order -----------------------------------------------------


def test_noise_free_graph_is_recovered_exactly() -> None:
    """Every innovation is zero, so the mean stays at the composed (true) poses, including
    edges stored backwards, a broken odometry chain and an anchor in the middle."""
    g = _grid_graph(4, 120, 0.0, reverse_some=True)
    broken = g.with_edges(~((np.minimum(g.i, g.j) == 59) & (np.abs(g.i - g.j) == 1)))
    assert broken.components()[0] == 1
    assert g.truth is not None
    for graph in (g, broken, broken.replace(fixed=np.array([70]))):
        run = run_ekf(graph)
        assert _angle_diff(run.poses, g.truth) < 1e-9


def test_schedule_augments_across_a_broken_chain() -> None:
    """Chain 0..9 without (4, 5); a loop (3, 7) brings 7 in, (6, 7) then brings 6 in backwards,
    and (5, 6), parked while neither end was known, brings 5 in backwards."""
    n = 10
    i = np.r_[[0, 1, 2, 3, 5, 6, 7, 8], 3]
    j = np.r_[[1, 2, 3, 4, 6, 7, 8, 9], 7]
    truth = _compose_chain(np.zeros(3), np.tile([1.0, 0.0, 0.3], (n - 1, 1)))
    g = PoseGraph(n, i, j, se2.between(truth[i], truth[j]), np.tile(np.eye(3), (9, 1, 1)))
    kinds, refs, srcs = schedule(g)
    assert list(kinds) == [STEP_AUGMENT] * 9  # a tree: no updates
    edges = [(int(i[e]), int(j[e]), int(s)) for e, s in zip(refs, srcs, strict=True)]
    assert edges[:4] == [(0, 1, 0), (1, 2, 1), (2, 3, 2), (3, 4, 3)]
    assert edges[4:7] == [(3, 7, 3), (6, 7, 7), (5, 6, 6)]
    assert _angle_diff(run_ekf(g).poses, truth) < 1e-12


def test_odometry_augments_before_a_loop_closure_to_the_same_pose() -> None:
    g = _grid_graph(1, 60, 0.02)
    kinds, refs, srcs = schedule(g)
    aug = refs[kinds == STEP_AUGMENT]
    assert np.all(np.abs(g.i[aug] - g.j[aug]) == 1)  # every pose enters by its odometry
    assert (kinds == STEP_UPDATE).sum() == g.n_edges - (g.n_poses - 1)
    hi = np.maximum(g.i, g.j)[refs]
    assert np.all(np.diff(hi) >= 0)  # time order


def test_joseph_keeps_covariance_symmetric_positive_definite() -> None:
    """After many loop-closure updates P is symmetric to rounding (measured ~1e-14 of max |P|
    on an 800-pose grid graph after 2100 updates; bound 1e-12) and positive definite: its
    smallest eigenvalue is ~prior_sigma^2 = 1e-12 (the anchor), far above rounding (1e-16 of
    P's largest entry), and the short form gives the same answer."""
    g = _grid_graph(2, 150, 0.02)
    assert g.n_edges - g.n_poses > 30
    run = run_ekf(g, EkfConfig(pending_rank=30))
    P = run.P
    assert np.abs(P - P.T).max() <= 1e-12 * np.abs(P).max()
    eig = np.linalg.eigvalsh(0.5 * (P + P.T))
    assert eig[0] > 0.5e-12
    np.testing.assert_array_equal(run.pose_covariances, run.pose_covariances.transpose(0, 2, 1))
    short = run_ekf(g, EkfConfig(joseph=False))
    assert _angle_diff(run.poses, short.poses) < 1e-9
    np.testing.assert_allclose(short.P, P, atol=1e-12 * np.abs(P).max())


# ----- GPS -----------------------------------------------------------------------------------


def _with_gps(g: PoseGraph, nodes: np.ndarray, xy: np.ndarray, sigma: float) -> PoseGraph:
    k = len(nodes)
    fixes = GpsFixes(node=nodes, lat=np.zeros(k), lon=np.zeros(k), sigma_m=np.full(k, sigma),
                     planar=xy)
    return g.replace(gps=fixes)


def test_gps_update_pulls_toward_the_fix() -> None:
    g = _chain(1)
    base = run_ekf(g)
    last = g.n_poses - 1
    fix = base.poses[last, :2] + np.array([3.0, -2.0])
    before = np.linalg.norm(base.poses[last, :2] - fix)
    sig = float(np.sqrt(base.pose_covariances[last, :2, :2].trace() / 2))
    for sigma, close in ((sig, None), (1e-6 * sig, 1e-4)):
        run = run_ekf(_with_gps(g, np.array([last]), fix[None], sigma))
        after = np.linalg.norm(run.poses[last, :2] - fix)
        assert after < 0.9 * before
        assert np.trace(run.pose_covariances[last, :2, :2]) < np.trace(
            base.pose_covariances[last, :2, :2])
        if close is not None:  # a near-exact fix puts the pose on it
            assert after < close * before
    assert (run.step_kinds == STEP_GPS).sum() == 1 and run.step_kinds[-1] == STEP_GPS
    ignored = run_ekf(_with_gps(g, np.array([last]), fix[None], sig), EkfConfig(gps=False))
    np.testing.assert_array_equal(ignored.poses, base.poses)


def test_gps_fix_is_fused_at_its_time() -> None:
    g = _grid_graph(3, 40, 0.02)
    assert g.truth is not None
    nodes = np.array([10, 0])
    gg = _with_gps(g, nodes, g.truth[nodes, :2], 0.5)
    kinds, refs, _ = schedule(gg, nodes)
    pos = np.flatnonzero(kinds == STEP_GPS)
    hi = np.maximum(g.i, g.j)
    assert refs[pos[0]] == 1 and refs[pos[1]] == 0  # the fix on pose 0 comes first
    for p in pos:
        node = nodes[refs[p]]
        before = refs[:p][kinds[:p] != STEP_GPS]
        after = refs[p + 1:][kinds[p + 1:] != STEP_GPS]
        assert np.all(hi[before] <= node) and np.all(hi[after] > node)


def test_gps_without_planar_positions_is_refused() -> None:
    g = _chain(0)
    fixes = GpsFixes(node=np.array([3]), lat=np.array([30.0]), lon=np.array([120.0]),
                     sigma_m=np.array([1.0]))
    with pytest.raises(SolverError, match="planar"):
        run_ekf(g.replace(gps=fixes))


# ----- refusals ------------------------------------------------------------------------------


def test_memory_limit_refusal_names_the_size() -> None:
    g = _chain(0, n=30)
    with pytest.raises(SolverError, match=r"30 poses.*90 x 90.*memory_limit_gb=1e-06"):
        run_ekf(g, EkfConfig(memory_limit_gb=1e-6))
    assert memory_estimate_bytes(30, 192) == 8 * (90**2 * 2 + 2 * 90 * 192)


def test_default_limit_refuses_a_city10000_sized_graph_before_allocating() -> None:
    n = 10_000  # (3n)^2 doubles = 7.2 GB, 14.5 GB with the scratch and factors
    z = np.tile([1.0, 0.0, 0.0], (n - 1, 1))
    g = PoseGraph(n, np.arange(n - 1), np.arange(1, n), z, np.tile(np.eye(3), (n - 1, 1, 1)))
    t0 = time.perf_counter()
    with pytest.raises(SolverError, match=r"10000 poses.*30000 x 30000.*14\.5 GB"):
        methods.solve(g, "ekf")
    assert time.perf_counter() - t0 < 5.0


def test_disconnected_graph_is_refused() -> None:
    z = np.tile([1.0, 0.0, 0.1], (4, 1))
    g = PoseGraph(6, np.array([0, 1, 3, 4]), np.array([1, 2, 4, 5]), z,
                  np.tile(np.eye(3), (4, 1, 1)))
    with pytest.raises(SolverError, match="disconnected"):
        solve(g, EkfConfig())


def test_bad_config_values_are_input_errors() -> None:
    from linslam.errors import InputError

    with pytest.raises(InputError):
        methods.get_method("ekf").config({"memory_limit_gb": "-1"})
    with pytest.raises(InputError):
        methods.get_method("ekf").config({"prior_sigma": "0"})


# ----- the registered back-end ---------------------------------------------------------------


def test_registered_method_returns_a_complete_estimate() -> None:
    g = _grid_graph(5, 80, 0.02)
    est = methods.solve(g, "ekf", {"joseph": "false"})
    assert est.method == "ekf" and est.config["joseph"] is False
    d = est.diagnostics
    assert est.iterations == len(d["step_times"]) == len(d["step_sizes"]) == g.n_edges
    assert np.all(np.diff(d["step_sizes"]) >= 0) and d["step_sizes"][-1] == 3 * g.n_poses
    assert np.all(d["step_times"] > 0)
    assert est.cost is None  # a filter evaluates no objective: the harness scores its poses
    assert est.solve_s > 0 and est.setup_s > 0
    assert d["pose_covariances"].shape == (g.n_poses, 3, 3)
    assert np.all(np.abs(est.poses[:, 2]) <= np.pi)


def test_pending_rank_does_not_change_the_estimate() -> None:
    g = _grid_graph(6, 120, 0.02)
    a, b = run_ekf(g, EkfConfig(pending_rank=0)), run_ekf(g)
    assert _angle_diff(a.poses, b.poses) < 1e-10
    np.testing.assert_allclose(a.P, b.P, rtol=0, atol=1e-12 * np.abs(a.P).max())


def test_intel(shared_data: Path) -> None:
    """intel.g2o (1728 poses, 785 loop-closure updates, 4-11 s here): the single-pass filter's
    cost is above the optimum 22.502 (DESIGN.md; no estimate can be below it, up to its 1e-3
    relative accuracy) and measured at 22.5646, 0.28 % above; the bound 5 % is a regression
    guard far from the spanning-tree start's 2.9e4 and the file's initial guess's 277."""
    from linslam.io import read_graph

    g = read_graph(shared_data / "intel.g2o")
    est = solve(g, EkfConfig())
    assert est.iterations == g.n_edges
    assert 22.502 * (1 - 1e-3) <= graph_cost(g, est.poses) <= 22.502 * 1.05
    assert est.diagnostics["step_sizes"][-1] == 3 * g.n_poses
