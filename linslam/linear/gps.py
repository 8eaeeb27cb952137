"""GPS fixes as linear equations on node positions (paper section 4.2, Procedures 5, 6, 8).

The fixes are projected to a planar frame (`linslam.geo`, knob `gps_projection`) as complex
points z_a at poses g_a. Three kinds of equation on node positions p (complex, metres):

- adjacent triangles (Procedure 5): for consecutive fixes a, a+1, a+2 with apex a+1,
  p_{a+2} - p_{a+1} = w (p_a - p_{a+1}), w = (z_{a+2} - z_{a+1}) / (z_a - z_{a+1});
- cross-node triangles (Procedure 6): random triples i < j < k of fixes whose sides are all
  at least `gps_eps_thres` and whose longest side is less than `p_thres` times the shortest,
  p_k - p_i = w (p_j - p_i), w = (z_k - z_i) / (z_j - z_i);
- absolute equations p_g = z (BEYOND THE PAPER, `gps_mode` "absolute"/"both").

w is the complex ratio itself: the paper's rho e^{i theta} with cos(theta) from a dot product
loses the sign of the angle (as in Procedures 2-3). A triangle equation holds for every
orientation-preserving similarity, so triangles fix the map's shape only; absolute equations
are non-homogeneous and fix gauge and scale. All of them reach the virtual points through the
exact substitution p = N v (`equations.substitute_nodes`); see `gps_equations` for where the
paper's pseudo-code is not followed literally, and why.

Weights (per real axis, the convention of GTSAM's position priors; knob `gps_weighting`):
"paper" is Sigma_3 of section 4.3, sigma^2 = sigma_ij^2 + sigma_ik^2 for the two GPS
translations t_ij, t_ik of the triangle with apex i, each the difference of two fixes
(sigma_ij^2 = sigma_i^2 + sigma_j^2: our reading); "per-fix" (beyond the paper) is the
first-order propagation of each fix's own sigma into the residual at the true points,
sigma^2 = sigma_k^2 + |w|^2 sigma_j^2 + |1 - w|^2 sigma_i^2. An absolute equation weighs
1/sigma_g^2.

The same rows enter every later stage (`PositionRows.position_normal` for the linear position
solve, `PositionRows.pose_normal` and `PositionRows.cost` for the Gauss-Newton step), so no
stage undoes what GPS fixed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from linslam.geo import Projection, geodesic_distance, projection_for
from linslam.graph import PoseGraph
from linslam.linear.config import GpsWeighting, LinearConfig
from linslam.linear.equations import EquationSystem, build_edge_equations, substitute_nodes
from linslam.types import ComplexArray, FloatArray, IntArray

#: draws per batch of the cross-node sampler (at least; more when many triangles are missing)
_BATCH = 4096


@dataclass(frozen=True)
class PlanarFixes:
    """The graph's fixes in the planar frame of `projection`."""

    node: IntArray
    """Pose index of each fix, shape (k,)."""
    z: ComplexArray
    """Planar position x + iy (east, north metres), shape (k,)."""
    sigma: FloatArray
    """Standard deviation per axis, metres, shape (k,)."""
    lat: FloatArray
    """Latitude, degrees, shape (k,)."""
    lon: FloatArray
    """Longitude, degrees, shape (k,)."""
    projection: Projection
    """The planar frame (at the first fix)."""


def planar_fixes(graph: PoseGraph, config: LinearConfig) -> PlanarFixes | None:
    """The graph's fixes projected by `config.gps.projection`, or None without fixes."""
    gps = graph.gps
    if gps is None or len(gps) == 0:
        return None
    proj = projection_for(config.gps.projection, gps.lat, gps.lon)
    xy = proj.to_planar(gps.lat, gps.lon)
    return PlanarFixes(
        node=np.asarray(gps.node, dtype=np.int64),
        z=xy[:, 0] + 1j * xy[:, 1],
        sigma=np.asarray(gps.sigma_m, dtype=np.float64),
        lat=np.asarray(gps.lat, dtype=np.float64),
        lon=np.asarray(gps.lon, dtype=np.float64),
        projection=proj,
    )


# ----- triangles ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Triangles:
    """Triangles of fixes (indices into the fixes): p_k - p_i = w (p_j - p_i)."""

    i: IntArray
    """Apex fix of each triangle, shape (t,)."""
    j: IntArray
    k: IntArray

    def __len__(self) -> int:
        return len(self.i)

    @staticmethod
    def empty() -> Triangles:
        e = np.zeros(0, dtype=np.int64)
        return Triangles(e, e, e)


def adjacent_triangles(z: ComplexArray, eps_thres: float) -> Triangles:
    """Procedure 5: consecutive fixes a, a+1, a+2 with apex a+1, skipping a triplet in which
    two points are closer than `eps_thres`.

    The printed pseudo-code reads `if rho > eps_thres: break` for each side: its test is
    inverted (the text requires rho > eps_thres of every side, "to ensure that these three nodes
    do not overlap") and `break` would end the loop at the first triplet it rejects, where the
    intent is to skip that triplet. We skip a triplet when some side is below eps_thres.
    """
    if len(z) < 3:
        return Triangles.empty()
    a = np.arange(len(z) - 2)
    d_ab = np.abs(z[a + 1] - z[a])
    d_bc = np.abs(z[a + 2] - z[a + 1])
    d_ac = np.abs(z[a + 2] - z[a])
    ok = (d_ab >= eps_thres) & (d_bc >= eps_thres) & (d_ac >= eps_thres) & (d_ab > 0)
    ok &= d_bc > 0
    a = a[ok]
    return Triangles(a + 1, a, a + 2)


def triangle_accepted(
    d_ij: FloatArray, d_ik: FloatArray, d_jk: FloatArray, eps_thres: float, p_thres: float
) -> FloatArray:
    """Procedure 6's acceptance test of triangles with sides d_ij, d_ik, d_jk (vectorised).

    The text: no two points coincide (every side at least eps_thres) and "the ratio of any two
    sides ... is less than p_thres (the ratio of the longer side to the shorter side)". The
    pseudo-code tests, at each vertex, longer/shorter of its two sides; its first four tests
    reject a ratio > p_thres, but the two at vertex k reject a ratio < p_thres (flipped:
    they would reject every well-shaped triangle). The three vertex pairs cover all pairs of
    sides, so the text's condition is max side / min side < p_thres. The pseudo-code calls the
    threshold k_thres in its input line and p_thres in its tests: one threshold, `p_thres`.
    """
    sides = np.stack([d_ij, d_ik, d_jk])
    shortest, longest = sides.min(axis=0), sides.max(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio_ok = longest < p_thres * shortest
    return np.asarray((shortest >= eps_thres) & (shortest > 0) & ratio_ok)


@dataclass(frozen=True)
class CrossSample:
    """The result of Procedure 6's search."""

    triangles: Triangles
    draws: int
    """Random triples drawn (at most f_max)."""


def _distinct_triples(k: int, size: int, rng: np.random.Generator) -> IntArray:
    """`size` uniformly random sets of three distinct indices in 0..k-1, sorted, (size, 3)."""
    # one call, row by row: a longer batch extends a shorter one (the draw count is exact)
    abc = rng.integers(0, np.array([k, k - 1, k - 2]), size=(size, 3))
    a, b, c = abc[:, 0], abc[:, 1], abc[:, 2]
    b = b + (b >= a)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    c = c + (c >= lo)
    c = c + (c >= hi)
    return np.sort(np.stack([a, b, c], axis=1), axis=1)


def cross_triangles(
    z: ComplexArray,
    delta_req: int,
    f_max: int,
    p_thres: float,
    eps_thres: float,
    rng: np.random.Generator,
    exclude: Triangles | None = None,
) -> CrossSample:
    """Procedure 6: draw random triples of distinct fixes until `delta_req` new triangles pass
    `triangle_accepted` or `f_max` triples are drawn. Triangles are sets: a triple already
    found (or in `exclude`, e.g. the adjacent triangles) counts as a rejected draw, so no
    triangle appears twice. The pseudo-code's `break` after a failed test must mean "draw
    again" (`continue`): breaking out of the search loop would stop at the first bad draw.

    Vectorised: triples are drawn and tested in batches; the draw count is exact (the index of
    the draw that found the last triangle, as a one-at-a-time search would report).
    """
    k = len(z)
    if k < 3 or delta_req <= 0 or f_max <= 0:
        return CrossSample(Triangles.empty(), 0)
    seen: set[int] = set()
    if exclude is not None and len(exclude):
        ex = np.sort(np.stack([exclude.i, exclude.j, exclude.k], axis=1), axis=1)
        seen.update((ex[:, 0] * k * k + ex[:, 1] * k + ex[:, 2]).tolist())
    found: list[IntArray] = []
    n_found, draws = 0, 0
    while n_found < delta_req and draws < f_max:
        size = min(f_max - draws, max(_BATCH, 8 * (delta_req - n_found)))
        t = _distinct_triples(k, size, rng)
        zi, zj, zk = z[t[:, 0]], z[t[:, 1]], z[t[:, 2]]
        ok = triangle_accepted(np.abs(zj - zi), np.abs(zk - zi), np.abs(zk - zj), eps_thres,
                               p_thres)
        key = t[:, 0] * k * k + t[:, 1] * k + t[:, 2]
        # the first occurrence of each key in this batch, and not found before
        _, first = np.unique(key, return_index=True)
        new = np.zeros(size, dtype=bool)
        new[first] = True
        if seen:
            new &= ~np.isin(key, np.fromiter(seen, dtype=np.int64, count=len(seen)))
        hit = np.flatnonzero(ok & new)
        take = hit[: delta_req - n_found]
        if len(take) == delta_req - n_found:
            draws += int(take[-1]) + 1
        else:
            draws += size
        found.append(t[take])
        seen.update(key[take].tolist())
        n_found += len(take)
    tri = np.concatenate(found) if found else np.zeros((0, 3), dtype=np.int64)
    return CrossSample(Triangles(tri[:, 0], tri[:, 1], tri[:, 2]), draws)


# ----- equations ------------------------------------------------------------------------------


@dataclass(frozen=True)
class PositionRows:
    """Weighted complex linear equations `matrix @ p = rhs` on the n node positions."""

    matrix: sp.csr_matrix
    """Coefficients, complex, shape (r, n)."""
    rhs: ComplexArray
    """Right-hand sides, shape (r,)."""
    weight: FloatArray
    """Weight per real axis of each equation's residual (1 / its per-axis variance), (r,)."""

    def __len__(self) -> int:
        return int(self.matrix.shape[0])

    def virtual(self, calibration: float = 1.0) -> EquationSystem:
        """The rows on the 2n virtual points, through the exact substitution p = N v, their
        weights multiplied by `calibration` (see `weight_calibration`)."""
        return substitute_nodes(self.matrix, self.rhs, self.weight * calibration)

    def residual(self, positions: ComplexArray) -> ComplexArray:
        return np.asarray(self.matrix @ positions - self.rhs)

    def cost(self, positions: ComplexArray) -> float:
        """0.5 sum w |r|^2: GTSAM's error of the rows as Gaussian factors (a position prior
        0.5 |p - z|^2 / sigma^2 for an absolute row)."""
        r = self.residual(positions)
        return 0.5 * float(np.sum(self.weight * (r.real**2 + r.imag**2)))

    def _real(self) -> tuple[sp.csr_matrix, FloatArray]:
        """The rows as real rows (2r, 2n) on interleaved (x_0, y_0, x_1, ...), and weights."""
        E = sp.coo_matrix(self.matrix)
        re, im = E.data.real, E.data.imag
        r2, c2 = 2 * E.row, 2 * E.col
        rows = np.concatenate([r2, r2, r2 + 1, r2 + 1])
        cols = np.concatenate([c2, c2 + 1, c2, c2 + 1])
        vals = np.concatenate([re, -im, im, re])
        r, n = E.shape
        M = sp.csr_matrix((vals, (rows, cols)), shape=(2 * r, 2 * n))
        return M, np.repeat(self.weight, 2)

    def position_normal(self, positions: ComplexArray) -> tuple[sp.csc_matrix, FloatArray]:
        """(H, g) of 0.5 sum w |E (p + dp) - rhs|^2 in the real step dp (2n interleaved):
        H = J^T W J, g = J^T W r at `positions`, the convention of
        `gauss_newton.assemble_normal`."""
        J, w = self._real()
        r = self.residual(positions)
        r2 = np.empty(2 * len(r))
        r2[0::2], r2[1::2] = r.real, r.imag
        JtW = J.T @ sp.diags(w)
        return sp.csc_matrix(JtW @ J), np.asarray(JtW @ r2, dtype=np.float64)

    def pose_normal(self, poses: FloatArray) -> tuple[sp.csc_matrix, FloatArray]:
        """(H, g) in the Gauss-Newton step xi (3n) of T <- T Exp(xi): to first order a node's
        position moves by R(theta) (xi_x, xi_y), the Jacobian of GTSAM's position prior."""
        n = len(poses)
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        node = np.arange(n)
        rows = np.concatenate([2 * node, 2 * node, 2 * node + 1, 2 * node + 1])
        cols = np.concatenate([3 * node, 3 * node + 1, 3 * node, 3 * node + 1])
        P = sp.csr_matrix((np.concatenate([c, -s, s, c]), (rows, cols)), shape=(2 * n, 3 * n))
        H, g = self.position_normal(poses[:, 0] + 1j * poses[:, 1])
        return sp.csc_matrix(P.T @ H @ P), np.asarray(P.T @ g, dtype=np.float64)


def triangle_rows(
    fixes: PlanarFixes, tri: Triangles, n: int, weighting: GpsWeighting
) -> PositionRows:
    """One equation p_k + (w - 1) p_i - w p_j = 0 per triangle, weighted by `weighting`."""
    z, sigma2 = fixes.z, fixes.sigma**2
    w = (z[tri.k] - z[tri.i]) / (z[tri.j] - z[tri.i])
    if weighting == "paper":
        var = 2.0 * sigma2[tri.i] + sigma2[tri.j] + sigma2[tri.k]
    elif weighting == "per-fix":
        var = sigma2[tri.k] + np.abs(w) ** 2 * sigma2[tri.j] + np.abs(1.0 - w) ** 2 * sigma2[tri.i]
    else:
        raise ValueError(f"gps_weighting {weighting!r}: expected paper or per-fix")
    t = len(tri)
    node = fixes.node
    rows = np.repeat(np.arange(t), 3)
    cols = np.stack([node[tri.k], node[tri.i], node[tri.j]], axis=1).ravel()
    vals = np.stack([np.ones(t, dtype=np.complex128), w - 1.0, -w], axis=1).ravel()
    E = sp.csr_matrix((vals, (rows, cols)), shape=(t, n))
    return PositionRows(E, np.zeros(t, dtype=np.complex128), 1.0 / var)


def absolute_rows(fixes: PlanarFixes, n: int) -> PositionRows:
    """p_g = z for every fix (BEYOND THE PAPER), weight 1/sigma^2."""
    k = len(fixes.z)
    E = sp.csr_matrix((np.ones(k, dtype=np.complex128), (np.arange(k), fixes.node)), shape=(k, n))
    return PositionRows(E, fixes.z.astype(np.complex128), 1.0 / fixes.sigma**2)


def stack_rows(parts: list[PositionRows], n: int) -> PositionRows:
    if not parts:
        return PositionRows(sp.csr_matrix((0, n), dtype=np.complex128), np.zeros(0, complex),
                            np.zeros(0))
    return PositionRows(
        sp.csr_matrix(sp.vstack([p.matrix for p in parts], format="csr")),
        np.concatenate([p.rhs for p in parts]),
        np.concatenate([p.weight for p in parts]),
    )


@dataclass(frozen=True)
class GpsEquations:
    """The GPS equations of one graph and config, with what went into them."""

    fixes: PlanarFixes | None
    """The projected fixes (None without fixes)."""
    rows: PositionRows | None
    """All GPS equations on node positions; None when GPS is not used."""
    absolute: bool
    """Whether `rows` hold absolute equations (they fix gauge and scale: no anchor, no rho)."""
    adjacent: Triangles
    cross: Triangles
    draws: int
    """Random triples drawn by Procedure 6."""
    warning: str | None
    """Why the fixes were not used (one line), or None."""

    @property
    def n_triangles(self) -> int:
        return len(self.adjacent) + len(self.cross)

    def diagnostics(self) -> dict:
        d: dict = {
            "gps_fixes": 0 if self.fixes is None else len(self.fixes.z),
            "n_gps_triangles": self.n_triangles,
            "n_gps_adjacent": len(self.adjacent),
            "n_gps_cross": len(self.cross),
            "gps_draws": self.draws,
            "n_gps_absolute": (len(self.fixes.z) if self.absolute and self.fixes else 0),
            "gps_used": self.rows is not None,
        }
        if self.fixes is not None:
            d["gps_frame"] = self.fixes.projection.crs
        if self.warning:
            d["gps_warning"] = self.warning
        return d

    def summary(self) -> str:
        if self.rows is None:
            return self.warning or "GPS fixes not used (gps_mode none)"
        parts = [f"{self.n_triangles} GPS triangles ({len(self.adjacent)} adjacent, "
                 f"{len(self.cross)} cross-node in {self.draws} draws)"]
        if self.absolute:
            parts.append(f"{len(self.fixes.z) if self.fixes else 0} absolute GPS equations")
        return ", ".join(parts)


def gps_equations(graph: PoseGraph, config: LinearConfig) -> GpsEquations:
    """Procedures 5 and 6 (and absolute rows) for `graph.gps` under `config`.

    Where the paper's pseudo-code contradicts its text we follow the text (see
    `adjacent_triangles`, `triangle_accepted`, `cross_triangles`). Procedure 8 writes the
    combined system F p_acc = G with Sigma_4 = diag(Sigma_1, Sigma_2, Sigma_3) and Sigma_2 = 0:
    Sigma_4 is singular, so its least-squares formula (F^T Sigma_4^-1 F)^-1 cannot be
    evaluated; the node relation C p = D p_v is exact and is substituted (p = N v), which is the
    limit that formula intends, never approximated by a huge weight.

    Fewer than three fixes, or all of them within `gps_eps_thres` of the first: the GPS
    equations are skipped and `warning` says so (the solve goes on without GPS).
    """
    fixes = planar_fixes(graph, config)
    empty = Triangles.empty()
    if fixes is None or config.gps.mode == "none":
        return GpsEquations(fixes, None, False, empty, empty, 0, None)
    k = len(fixes.z)
    if k < 3:
        return GpsEquations(fixes, None, False, empty, empty, 0,
                            f"{k} GPS fix(es), fewer than 3: GPS equations skipped")
    if np.max(np.abs(fixes.z - fixes.z[0])) < max(config.gps.eps_thres, 1e-12):
        return GpsEquations(fixes, None, False, empty, empty, 0,
                            f"all {k} GPS fixes lie within gps_eps_thres = "
                            f"{config.gps.eps_thres:g} m of one point: GPS equations skipped")
    n = graph.n_poses
    parts: list[PositionRows] = []
    adjacent, cross, draws = empty, empty, 0
    if config.gps.mode in ("triangles", "both"):
        if config.gps.adjacent:
            adjacent = adjacent_triangles(fixes.z, config.gps.eps_thres)
        sample = cross_triangles(
            fixes.z, config.gps.delta_req, config.gps.f_max, config.gps.p_thres,
            config.gps.eps_thres, np.random.default_rng(config.gps.seed), exclude=adjacent,
        )
        cross, draws = sample.triangles, sample.draws
        tri = Triangles(*(np.concatenate([getattr(adjacent, f), getattr(cross, f)])
                          for f in ("i", "j", "k")))
        # two fixes of one pose (possible in graphs built in memory; the CLI averages them)
        # would make the equation read p_k = p_i: such triangles carry no shape and are dropped
        node = fixes.node
        own = (node[tri.i] != node[tri.j]) & (node[tri.i] != node[tri.k])
        own &= node[tri.j] != node[tri.k]
        if not own.all():
            tri = Triangles(tri.i[own], tri.j[own], tri.k[own])
        if len(tri):
            parts.append(triangle_rows(fixes, tri, n, config.gps.weighting))
    absolute = config.gps.mode in ("absolute", "both")
    if absolute:
        parts.append(absolute_rows(fixes, n))
    if not parts:
        return GpsEquations(fixes, None, False, adjacent, cross, draws,
                            f"no GPS triangle found among {k} fixes ({draws} draws): "
                            "GPS equations skipped")
    return GpsEquations(fixes, stack_rows(parts, n), absolute, adjacent, cross, draws, None)


def weight_calibration(graph: PoseGraph, config: LinearConfig, edges: EquationSystem) -> float:
    """The factor that puts the GPS rows' weights in the units of the edge equations' weights
    in the virtual-point solve (BEYOND THE PAPER).

    A GPS row's weight is 1/sigma^2 per axis, in metres. An edge equation's weight follows the
    `edge_variance` rule, which (except "propagated") ignores the equation's own scale: a
    division-free equation's residual is |z_ix - z_iy| = sqrt(2) L times a translation error,
    so with L = 30 the edges would outweigh the GPS by about 1800 times what their statistics
    say. The factor is the median over edge equations of (rule weight) / (first-order
    propagated weight 1/E|r|^2), times 1/2 for the per-axis convention (E|r|^2 = 2 sigma^2): 1/2
    with "propagated" edges, close to 1 for the paper preset. Later stages need none (their
    edge terms are GTSAM's objective, in the same units as the GPS rows).
    """
    if config.edge_variance == "propagated":
        return 0.5
    prop = build_edge_equations(
        graph, config.axis_length, config.equation_form, config.eps_thres, "propagated"
    ).weight
    n_edge_rows = 2 * graph.n_edges
    ratio = edges.weight[:n_edge_rows] / prop
    ratio = ratio[np.isfinite(ratio) & (ratio > 0)]
    return 0.5 * float(np.median(ratio)) if len(ratio) else 0.5


# ----- scale and frame ------------------------------------------------------------------------


def scale_from_distances(eqs: GpsEquations, positions_unit: ComplexArray) -> float | None:
    """rho fitted to GPS distances (BEYOND THE PAPER, `scale_from_gps`): positions are
    p = rho p1; minimise sum (rho |p1_a - p1_b| - d_ab)^2 over the pairs of fixes that are
    sides of the GPS triangles, plus consecutive fixes, with d_ab the WGS84 geodesic distance
    (pyproj.Geod, independent of the projection). None when no pair has length."""
    f = eqs.fixes
    if f is None:
        return None
    k = len(f.z)
    a = [np.arange(k - 1)]
    b = [np.arange(1, k)]
    for t in (eqs.adjacent, eqs.cross):
        a += [t.i, t.i, t.j]
        b += [t.j, t.k, t.k]
    pa, pb = np.concatenate(a), np.concatenate(b)
    d = geodesic_distance(f.lat[pa], f.lon[pa], f.lat[pb], f.lon[pb])
    u = np.abs(positions_unit[f.node[pa]] - positions_unit[f.node[pb]])
    den = float(np.sum(u * u))
    if not den > 0:
        return None
    return float(np.sum(u * d) / den)


def similarity_to_fixes(
    positions: ComplexArray, fixes: PlanarFixes, rigid: bool = False
) -> tuple[complex, complex]:
    """(a, b) minimising sum_g |a p_g + b - z_g|^2 / sigma_g^2: the orientation-preserving
    similarity that puts the estimate on the fixes (|a| its scale, arg a its rotation); with
    `rigid`, |a| = 1 (the best rotation is the same, the translation follows)."""
    w = 1.0 / fixes.sigma**2
    p = positions[fixes.node]
    pm = np.sum(w * p) / np.sum(w)
    zm = np.sum(w * fixes.z) / np.sum(w)
    dp, dz = p - pm, fixes.z - zm
    den = float(np.sum(w * np.abs(dp) ** 2))
    a = complex(np.sum(w * np.conj(dp) * dz) / den) if den > 0 else 1.0 + 0j
    if rigid and abs(a) > 0:
        a = a / abs(a)
    return a, complex(zm - a * pm)


def apply_similarity(poses: FloatArray, a: complex, b: complex) -> FloatArray:
    """Poses moved by p -> a p + b, headings turned by arg a."""
    p = a * (poses[:, 0] + 1j * poses[:, 1]) + b
    out = np.empty_like(poses)
    out[:, 0], out[:, 1] = p.real, p.imag
    out[:, 2] = np.angle(np.exp(1j * (poses[:, 2] + np.angle(a))))
    return out
