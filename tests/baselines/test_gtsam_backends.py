"""The registered GTSAM back-ends (`baselines.gtsam_backends`) agree with each other."""

from __future__ import annotations

import ast
import dataclasses
import inspect

import numpy as np
import pytest

import baselines.gtsam_backends  # noqa: F401  (registers the methods)
from linslam.config import to_dict
from linslam.cost import edge_residuals, graph_cost
from linslam.errors import SolverError
from linslam.graph import PoseGraph
from linslam.methods import available_methods, get_method, solve
from tests.baselines.test_gtsam_graph import (
    chain_with_loops,
    make_graph,
    noisy_graph,
    pose_diff,
    random_truth,
    relative_to_first,
)

# LAGO's diagonalisation warning is expected on these correlated-information graphs
pytestmark = pytest.mark.filterwarnings("ignore::baselines.lago.LagoNoiseWarning")

NAMES = [
    "gtsam-lm",
    "gtsam-gn",
    "gtsam-dogleg",
    "gtsam-gnc",
    "gtsam-lm-huber",
    "gtsam-lm-cauchy",
    "gtsam-lm-dcs",
    "lago",
    "lago+lm",
    "fastsync",
    "linear+lm",
]
#: methods whose optimum is the least-squares optimum (Huber while residuals are below k)
LEAST_SQUARES = ["gtsam-lm", "gtsam-gn", "gtsam-dogleg", "gtsam-lm-huber", "lago+lm", "linear+lm"]
TIGHT = {"relative_error_tol": "1e-12", "absolute_error_tol": "1e-14", "max_iterations": "200"}


def _linear_available() -> bool:
    return "linear" in available_methods() or "linear-best" in available_methods()


def _usable(names: list[str]) -> list[str]:
    if _linear_available():
        return names
    return [n for n in names if n != "linear+lm"]


def _overrides(name: str) -> dict[str, str]:
    return {} if name in ("lago", "fastsync") else dict(TIGHT)


def test_every_method_is_registered_with_a_documented_frozen_config():
    methods = available_methods()
    for name in NAMES:
        method = methods[name]
        assert method.description
        config = method.default_config()
        assert dataclasses.is_dataclass(config)
        assert type(config).__dataclass_params__.frozen  # type: ignore[attr-defined]
        for cls in type(config).__mro__:
            if dataclasses.is_dataclass(cls):
                _assert_fields_documented(cls)
    assert get_method("lago+lm").default_config().initial == "lago"
    assert get_method("linear+lm").default_config().initial == "linear"
    assert get_method("gtsam-gnc").default_config().loss == "TLS"
    assert get_method("gtsam-gnc").default_config().known_inliers == "prior+odometry"


def _assert_fields_documented(cls: type) -> None:
    tree = ast.parse(inspect.getsource(cls))
    body = tree.body[0].body  # type: ignore[attr-defined]
    for k, node in enumerate(body):
        if isinstance(node, ast.AnnAssign):
            nxt = body[k + 1] if k + 1 < len(body) else None
            assert isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant), (
                f"{cls.__name__}.{ast.unparse(node.target)} has no docstring"
            )


@pytest.mark.parametrize("name", _usable(NAMES))
def test_noise_free_graph_gives_the_truth_for_every_method(name):
    truth = random_truth(18, seed=7)
    graph = make_graph(truth, chain_with_loops(18, 10, seed=7), seed=7)
    est = solve(graph, name)
    assert est.method == name
    assert est.status in ("converged", "ok"), est.message
    assert pose_diff(relative_to_first(est.poses), relative_to_first(truth)) < 1e-6
    assert graph_cost(graph, est.poses) < 1e-8
    assert est.config == to_dict(get_method(name).config())


@pytest.mark.parametrize("name", _usable(["lago", *LEAST_SQUARES]))
def test_two_parallel_edges_analytic_optimum(name):
    # the optimum of two measurements sharing their rotation theta is (midpoint, theta), with
    # cost w |t1 - t2|^2 / 4 (see test_gtsam_optim); LAGO is exact here too: its orientation
    # step meets theta and its linear position step averages the two translations
    w, theta = 4.0, 2.9
    z = np.array([[1.0, 2.0, theta], [1.6, 1.2, theta]])
    graph = PoseGraph(2, [0, 0], [1, 1], z, np.stack([w * np.eye(3)] * 2))
    est = solve(graph, name, _overrides(name))
    np.testing.assert_allclose(est.poses[1], [1.3, 1.6, theta], atol=1e-7)
    assert graph_cost(graph, est.poses) == pytest.approx(w * 1.0 / 4, rel=1e-7)


def test_least_squares_methods_agree_on_a_noisy_graph():
    graph = noisy_graph(n=10, n_loops=8, seed=3, sigma=0.01)
    results = {n: solve(graph, n, TIGHT) for n in _usable(LEAST_SQUARES)}
    ref = relative_to_first(results["gtsam-lm"].poses)
    cost = results["gtsam-lm"].diagnostics["edge_cost"]
    assert cost > 0.1  # a nonzero optimum: the measurements are inconsistent
    r = edge_residuals(graph, results["gtsam-lm"].poses)  # Huber = LS: all below k = 1.345
    assert np.sqrt(np.einsum("mi,mij,mj->m", r, graph.information, r)).max() < 1.345
    for name, est in results.items():
        assert pose_diff(relative_to_first(est.poses), ref) < 1e-6, name
        assert est.diagnostics["edge_cost"] == pytest.approx(cost, rel=1e-8), name


def test_initialisers_start_lm_close_to_its_optimum():
    graph = noisy_graph(n=10, n_loops=8, seed=3, sigma=0.01)
    opt = solve(graph, "gtsam-lm", TIGHT).diagnostics["edge_cost"]
    for name in ("lago", "fastsync"):
        est = solve(graph, name)
        assert est.cost is None  # a direct method: the harness scores it
        assert opt <= graph_cost(graph, est.poses) < 10 * opt, name


def test_lago_lm_charges_lago_to_the_solve_time():
    graph = noisy_graph()
    est = solve(graph, "lago+lm")
    assert est.diagnostics["initial"] == "lago"
    assert est.solve_s == pytest.approx(est.phases["initial"] + est.phases["optimize"])
    assert est.setup_s == pytest.approx(est.phases["build"])


@pytest.mark.skipif(not _linear_available(), reason="the linear back-end is not registered yet")
def test_linear_lm_starts_from_the_linear_back_end():
    graph = noisy_graph()
    est = solve(graph, "linear+lm")
    assert est.diagnostics["initial"] == "linear"
    assert est.diagnostics["initial_method"] in ("linear-best", "linear")
    lm = solve(graph, "gtsam-lm")
    assert est.diagnostics["edge_cost"] == pytest.approx(lm.diagnostics["edge_cost"], rel=1e-4)


def test_overrides_reach_the_config():
    graph = noisy_graph()
    est = solve(graph, "gtsam-gnc", {"loss": "GM", "inlier_probability": "0.95"})
    assert est.config["loss"] == "GM" and est.config["inlier_probability"] == 0.95
    est = solve(graph, "fastsync", {"translation_scale": "none"})
    assert est.config["translation_scale"] is None
    assert est.diagnostics["translation_scale"] > 0
    est = solve(graph, "gtsam-lm", {"ordering": "METIS", "linear_solver": "MULTIFRONTAL_QR"})
    assert est.config["ordering"] == "METIS" and est.status == "converged"


@pytest.mark.parametrize("name", _usable(NAMES))
def test_disconnected_graph_is_a_solver_error(name):
    truth = random_truth(6, seed=2)
    graph = make_graph(truth, np.array([[0, 1], [1, 2], [3, 4], [4, 5]]))
    with pytest.raises(SolverError, match="disconnected: 2 components"):
        solve(graph, name)


@pytest.mark.parametrize("name", _usable(NAMES))
def test_a_duplicate_edge_is_accepted(name):
    truth = random_truth(10, seed=3)
    base = make_graph(truth, chain_with_loops(10, 4, seed=3), seed=3)
    rep = np.r_[np.arange(base.n_edges), 2, base.n_edges - 1]  # an odometry and a loop edge twice
    graph = PoseGraph(10, base.i[rep], base.j[rep], base.measurement[rep], base.information[rep])
    assert len(graph.duplicate_edges()) == 2
    est = solve(graph, name)
    assert pose_diff(relative_to_first(est.poses), relative_to_first(truth)) < 1e-6


@pytest.mark.skipif(not _linear_available(), reason="the linear back-end is not registered yet")
@pytest.mark.parametrize("preset", ["linear-paper", "linear-best"])
def test_lm_from_a_named_linear_preset(preset):
    """initial = linear-paper / linear-best runs that preset and reaches LM's minimum."""
    graph = noisy_graph()
    method = get_method("gtsam-lm")
    est = method.solve(graph, method.config({"initial": preset}))
    assert est.diagnostics["initial"] == preset
    assert est.diagnostics["initial_method"] == preset
    lm = solve(graph, "gtsam-lm")
    assert est.diagnostics["edge_cost"] == pytest.approx(lm.diagnostics["edge_cost"], rel=1e-4)
