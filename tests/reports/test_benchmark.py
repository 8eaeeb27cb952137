"""The benchmark table and the evo-form error statistics (`reports.benchmark`).

The statistics are checked against evo itself (a dev dependency) on a trajectory exported with
`linslam.io.write_tum`, and against evo's definitions written out here with 3x3 homogeneous
matrices, so the check stands without evo too.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from linslam.graph import EdgeKind, PoseGraph
from linslam.io import write_tum
from linslam.metrics import relative_pose_error, trajectory_error
from reports.benchmark import (
    STATISTICS,
    ape_errors,
    benchmark_table,
    benchmark_values,
    error_statistics,
    loop_closures,
    rpe_errors,
    statistics_table,
    statistics_values,
    trial_errors,
)


def walk(n: int, seed: int) -> np.ndarray:
    """A random planar trajectory (x, y, theta)."""
    rng = np.random.default_rng(seed)
    theta = np.cumsum(rng.normal(0.0, 0.3, n))
    step = rng.uniform(0.5, 1.5, n)
    x = np.cumsum(step * np.cos(theta))
    y = np.cumsum(step * np.sin(theta))
    return np.column_stack([x, y, np.angle(np.exp(1j * theta))])


def estimate_of(ref: np.ndarray, seed: int, sigma: float = 0.2) -> np.ndarray:
    """The reference moved by a rigid motion, with noise on every pose."""
    rng = np.random.default_rng(seed)
    c, s = np.cos(0.7), np.sin(0.7)
    xy = ref[:, :2] @ np.array([[c, s], [-s, c]]) + np.array([3.0, -2.0])
    noisy = xy + rng.normal(0.0, sigma, xy.shape)
    return np.column_stack([noisy, np.angle(np.exp(1j * (ref[:, 2] + 0.7 + rng.normal(
        0.0, 0.05, len(ref)))))])


def matrices(poses: np.ndarray) -> np.ndarray:
    """(n, 3, 3) homogeneous matrices of SE(2) poses."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    m = np.zeros((len(poses), 3, 3))
    m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1] = c, -s, s, c
    m[:, 0, 2], m[:, 1, 2], m[:, 2, 2] = poses[:, 0], poses[:, 1], 1.0
    return m


def evo_ape_written_out(est: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """evo's APE (translation part) after Umeyama's rigid alignment (no scale), from the
    definitions: R = U diag(1, det(U V^T)) V^T of the cross-covariance, t = mu_ref - R mu_est,
    error_i = |t_ref,i - (R t_est,i + t)|."""
    a, b = est[:, :2], ref[:, :2]
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((b - mb).T @ (a - ma) / len(a))
    d = np.diag([1.0, np.sign(np.linalg.det(u) * np.linalg.det(vt))])
    r = u @ d @ vt
    moved = a @ r.T + (mb - r @ ma)
    return np.linalg.norm(b - moved, axis=1)


def evo_rpe_written_out(est: np.ndarray, ref: np.ndarray, delta: int) -> np.ndarray:
    """evo's RPE (translation part, all pairs i, i + delta): the translation of
    (Q_i^-1 Q_j)^-1 (P_i^-1 P_j), Q the reference and P the estimate."""
    p, q = matrices(est), matrices(ref)
    out = []
    for i in range(len(est) - delta):
        q_rel = np.linalg.inv(q[i]) @ q[i + delta]
        p_rel = np.linalg.inv(p[i]) @ p[i + delta]
        out.append(np.linalg.norm((np.linalg.inv(q_rel) @ p_rel)[:2, 2]))
    return np.array(out)


def evo_statistics_written_out(e: np.ndarray) -> dict[str, float]:
    return {"rmse": np.sqrt(np.sum(e**2) / len(e)), "mean": np.sum(e) / len(e),
            "median": np.sort(e)[len(e) // 2] if len(e) % 2 else np.sort(e)[
                len(e) // 2 - 1: len(e) // 2 + 1].mean(),
            "std": np.sqrt(np.sum((e - e.mean()) ** 2) / len(e)), "min": e.min(),
            "max": e.max()}


@pytest.mark.parametrize("n", [2, 7, 60])
def test_the_errors_and_statistics_are_evo_s_definitions(n):
    ref = walk(n, 1)
    est = estimate_of(ref, 2)
    np.testing.assert_allclose(ape_errors(est, ref), evo_ape_written_out(est, ref),
                               rtol=1e-9, atol=1e-12)
    for delta in (1, 3):
        if n > delta:
            np.testing.assert_allclose(rpe_errors(est, ref, delta),
                                       evo_rpe_written_out(est, ref, delta), rtol=1e-9,
                                       atol=1e-12)
    e = ape_errors(est, ref)
    assert error_statistics(e) == pytest.approx(evo_statistics_written_out(e), rel=1e-12)
    assert list(error_statistics(e)) == list(STATISTICS)


def test_statistics_agree_with_evo_on_an_exported_trajectory(tmp_path):
    """`evo_ape tum REF EST --align` and `evo_rpe tum REF EST --all_pairs --delta 1
    --delta_unit f` through evo's own reader and metrics, on `write_tum` files."""
    pytest.importorskip("evo")
    from evo.core import metrics
    from evo.core.units import Unit
    from evo.tools import file_interface

    ref = walk(300, 3)
    est = estimate_of(ref, 4)
    ids = np.arange(len(ref))
    write_tum(tmp_path / "ref.tum", ids, ref)
    write_tum(tmp_path / "est.tum", ids, est)
    traj_ref = file_interface.read_tum_trajectory_file(str(tmp_path / "ref.tum"))
    traj_est = file_interface.read_tum_trajectory_file(str(tmp_path / "est.tum"))
    rpe = metrics.RPE(metrics.PoseRelation.translation_part, delta=1, delta_unit=Unit.frames,
                      all_pairs=True)
    rpe.process_data((traj_ref, traj_est))
    traj_est.align(traj_ref, correct_scale=False)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((traj_ref, traj_est))
    for ours, theirs in ((error_statistics(ape_errors(est, ref)), ape.get_all_statistics()),
                         (error_statistics(rpe_errors(est, ref, 1)), rpe.get_all_statistics())):
        for key in STATISTICS:
            assert ours[key] == pytest.approx(theirs[key], rel=1e-6, abs=1e-9), key


def test_rmse_is_the_ate_and_rpe_of_the_results_rows():
    ref = walk(80, 5)
    est = estimate_of(ref, 6)
    assert error_statistics(ape_errors(est, ref))["rmse"] == pytest.approx(
        trajectory_error(est, ref).ate_rmse, rel=1e-12)
    for delta in (1, 10):
        assert error_statistics(rpe_errors(est, ref, delta))["rmse"] == pytest.approx(
            relative_pose_error(est, ref, delta)[0], rel=1e-12)


def test_an_estimate_that_is_the_reference_moved_rigidly_has_zero_error():
    ref = walk(40, 7)
    est = estimate_of(ref, 8, sigma=0.0)
    est[:, 2] = np.angle(np.exp(1j * (ref[:, 2] + 0.7)))
    assert np.abs(ape_errors(est, ref)).max() < 1e-9
    assert np.abs(rpe_errors(est, ref, 1)).max() < 1e-9
    assert all(np.isnan(v) for v in error_statistics(np.array([])).values())


def chain_with_loops(n: int, loops: list[tuple[int, int]], kind=None) -> PoseGraph:
    i = np.array(list(range(n - 1)) + [a for a, _ in loops])
    j = np.array(list(range(1, n)) + [b for _, b in loops])
    m = len(i)
    return PoseGraph(n_poses=n, i=i, j=j, measurement=np.zeros((m, 3)),
                     information=np.broadcast_to(np.eye(3), (m, 3, 3)).copy(), kind=kind)


def test_loop_closures_are_the_edges_that_are_not_odometry():
    assert loop_closures(chain_with_loops(10, [(0, 5), (2, 9), (3, 3 + 1 + 1)])) == 3
    labelled = np.array([EdgeKind.ODOMETRY] * 9 + [EdgeKind.LOOP, EdgeKind.OUTLIER],
                        dtype=np.int8)
    assert loop_closures(chain_with_loops(10, [(0, 5), (4, 5)], kind=labelled)) == 2


def rows() -> pd.DataFrame:
    """Two data sets; a has two trials of m1 (medians taken), b has a truth beside its
    optimum (opt_* are the figures against the optimum), one trial is untimed."""
    return pd.DataFrame({
        "trial_id": ["t1", "t2", "t3", "t4", "t5"],
        "graph": ["a", "a", "a", "b", "b"], "method": ["m1", "m1", "m2", "m1", "m2"],
        "seed": [0, 1, 0, 0, 0], "poses": [10, 10, 10, 20, 20], "edges": [12, 12, 12, 25, 25],
        "f_star": [5.0, 5.0, 5.0, 7.0, 7.0], "f_ratio": [1.0, 1.2, 1.1, 1.0, 3.0],
        "reference": ["optimum"] * 3 + ["truth"] * 2,
        "ate_rmse": [0.1, 0.3, 0.05, 9.0, 9.0], "opt_ate_rmse": [np.nan] * 3 + [0.2, 0.1],
        "rpe_1": [0.01, 0.03, 0.02, 9.0, 9.0], "opt_rpe_1": [np.nan] * 3 + [0.5, 0.4],
        "rpe_10": [0.1, 0.2, 0.3, 9.0, 9.0], "opt_rpe_10": [np.nan] * 3 + [1.0, 2.0],
        "time.first_s": [0.01, 0.03, 0.5, 0.2, np.nan],
        "time.first_setup_s": [0.001, 0.003, 0.1, 0.05, np.nan],
        "time.first_solve_s": [0.009, 0.027, 0.4, 0.15, np.nan],
        "time.median_s": [0.005, 0.007, 0.4, 0.1, np.nan],
        "time.median_setup_s": [0.001, 0.001, 0.1, 0.02, np.nan],
        "time.median_solve_s": [0.004, 0.006, 0.3, 0.08, np.nan],
        "total_s": [0.01, 0.03, 0.5, 0.2, 0.9], "setup_s": [0.001, 0.003, 0.1, 0.05, 0.3],
        "solve_s": [0.009, 0.027, 0.4, 0.15, 0.6],
    })


def test_benchmark_values_take_medians_and_the_figures_against_the_optimum():
    v = benchmark_values(rows(), {"t1": 2, "t2": 2, "t3": 2, "t4": 5, "t5": 5})
    assert list(zip(v["graph"], v["method"], strict=True)) == [
        ("a", "m1"), ("a", "m2"), ("b", "m1"), ("b", "m2")]
    assert list(v["n"]) == [2, 1, 1, 1]
    first = v.iloc[0]
    assert first["ate_vs_optimum_m"] == pytest.approx(0.2)  # median of 0.1 and 0.3
    assert first["time_first_ms"] == pytest.approx(20.0)
    assert first["f_ratio"] == pytest.approx(1.1)
    assert list(v["loop_closures"]) == [2, 2, 5, 5]
    # b is scored against its truth: the optimum's figures are opt_*
    assert list(v["ate_vs_optimum_m"][2:]) == pytest.approx([0.2, 0.1])
    assert list(v["rpe_10_m"][2:]) == pytest.approx([1.0, 2.0])
    # the untimed trial falls back to its single call, and has no repeat median
    last = v.iloc[3]
    assert last["time_first_ms"] == pytest.approx(900.0)
    assert last["time_first_setup_ms"] == pytest.approx(300.0)
    assert np.isnan(last["time_median_ms"])


def test_benchmark_table_has_a_block_per_data_set_and_bolds_the_best(tmp_path):
    v = benchmark_values(rows(), {"t1": 2, "t2": 2, "t3": 2, "t4": 5, "t5": 5})
    t = benchmark_table(v, "bench", "Caption.")
    assert t.block_starts == (0, 2)
    assert [c[0] for c in t.cells] == ["a", "", "b", ""]
    assert t.cells[0][:5] == ("a", "10", "12", "2", "5.00000")
    col = t.header.index
    assert t.cells[0][col("setup + solve [ms]")] == "2.00 + 18.0"
    # per data set, the lowest: on a, m1's time and RPE(10), m2's ATE, both f/f* and RPE(1)
    # (ties at 1.1 and 0.02)
    bold = {(r, t.header[c]) for r, c in t.bold}
    assert {h for r, h in bold if r == 0} == {"first call [ms]", "f/f* [-]", "RPE(1) [m]",
                                              "RPE(10) [m]"}
    assert {h for r, h in bold if r == 1} == {"f/f* [-]", "ATE vs f* [m]", "RPE(1) [m]"}
    assert {h for r, h in bold if r == 2} == {"first call [ms]", "f/f* [-]", "RPE(10) [m]"}
    assert {h for r, h in bold if r == 3} == {"ATE vs f* [m]", "RPE(1) [m]"}
    md = t.markdown()
    assert md.count("\n") == 2 + 4 and "**20.0**" in md
    tex = t.latex()
    assert tex.count(r"\midrule") == 2 and r"\textbf{20.0}" in tex
    paths = t.write(tmp_path)
    back = pd.read_csv(paths[1])
    assert list(back.columns[:6]) == ["graph", "method", "poses", "edges", "loop_closures",
                                      "f_star"]
    assert back["ate_vs_optimum_m"].tolist() == pytest.approx([0.2, 0.05, 0.2, 0.1])


def test_statistics_table_lists_ape_and_rpe_per_trial():
    ref = walk(30, 9)
    errors = [trial_errors("a", "m1", 0, estimate_of(ref, 10), ref),
              trial_errors("a", "m2", 0, estimate_of(ref, 11), ref)]
    v = statistics_values(errors)
    assert list(v["metric"]) == ["ape", "rpe_1", "ape", "rpe_1"]
    assert list(v["count"]) == [30, 29, 30, 29]
    assert v.iloc[0]["rmse"] == pytest.approx(trajectory_error(estimate_of(ref, 10), ref).ate_rmse)
    t = statistics_table(v, "stats", "Caption.")
    assert [c[:4] for c in t.cells] == [("a", "m1", "0", "APE"), ("", "", "", "RPE(1)"),
                                        ("", "m2", "0", "APE"), ("", "", "", "RPE(1)")]


def test_values_that_print_alike_are_bold_alike():
    r = rows().assign(f_ratio=[1.0, 1.0, 1.0 + 1e-9, 1.0, 1.0 + 1e-3])
    v = benchmark_values(r, {})
    t = benchmark_table(v, "bench", "Caption.")
    col = t.header.index("f/f* [-]")
    assert [t.cells[k][col] for k in range(4)] == ["1.000000", "1.000000", "1.000000",
                                                   "1.001000"]
    assert {k for k, c in t.bold if c == col} == {0, 1, 2}
    assert set(v["loop_closures"].isna()) == {True}  # no graph read: no count
