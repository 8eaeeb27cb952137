"""GPS in the linear back-end: Procedures 5, 6, 8, absolute equations, the later stages.

Exact recovery from noise-free odometry and GPS for every gps_mode at several latitudes, the
triangle sampler's properties, an independent scalar transcription of one triangle, a dense
constrained (KKT) reference for the substitution that replaces the singular Sigma_4, and tests
that would fail under the paper's literal pseudo-code.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from linslam import se2
from linslam.geo import projection_for
from linslam.graph import GpsFixes, PoseGraph
from linslam.linear.backend import finish_linear, solve_linear, solve_virtual
from linslam.linear.config import LinearConfig, best_preset
from linslam.linear.equations import NODE_X, NODE_Y, build_edge_equations
from linslam.linear.gauss_newton import gauss_newton_delta, refine_positions_linear
from linslam.linear.gps import (
    Triangles,
    adjacent_triangles,
    cross_triangles,
    gps_equations,
    planar_fixes,
    triangle_accepted,
)
from linslam.metrics import trajectory_error
from tests.linslam.linear.builders import chain, tree_with_chords

MODES = ["triangles", "absolute", "both"]
#: (lat, lon) of the first fix: the equator, 60 N, just west of the UTM zone 31/32 edge (6 E)
ORIGINS = {"equator": (0.0, 30.0), "60N": (60.0, 25.0), "zone-edge": (45.0, 5.9999)}


def with_gps(graph: PoseGraph, lat0: float, lon0: float, kind: str = "local", every: int = 3,
             sigma: float = 2.0) -> PoseGraph:
    """`graph` with its truth moved into the GPS planar frame of `kind` at (lat0, lon0) (the
    first fix, at pose 0) and noise-free fixes of it every `every` poses."""
    proj = projection_for(kind, [lat0], [lon0])
    origin = proj.to_planar([lat0], [lon0])[0]
    truth = graph.truth.copy()
    truth[:, :2] += origin - truth[0, :2]
    node = np.arange(0, graph.n_poses, every)
    lat, lon = proj.to_geodetic(truth[node, :2])
    rng = np.random.default_rng(5)
    fixes = GpsFixes(node=node, lat=lat, lon=lon, sigma_m=rng.uniform(0.5, 3.0, len(node)),
                     planar=truth[node, :2].copy())
    return graph.replace(truth=truth, gps=fixes)


def ate_gps_frame(est, graph) -> float:
    p = est.diagnostics["poses_gps"]
    return float(np.max(np.hypot(*(p[:, :2] - graph.truth[:, :2]).T)))


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("origin", list(ORIGINS.values()), ids=list(ORIGINS))
@pytest.mark.parametrize("preset", ["paper", "best"])
def test_noise_free_recovery_in_the_gps_frame(mode, origin, preset):
    g = with_gps(tree_with_chords(30, 20, np.random.default_rng(1)), *origin)
    base = LinearConfig() if preset == "paper" else best_preset()
    est = solve_linear(g, dataclasses.replace(base, gps_mode=mode))
    assert est.diagnostics["gps_used"]
    assert ate_gps_frame(est, g) < 1e-6
    heading = est.diagnostics["poses_gps"][:, 2]
    assert np.abs(se2.wrap_angle(heading - g.truth[:, 2])).max() < 1e-8
    err = trajectory_error(est.poses, g.truth)
    assert err.ate_rmse < 1e-6 and abs(err.scale - 1) < 1e-12


@pytest.mark.parametrize("mode", MODES)
def test_noise_free_recovery_in_utm_at_a_zone_edge(mode):
    """In UTM the truth is defined in UTM metres (its scale factor is then no conflict)."""
    g = with_gps(tree_with_chords(30, 20, np.random.default_rng(2)), 45.0, 5.9999, "utm")
    est = solve_linear(g, dataclasses.replace(best_preset(), gps_mode=mode, gps_projection="utm"))
    assert est.diagnostics["gps_frame"] == "EPSG:32631"
    assert ate_gps_frame(est, g) < 1e-5


def test_absolute_mode_fixes_gauge_and_scale_without_anchor_or_rho():
    g = with_gps(chain(25, np.random.default_rng(3)), 30.0, 120.0)
    stage = solve_virtual(g, LinearConfig(gps_mode="absolute"))
    assert stage.free and not np.any(stage.solution.virtual1)
    est = finish_linear(g, LinearConfig(gps_mode="absolute"), stage)
    assert est.diagnostics["rho"] == 1.0 and "absolute" in est.diagnostics["scale_message"]
    # the anchor is not held: the estimate is the GPS frame itself, not the anchor's
    assert ate_gps_frame(est, g) < 1e-6
    with pytest.raises(ValueError, match="gps_mode"):
        finish_linear(g, LinearConfig(gps_mode="both"), stage)


def test_scale_from_gps_recovers_the_scale():
    g = with_gps(tree_with_chords(30, 20, np.random.default_rng(4)), 60.0, 25.0)
    est = solve_linear(g, LinearConfig(scale_from_gps=True))
    assert "GPS distances" in est.diagnostics["scale_message"]
    assert abs(est.diagnostics["rho"] - est.diagnostics["rho_procedure7"]) < 1e-6
    assert trajectory_error(est.poses, g.truth).ate_rmse < 1e-6


# ----- Procedure 5 ----------------------------------------------------------------------------


def literal_procedure5(z, eps):
    """Procedure 5 as printed: `if rho > eps: break` for each side."""
    out = []
    for a in range(len(z) - 2):
        if abs(z[a + 1] - z[a]) > eps:
            break
        if abs(z[a + 2] - z[a + 1]) > eps:
            break
        if abs(z[a + 2] - z[a]) > eps:
            break
        out.append(a)
    return out


def test_adjacent_triangles_skip_coincident_triplets_and_go_on():
    z = np.array([0, 10, 10j, 10j, 20 + 5j, 30, 40j], dtype=complex)  # fixes 2 and 3 coincide
    tri = adjacent_triangles(z, 1e-3)
    # triplets 1 (fixes 1,2,3) and 2 (fixes 2,3,4) are skipped, the later ones kept
    assert tri.j.tolist() == [0, 3, 4] and tri.i.tolist() == [1, 4, 5]
    assert tri.k.tolist() == [2, 5, 6]
    # the printed pseudo-code keeps nothing at all (inverted test, break ends the loop)
    assert literal_procedure5(z, 1e-3) == []


def test_adjacent_ratio_matches_the_papers_rho_and_theta():
    """w = rho e^{i theta}: |w| is the paper's ratio of distances, |arg w| its arccos angle;
    the complex ratio also carries the sign that arccos loses."""
    rng = np.random.default_rng(6)
    z = rng.normal(size=8) * 50 + 1j * rng.normal(size=8) * 50
    fx = planar_like(z)
    tri = adjacent_triangles(z, 1e-3)
    t_prev = z[tri.j] - z[tri.i]  # t_{g(i+1), g(i)}
    t_next = z[tri.k] - z[tri.i]  # t_{g(i+1), g(i+2)}
    rho = np.abs(t_next) / np.abs(t_prev)
    dot = t_prev.real * t_next.real + t_prev.imag * t_next.imag
    cos = dot / (np.abs(t_prev) * np.abs(t_next))
    w = (fx.z[tri.k] - fx.z[tri.i]) / (fx.z[tri.j] - fx.z[tri.i])
    np.testing.assert_allclose(np.abs(w), rho, rtol=1e-12)
    np.testing.assert_allclose(np.abs(np.angle(w)), np.arccos(np.clip(cos, -1, 1)), atol=1e-9)


def planar_like(z):
    from linslam.linear.gps import PlanarFixes

    k = len(z)
    return PlanarFixes(np.arange(k), z, np.ones(k), np.zeros(k), np.zeros(k),
                       projection_for("local", [0.0], [0.0]))


# ----- Procedure 6 ----------------------------------------------------------------------------


def literal_procedure6_accepts(d_ij, d_ik, d_jk, eps, p):
    """Procedure 6's tests as printed (break = reject)."""
    if d_ij < eps or d_ik < eps or d_jk < eps:
        return False
    if d_ij / d_ik > p and d_ij >= d_ik:
        return False
    if d_ik / d_ij > p and d_ij < d_ik:
        return False
    if d_ij / d_jk > p and d_ij >= d_jk:
        return False
    if d_jk / d_ij > p and d_ij < d_jk:
        return False
    if d_ik / d_jk < p and d_ik >= d_jk:  # flipped in the paper
        return False
    if d_jk / d_ik < p and d_ik < d_jk:  # flipped in the paper
        return False
    return True


def test_acceptance_follows_the_text_not_the_flipped_tests():
    eps, p = 1e-3, 2.0
    # equilateral: the text accepts it; the printed vertex-k tests reject it
    assert triangle_accepted(np.array([10.0]), np.array([10.0]), np.array([10.0]), eps, p)[0]
    assert not literal_procedure6_accepts(10.0, 10.0, 10.0, eps, p)
    # sides ik = 20 and jk = 9 meet at vertex k (ratio 2.2), ij = 15 is within 2x of both:
    # the text rejects it, the printed tests accept it
    assert not triangle_accepted(np.array([15.0]), np.array([20.0]), np.array([9.0]), eps, p)[0]
    assert literal_procedure6_accepts(15.0, 20.0, 9.0, eps, p)
    # every pair of sides is tested: max/min < p_thres exactly
    rng = np.random.default_rng(7)
    d = rng.uniform(0.5, 5.0, size=(3, 2000))
    ok = triangle_accepted(d[0], d[1], d[2], eps, p)
    np.testing.assert_array_equal(ok, d.max(0) < p * d.min(0))


def exhaustive_good(z, eps, p):
    k = len(z)
    good = set()
    for a in range(k):
        for b in range(a + 1, k):
            for c in range(b + 1, k):
                s = [abs(z[b] - z[a]), abs(z[c] - z[a]), abs(z[c] - z[b])]
                if min(s) >= eps and max(s) < p * min(s):
                    good.add((a, b, c))
    return good


def test_cross_sampler_finds_each_good_triangle_once_and_counts_draws():
    rng = np.random.default_rng(8)
    z = rng.uniform(0, 100, 9) + 1j * rng.uniform(0, 100, 9)
    good = exhaustive_good(z, 1e-3, 2.0)
    assert 0 < len(good) < 84
    s = cross_triangles(z, 1000, 5000, 2.0, 1e-3, np.random.default_rng(0))
    found = list(zip(s.triangles.i.tolist(), s.triangles.j.tolist(), s.triangles.k.tolist(),
                     strict=True))
    assert len(found) == len(set(found)) == len(good) and set(found) == good
    assert s.draws == 5000  # it kept drawing after rejections ("break" = draw again)
    # the printed loop, where `break` after a failed test leaves the loop, stops at the first
    # rejected draw of the same seeded stream and finds fewer
    from linslam.linear.gps import _distinct_triples

    rng, literal = np.random.default_rng(0), set()
    for _ in range(5000):
        t = tuple(_distinct_triples(len(z), 1, rng)[0].tolist())
        if t not in good:
            break
        literal.add(t)
    assert len(literal) < len(good)


def test_one_threshold_named_p_thres():
    """Procedure 6's input line calls it k_thres, its tests p_thres: one knob, p_thres."""
    names = set(LinearConfig.flat_field_types())
    assert "p_thres" in names and "k_thres" not in names
    with pytest.raises(TypeError):
        LinearConfig(k_thres=2.0)  # type: ignore[call-arg]


def test_cross_sampler_is_seeded_and_its_draw_count_is_exact():
    rng = np.random.default_rng(9)
    z = rng.uniform(0, 1000, 300) + 1j * rng.uniform(0, 1000, 300)
    a = cross_triangles(z, 50, 10**6, 2.0, 1e-3, np.random.default_rng(3))
    b = cross_triangles(z, 50, 10**6, 2.0, 1e-3, np.random.default_rng(3))
    assert len(a.triangles) == 50 and a.draws < 10**6
    for f in ("i", "j", "k"):
        np.testing.assert_array_equal(getattr(a.triangles, f), getattr(b.triangles, f))
    d = [np.abs(z[a.triangles.j] - z[a.triangles.i]), np.abs(z[a.triangles.k] - z[a.triangles.i]),
         np.abs(z[a.triangles.k] - z[a.triangles.j])]
    assert triangle_accepted(*d, 1e-3, 2.0).all()
    # the 50th triangle came at draw `draws`: one draw fewer finds 49 of the same triangles
    c = cross_triangles(z, 50, a.draws - 1, 2.0, 1e-3, np.random.default_rng(3))
    assert len(c.triangles) == 49 and c.draws == a.draws - 1
    np.testing.assert_array_equal(c.triangles.i, a.triangles.i[:49])
    # excluded triangles (e.g. the adjacent ones) are never drawn again
    ex = Triangles(a.triangles.i[:10], a.triangles.j[:10], a.triangles.k[:10])
    e = cross_triangles(z, 50, 10**6, 2.0, 1e-3, np.random.default_rng(3), exclude=ex)
    keys = set(zip(e.triangles.i.tolist(), e.triangles.j.tolist(), e.triangles.k.tolist(),
                   strict=True))
    assert not keys & set(zip(ex.i.tolist(), ex.j.tolist(), ex.k.tolist(), strict=True))


# ----- the equations --------------------------------------------------------------------------


def test_one_triangle_row_matches_a_scalar_transcription():
    g = with_gps(chain(12, np.random.default_rng(10)), 30.0, 120.0, every=4)  # fixes 0, 4, 8
    cfg = LinearConfig(gps_adjacent=True, delta_req=0)
    eqs = gps_equations(g, cfg)
    assert len(eqs.adjacent) == 1 and eqs.rows is not None
    f = planar_fixes(g, cfg)
    (xi, yi), (xj, yj), (xk, yk) = ((f.z[a].real, f.z[a].imag) for a in (1, 0, 2))
    si, sj, sk = f.sigma[1], f.sigma[0], f.sigma[2]
    # w = (z_k - z_i) / (z_j - z_i) in real arithmetic
    den = (xj - xi) ** 2 + (yj - yi) ** 2
    w_re = ((xk - xi) * (xj - xi) + (yk - yi) * (yj - yi)) / den
    w_im = ((yk - yi) * (xj - xi) - (xk - xi) * (yj - yi)) / den
    w = complex(w_re, w_im)
    # p_k + (w - 1) p_i - w p_j with p = (p_y - i p_x) / (1 - i) = (1+i)/2 p_y + (1-i)/2 p_x
    cx, cy = (1 - 1j) / 2, (1 + 1j) / 2
    assert abs(cx - NODE_X) < 1e-15 and abs(cy - NODE_Y) < 1e-15
    expected = {}
    for node, c in ((8, 1.0), (4, w - 1.0), (0, -w)):
        expected[2 * node], expected[2 * node + 1] = c * cx, c * cy
    row = eqs.rows.virtual().matrix.toarray()[0]
    for col, val in expected.items():
        assert abs(row[col] - val) < 1e-12
    assert np.count_nonzero(row) == 6
    assert abs(eqs.rows.weight[0] - 1.0 / (2 * si**2 + sj**2 + sk**2)) < 1e-15
    per_fix = gps_equations(g, dataclasses.replace(cfg, gps_weighting="per-fix")).rows
    assert abs(per_fix.weight[0] - 1 / (sk**2 + abs(w) ** 2 * sj**2 + abs(1 - w) ** 2 * si**2)) \
        < 1e-15


@pytest.mark.parametrize("mode", ["triangles", "absolute"])
def test_substitution_equals_the_constrained_solve_sigma4_cannot_give(mode):
    """Procedure 8's F p_acc = G on 3n unknowns with C p = D p_v exact: Sigma_4 =
    diag(Sigma_1, 0, Sigma_3) is singular, so its weighted formula has no value; the equality-
    constrained least squares (dense KKT) is what it means, and the substitution gives it."""
    rng = np.random.default_rng(11)
    g = with_gps(tree_with_chords(15, 10, rng, noise_rng=rng), 30.0, 120.0, every=2)
    gps = g.gps
    assert gps is not None
    noisy = dataclasses.replace(gps, lat=gps.lat + rng.normal(0, 1e-5, len(gps)))
    g = g.replace(gps=noisy)
    cfg = LinearConfig(gps_mode=mode, axis_length=2.0, equation_form="division_free")
    stage = solve_virtual(g, cfg)
    n, m = g.n_poses, g.n_edges
    sigma4 = np.concatenate([1 / stage.system.weight[: 2 * m], np.zeros(n)])
    assert np.linalg.matrix_rank(np.diag(sigma4)) < len(sigma4)
    A_e = build_edge_equations(g, 2.0, "division_free").matrix.toarray()
    w_e = stage.system.weight[: 2 * m]
    eqs = gps_equations(g, cfg)
    E = eqs.rows.matrix.toarray()
    w_g = eqs.rows.weight * stage.gps_calibration
    # unknowns x = [v (2n); p (n)]; objective rows: edges on v, GPS on p; constraint p = N v
    F = np.block([[A_e, np.zeros((2 * m, n))], [np.zeros((len(E), 2 * n)), E]])
    G = np.concatenate([np.zeros(2 * m), eqs.rows.rhs])
    W = np.concatenate([w_e, w_g])
    N = np.zeros((n, 2 * n), dtype=complex)
    N[np.arange(n), 2 * np.arange(n)] = NODE_X
    N[np.arange(n), 2 * np.arange(n) + 1] = NODE_Y
    C = np.hstack([N, -np.eye(n)])
    d = np.zeros(n, dtype=complex)
    if mode == "triangles":  # the anchor's virtual points at (L, iL): rho = 1
        a = stage.anchor
        C = np.vstack([C, np.eye(3 * n)[[2 * a, 2 * a + 1]]])
        d = np.concatenate([d, [2.0, 2.0j]])
    H = F.conj().T @ (W[:, None] * F)
    K = np.block([[H, C.conj().T], [C, np.zeros((len(C), len(C)))]])
    x = np.linalg.solve(K, np.concatenate([F.conj().T @ (W * G), d]))[: 2 * n]
    v = stage.solution.virtual0 + stage.solution.virtual1
    assert np.abs(v - x).max() < 1e-8 * np.abs(x).max()


def test_later_stages_include_the_gps_rows():
    rng = np.random.default_rng(12)
    g = with_gps(chain(40, rng, noise_rng=rng), 30.0, 120.0, every=5)
    cfg = LinearConfig(gps_mode="absolute")
    eqs = gps_equations(g, cfg)
    rows = eqs.rows
    theta = g.truth[:, 2] + rng.normal(0, 0.01, g.n_poses)
    # the position solve with the rows is the dense least squares of edges + rows
    p = refine_positions_linear(g, theta, None, 0j, extra=rows)
    from tests.linslam.linear.builders import rotation_matrices

    z = g.measurement
    # Log's translation part V(omega)^-1 Rz^T (R_i^T (p_j - p_i) - t_z), linear in p
    V_inv = se2.log_translation_inverse(theta[g.j] - theta[g.i] - z[:, 2])
    M = V_inv @ np.swapaxes(rotation_matrices(z[:, 2]), 1, 2) @ np.swapaxes(
        rotation_matrices(theta[g.i]), 1, 2)
    n = g.n_poses
    J = np.zeros((2 * g.n_edges, 2 * n))
    for e in range(g.n_edges):
        J[2 * e : 2 * e + 2, 2 * g.j[e] : 2 * g.j[e] + 2] = M[e]
        J[2 * e : 2 * e + 2, 2 * g.i[e] : 2 * g.i[e] + 2] = -M[e]
    b = np.einsum("mab,mb->ma", V_inv @ np.swapaxes(rotation_matrices(z[:, 2]), 1, 2),
                  z[:, :2]).ravel()
    Wl = np.kron(np.eye(g.n_edges), np.eye(2)) * 0
    for e in range(g.n_edges):
        Wl[2 * e : 2 * e + 2, 2 * e : 2 * e + 2] = g.information[e, :2, :2]
    Jg = np.zeros((2 * len(rows), 2 * n))
    bg = np.zeros(2 * len(rows))
    for r, (node, zz) in enumerate(zip(g.gps.node, rows.rhs, strict=True)):
        Jg[2 * r : 2 * r + 2, 2 * node : 2 * node + 2] = np.eye(2)
        bg[2 * r : 2 * r + 2] = zz.real, zz.imag
    Wg = np.diag(np.repeat(rows.weight, 2))
    H = J.T @ Wl @ J + Jg.T @ Wg @ Jg
    x = np.linalg.solve(H, J.T @ Wl @ b + Jg.T @ Wg @ bg)
    np.testing.assert_allclose(p, x[0::2] + 1j * x[1::2], atol=1e-9)
    # the Gauss-Newton step's GPS gradient is the derivative of the rows' cost at T Exp(xi)
    poses = se2.from_complex(p, np.exp(1j * theta))
    _, gvec = rows.pose_normal(poses)
    h = 1e-6
    num = np.zeros(3 * n)
    for k in range(3 * n):
        xi = np.zeros((n, 3))
        xi.flat[k] = h
        plus = se2.compose(poses, se2.exp(xi))
        minus = se2.compose(poses, se2.exp(-xi))
        num[k] = (rows.cost(plus[:, 0] + 1j * plus[:, 1])
                  - rows.cost(minus[:, 0] + 1j * minus[:, 1])) / (2 * h)
    np.testing.assert_allclose(gvec, num, rtol=1e-5, atol=1e-6)
    # and a free Gauss-Newton step exists (the rows fix the gauge)
    assert np.all(np.isfinite(gauss_newton_delta(g, poses, None, extra=rows)))


def test_gps_reduces_drift():
    rng = np.random.default_rng(13)
    info = np.diag([400.0, 400.0, 2500.0])
    g = chain(300, rng, information=info, noise_rng=rng)
    truth = g.truth
    node = np.arange(0, 300, 10)
    proj = projection_for("local", [30.0], [120.0])
    xy = truth[node, :2] - truth[0, :2] + rng.normal(0, 1.0, (len(node), 2))
    lat, lon = proj.to_geodetic(xy)
    g = g.replace(gps=GpsFixes(node, lat, lon, np.full(len(node), 1.0)))
    base = best_preset()
    none = trajectory_error(solve_linear(g, dataclasses.replace(base, gps_mode="none")).poses,
                            truth).ate_rmse
    for mode in MODES:
        e = trajectory_error(solve_linear(g, dataclasses.replace(base, gps_mode=mode)).poses,
                             truth).ate_rmse
        assert e < 0.5 * none, (mode, e, none)


def test_too_few_or_coincident_fixes_are_skipped_with_a_warning():
    g = with_gps(chain(12, np.random.default_rng(14)), 30.0, 120.0, every=6)  # 2 fixes
    est = solve_linear(g, LinearConfig(gps_mode="absolute"))
    assert "fewer than 3" in est.diagnostics["gps_warning"]
    assert not est.diagnostics["gps_used"] and "poses_gps" not in est.diagnostics
    plain = solve_linear(g.replace(gps=None), LinearConfig())
    np.testing.assert_array_equal(est.poses, plain.poses)
    gps = GpsFixes(np.array([0, 3, 6]), np.full(3, 30.0), np.full(3, 120.0), np.ones(3))
    est = solve_linear(g.replace(gps=gps), LinearConfig())
    assert "within gps_eps_thres" in est.diagnostics["gps_warning"]


def test_triangles_never_join_two_fixes_of_one_pose():
    g = with_gps(chain(30, np.random.default_rng(15)), 30.0, 120.0, every=3)
    gps = g.gps
    assert gps is not None
    twice = GpsFixes(np.r_[gps.node, gps.node[:4]], np.r_[gps.lat, gps.lat[:4] + 1e-5],
                     np.r_[gps.lon, gps.lon[:4]], np.r_[gps.sigma_m, gps.sigma_m[:4]])
    eqs = gps_equations(g.replace(gps=twice), LinearConfig(delta_req=200, p_thres=1e9))
    E = eqs.rows.matrix.tocsr()
    assert np.all(np.diff(E.indptr) == 3)  # three distinct poses in every triangle row
