"""The whole linear back-end: exact recovery, invariances, dense reference, refusals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp

from linslam import se2
from linslam.errors import SolverError
from linslam.graph import PoseGraph
from linslam.linear.backend import solve_anchored, solve_linear, to_graph_frame
from linslam.linear.config import LinearConfig, best_preset, paper_preset, preset_name
from linslam.linear.equations import build_edge_equations, substitute_nodes
from linslam.linear.equations import stack as stack_systems
from linslam.linear.sparse_solve import cholmod_available
from linslam.methods import get_method, solve
from linslam.metrics import trajectory_error
from tests.linslam.linear.builders import (
    chain,
    coincident_graph,
    graph_from_truth,
    grid_with_loops,
    random_walk,
    tree_with_chords,
)

GRAPHS = ["chain", "grid", "tree", "coincident"]


def make(kind: str, L: float, seed: int = 0, **kw) -> PoseGraph:
    rng = np.random.default_rng(seed)
    if kind == "chain":
        return chain(25, rng, **kw)
    if kind == "grid":
        return grid_with_loops(5, 6, **kw)
    if kind == "tree":
        return tree_with_chords(40, 35, rng, **kw)
    return coincident_graph(L, rng, **kw)


def assert_exact(est, graph, tol=1e-9):
    err = trajectory_error(est.poses, graph.truth, with_scale=True)
    assert err.ate_rmse < tol and err.ate_max < 10 * tol
    assert err.rot_rmse < tol
    assert abs(err.scale - 1) < tol


@pytest.mark.parametrize("kind", GRAPHS)
@pytest.mark.parametrize("L", [0.5, 1.0, 4.0])
@pytest.mark.parametrize("form", ["paper", "division_free"])
def test_noise_free_graphs_are_recovered_exactly(kind, L, form):
    g = make(kind, L)
    est = solve_linear(g, LinearConfig(axis_length=L, equation_form=form))
    assert_exact(est, g)
    assert est.diagnostics["rho"] == pytest.approx(1.0, abs=1e-9)
    if kind == "coincident" and form == "paper":
        assert est.diagnostics["n_degenerate"] > 0
    # the unscaled map too: the anchored output is metric without any alignment of scale
    err = trajectory_error(est.poses, g.truth, with_scale=False)
    assert err.ate_rmse < 1e-9


@pytest.mark.parametrize(
    "changes",
    [
        {"edge_variance": "unit"},
        {"edge_variance": "translation"},
        {"edge_variance": "propagated", "equation_form": "division_free"},
        {"edge_variance": "propagated", "equation_form": "paper"},
        {"scale_terms": "J1"},
        {"scale_terms": "J2"},
        {"rotation": "direct"},
        {"position_refinement": "linear"},
        {"position_refinement": "gauss-newton"},
        {"position_refinement": "gauss-newton", "gauss_newton_update": "rotation"},
        {"solver": "scipy"},
        {"anchor_choice": "center"},
    ],
)
def test_every_knob_keeps_noise_free_recovery_exact(changes):
    for kind in ("grid", "coincident"):
        g = make(kind, 2.0)
        assert_exact(solve_linear(g, LinearConfig(axis_length=2.0, **changes)), g)


def test_agreement_with_a_dense_reference_solve():
    for form in ("paper", "division_free"):
        for variance in ("paper", "propagated"):
            rng = np.random.default_rng(1)
            g = tree_with_chords(30, 30, rng, noise_rng=rng)
            L, anchor = 1.5, 7
            system = build_edge_equations(g, L, form, 1e-9, variance)
            sol = solve_anchored(system, anchor, L)
            A = system.matrix.toarray()
            fixed = [2 * anchor, 2 * anchor + 1]
            keep = np.setdiff1d(np.arange(A.shape[1]), fixed)
            sw = np.sqrt(system.weight)
            b = -(A[:, fixed] @ np.array([L, 1j * L]))
            x, *_ = np.linalg.lstsq(sw[:, None] * A[:, keep], sw * b, rcond=None)
            assert np.abs(sol.virtual1[keep] - x).max() <= 1e-10 * np.abs(x).max()
            assert np.all(sol.virtual0 == 0)


def test_paper_and_division_free_forms_agree_with_propagated_weights():
    """Propagated variances make the weighted systems identical (rows differ by a factor
    whose square the weight absorbs), so the two forms give the same estimate."""
    rng = np.random.default_rng(2)
    g = tree_with_chords(30, 25, rng, noise_rng=rng)
    a = solve_linear(g, LinearConfig(equation_form="paper", edge_variance="propagated"))
    b = solve_linear(g, LinearConfig(equation_form="division_free", edge_variance="propagated"))
    assert np.abs(a.poses - b.poses).max() < 1e-9


def noisy_truth_pair(G: np.ndarray):
    truth = random_walk(60, np.random.default_rng(3))
    i = np.concatenate([np.arange(59), np.arange(0, 50, 5)])
    j = np.concatenate([np.arange(1, 60), np.arange(8, 58, 5)])
    g1 = graph_from_truth(truth, i, j, noise_rng=np.random.default_rng(4))
    moved = se2.compose(G, truth)
    g2 = graph_from_truth(moved, i, j, noise_rng=np.random.default_rng(4), with_initial=True)
    return g1, g2


@pytest.mark.parametrize("preset", [paper_preset, best_preset])
def test_invariance_under_a_global_motion_of_the_truth(preset):
    G = np.array([12.0, -3.0, 2.2])
    g1, g2 = noisy_truth_pair(G)
    e1, e2 = solve_linear(g1, preset()), solve_linear(g2, preset())
    # the measurements are the same, the output is placed at the file's anchor pose
    assert np.allclose(e2.poses[0], g2.initial[0])
    moved = se2.compose(se2.compose(g2.initial[0], se2.inverse(e1.poses[0])), e1.poses)
    assert np.abs(se2.position_complex(moved) - se2.position_complex(e2.poses)).max() < 1e-9
    assert np.abs(se2.wrap_angle(moved[:, 2] - e2.poses[:, 2])).max() < 1e-9
    err1 = trajectory_error(e1.poses, g1.truth)
    err2 = trajectory_error(e2.poses, g2.truth)
    assert err1.ate_rmse == pytest.approx(err2.ate_rmse, rel=1e-9)


@pytest.mark.parametrize("preset", [paper_preset, best_preset])
def test_invariance_under_relabelling_nodes_and_reordering_edges(preset):
    rng = np.random.default_rng(5)
    g = tree_with_chords(40, 30, rng, noise_rng=rng)
    perm = rng.permutation(g.n_poses)  # new index of old pose k is perm[k]
    order = rng.permutation(g.n_edges)
    truth = np.empty_like(g.truth)
    truth[perm] = g.truth
    g2 = PoseGraph(
        n_poses=g.n_poses,
        i=perm[g.i][order],
        j=perm[g.j][order],
        measurement=g.measurement[order],
        information=g.information[order],
        truth=truth,
    )
    e1 = solve_linear(g, preset())
    e2 = solve_linear(g2, dataclasses.replace(preset(), anchor=int(perm[0])))
    assert np.abs(e2.poses[perm] - e1.poses).max() < 1e-9


def test_changing_the_anchor_keeps_noise_free_recovery_exact():
    g = make("coincident", 1.0)
    for anchor in (0, 5, g.n_poses - 1):
        est = solve_linear(g, LinearConfig(anchor=anchor))
        assert_exact(est, g)
        assert est.diagnostics["anchor"] == anchor
        assert np.all(est.poses[anchor] == 0)


def test_central_anchor_fixes_the_gauge_but_keeps_the_graphs_frame():
    rng = np.random.default_rng(11)
    g = tree_with_chords(40, 40, rng, noise_rng=rng)
    first = solve_linear(g, LinearConfig(axis_length=2.0))
    center = solve_linear(g, LinearConfig(axis_length=2.0, anchor_choice="center"))
    assert first.diagnostics["anchor"] == 0
    assert center.diagnostics["anchor"] == g.central_pose() != 0
    assert np.all(center.poses[0] == 0)  # the output frame is still the graph anchor's
    # with noise the two gauges give different least-squares solutions, both near the truth
    assert np.abs(center.poses - first.poses).max() > 1e-6
    for est in (first, center):
        assert trajectory_error(est.poses, g.truth).ate_rmse < 0.5


@pytest.mark.parametrize("anchor", [0, 7])
def test_the_move_to_the_graphs_frame_is_the_rigid_motion_onto_the_anchors_pose(anchor):
    rng = np.random.default_rng(12)
    g = tree_with_chords(20, 10, rng, noise_rng=rng)
    g = dataclasses.replace(g, initial=np.column_stack(
        [rng.normal(size=(20, 2)) * 5, rng.uniform(-np.pi, np.pi, 20)]))
    poses = np.column_stack([rng.normal(size=(20, 2)) * 5, rng.uniform(-np.pi, np.pi, 20)])
    moved = to_graph_frame(g, poses, anchor)
    G = se2.compose(g.initial[anchor], se2.inverse(poses[anchor]))
    expected = se2.compose(G, poses)
    d = moved - expected
    d[:, 2] = se2.wrap_angle(d[:, 2])
    assert np.abs(d).max() < 1e-12
    assert np.array_equal(moved[anchor], g.initial[anchor])
    assert np.all((-np.pi <= moved[:, 2]) & (moved[:, 2] < np.pi))


def test_a_disconnected_graph_is_refused():
    rng = np.random.default_rng(6)
    truth = random_walk(10, rng)
    g = graph_from_truth(truth, [0, 1, 2, 5, 6], [1, 2, 3, 6, 7])
    with pytest.raises(SolverError, match="disconnected"):
        solve_linear(g, LinearConfig())
    with pytest.raises(SolverError, match="anchor"):
        solve_linear(make("chain", 1.0), LinearConfig(anchor=99))


@pytest.mark.skipif(not cholmod_available(), reason="scikit-sparse not installed")
def test_cholmod_and_scipy_give_the_same_estimate():
    rng = np.random.default_rng(7)
    g = tree_with_chords(80, 80, rng, noise_rng=rng)
    with_gn = dataclasses.replace(best_preset(), position_refinement="gauss-newton")
    for base in (paper_preset(), with_gn):
        a = solve_linear(g, dataclasses.replace(base, solver="cholmod"))
        b = solve_linear(g, dataclasses.replace(base, solver="scipy"))
        assert a.diagnostics["solver"] == "cholmod" and b.diagnostics["solver"] == "scipy"
        rel = np.linalg.norm(a.poses - b.poses) / np.linalg.norm(a.poses)
        assert rel < 1e-8


def test_estimate_fields_and_diagnostics():
    rng = np.random.default_rng(8)
    g = grid_with_loops(4, 4, noise_rng=rng)
    est = solve_linear(g, LinearConfig(position_refinement="gauss-newton"))
    assert set(est.phases) == {"build", "factorize", "solve", "scale", "rotations", "refinement"}
    assert est.setup_s == est.phases["build"]
    assert est.solve_s == pytest.approx(sum(v for k, v in est.phases.items() if k != "build"))
    d = est.diagnostics
    assert d["virtual_x"].shape == (g.n_poses,) and np.iscomplexobj(d["virtual_x"])
    assert len(d["scale_roots"]) == 3 and len(d["scale_J_at_roots"]) == 3
    assert d["n_equations"] == 2 * g.n_edges
    assert d["residual_norm"] > 0 and d["gn_accepted"] in (True, False)
    assert est.iterations == 1 and est.status == "ok"
    assert est.config["position_refinement"] == "gauss-newton"
    kept = d["gn_cost_after"] if d["gn_accepted"] else d["gn_cost_before"]
    assert est.cost == pytest.approx(kept)


def test_registered_methods_and_presets():
    assert get_method("linear").default_config() == paper_preset()
    assert get_method("linear-paper").default_config() == paper_preset()
    assert get_method("linear-best").default_config() == best_preset()
    assert preset_name(paper_preset()) == "paper" and preset_name(best_preset()) == "best"
    assert preset_name(LinearConfig(axis_length=3.0)) == "custom"
    g = make("grid", 1.0)
    est = solve(g, "linear-best", {"axis_length": "3"})
    assert est.method == "linear-best" and est.config["axis_length"] == 3.0
    assert_exact(est, g)


def test_extra_equations_on_node_positions_plug_in():
    """GPS-style similar-triangle equations E p = 0 on nodes join the same system."""
    rng = np.random.default_rng(9)
    g = make("tree", 1.0)
    p = se2.position_complex(g.truth)
    a, b, c = rng.choice(g.n_poses, size=(3, 10), replace=True)
    ok = (a != b) & (b != c) & (a != c)
    a, b, c = a[ok], b[ok], c[ok]
    w = (p[c] - p[a]) / (p[b] - p[a])  # p_c - p_a = w (p_b - p_a)
    k = len(a)
    rows = np.repeat(np.arange(k), 3)
    E = sp.csr_matrix(
        (np.stack([w - 1, -w, np.ones(k)], 1).ravel(), (rows, np.stack([a, b, c], 1).ravel())),
        shape=(k, g.n_poses),
    )
    extra = substitute_nodes(E, np.zeros(k), np.full(k, 10.0))
    est = solve_linear(g, LinearConfig(), extra=extra)
    assert est.diagnostics["n_equations"] == 2 * g.n_edges + k
    assert_exact(est, g)


def test_a_shared_stage_gives_the_same_estimate_as_a_full_solve():
    from linslam.linear.backend import finish_linear, solve_virtual

    rng = np.random.default_rng(10)
    g = tree_with_chords(30, 20, rng, noise_rng=rng)
    base = LinearConfig(axis_length=3.0, equation_form="division_free")
    stage = solve_virtual(g, base)
    for cfg in (
        dataclasses.replace(base, scale_terms="J2"),
        dataclasses.replace(base, rotation="direct"),
        dataclasses.replace(base, position_refinement="linear"),
    ):
        assert np.array_equal(finish_linear(g, cfg, stage).poses, solve_linear(g, cfg).poses)
    with pytest.raises(ValueError, match="axis_length"):
        finish_linear(g, dataclasses.replace(base, axis_length=1.0), stage)


def test_inhomogeneous_equations_give_an_affine_solution_in_rho():
    """With a constant term (an absolute position, as GPS may add) v(rho) = v0 + rho v1, and
    for every rho it is the dense least-squares solution with the anchor at (L rho, i L rho)."""
    rng = np.random.default_rng(11)
    g = tree_with_chords(20, 15, rng, noise_rng=rng)
    L, anchor = 2.0, 0
    E = sp.csr_matrix(([1.0, 1.0], ([0, 1], [5, 9])), shape=(2, g.n_poses))
    extra = substitute_nodes(E, np.array([3.0 + 1j, -2.0 + 4j]), np.array([5.0, 5.0]))
    system = stack_systems(build_edge_equations(g, L, "division_free"), extra)
    sol = solve_anchored(system, anchor, L)
    assert np.abs(sol.virtual0).max() > 0
    A = system.matrix.toarray()
    fixed = [2 * anchor, 2 * anchor + 1]
    keep = np.setdiff1d(np.arange(A.shape[1]), fixed)
    sw = np.sqrt(system.weight)
    for rho in (0.5, 1.0, 2.0):
        b = system.rhs - A[:, fixed] @ np.array([L * rho, 1j * L * rho])
        x, *_ = np.linalg.lstsq(sw[:, None] * A[:, keep], sw * b, rcond=None)
        v = sol.virtual0 + rho * sol.virtual1
        assert np.abs(v[keep] - x).max() <= 1e-9 * np.abs(x).max()


def test_a_second_gauss_newton_step_never_raises_the_cost():
    rng = np.random.default_rng(21)
    g = tree_with_chords(40, 30, rng, noise_rng=rng)
    one = solve_linear(g, dataclasses.replace(best_preset(), gauss_newton_steps=1))
    two = solve_linear(g, dataclasses.replace(best_preset(), gauss_newton_steps=2))
    assert two.cost <= one.cost
    assert two.diagnostics["gn_cost_after"] == pytest.approx(two.cost, rel=1e-9)
    assert len(two.diagnostics["gn_steps"]) == two.iterations
    with pytest.raises(ValueError, match="gauss_newton_steps"):
        dataclasses.replace(best_preset(), gauss_newton_steps=0)


@pytest.mark.parametrize("ordering", ["auto", "amd", "metis", "natural"])
def test_orderings_give_the_same_estimate(ordering):
    rng = np.random.default_rng(22)
    g = tree_with_chords(40, 30, rng, noise_rng=rng)
    ref = solve_linear(g, dataclasses.replace(best_preset(), solver="scipy"))
    est = solve_linear(g, dataclasses.replace(best_preset(), ordering=ordering))
    assert np.allclose(est.poses, ref.poses, atol=1e-8)
