"""`LinearConfig`: every choice of the linear back-end as a named knob, and its two presets.

`paper_preset()` is the paper's method as written. `best_preset()` is the combination a grid over
generated and real graphs found most accurate near a time budget (see its docstring for how it
was chosen and where it leaves the budget).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Literal, get_args

from linslam.config import check_fields
from linslam.outliers.knobs import OutlierKnobs

EquationForm = Literal["paper", "division_free"]
EdgeVariance = Literal["paper", "unit", "translation", "propagated"]
ScaleTerms = Literal["J1+J2", "J1", "J2", "none"]
RotationMethod = Literal["svd", "direct"]
PositionRefinement = Literal["none", "linear", "gauss-newton"]
AnchorChoice = Literal["graph", "center"]
GaussNewtonSolver = Literal["direct", "pcg", "reuse"]
GaussNewtonUpdate = Literal["pose", "rotation"]
SolverName = Literal["auto", "cholmod", "scipy"]
OrderingName = Literal["auto", "amd", "metis", "nesdis", "colamd", "natural"]
GpsMode = Literal["triangles", "absolute", "both", "none"]
GpsWeighting = Literal["paper", "per-fix"]
GpsProjection = Literal["local", "utm"]


MAX_AXIS_LENGTH = 1e12
"""Largest axis_length accepted. The equations carry a translation t only within the rounding
of z = t + L r (about 1e-16 L), so at L = 1e12 translations below 1e-4 units are already
lost, and far larger L overflow (L^2 in the scale polynomial)."""


@dataclass(frozen=True)
class LinearConfig(OutlierKnobs):
    """Configuration of the linear virtual-coordinate back-end (defaults: the paper's method).

    The `outlier_*` knobs (`linslam.outliers.OutlierKnobs`) run outlier removal first."""

    axis_length: float = 1.0
    """L, the distance of the virtual points i_x, i_y from node i along its local axes
    (the paper: 1). A rotation error dtheta of a measurement moves j_x by L * dtheta and a
    translation error dt moves it by dt, so L sets how much the equations weigh rotations."""

    equation_form: EquationForm = "paper"
    """How each triangle (i_x, i_y, k), k = j_x or j_y, becomes a complex equation.
    "paper": p_iy - p_k = w (p_ix - p_k) with w = (z_iy - z_k)/(z_ix - z_k) computed as a
    complex ratio, and the paper's degenerate cases (p_ix = p_k when |z_ix - z_k| < eps_thres,
    p_iy = p_k when |z_iy - z_k| < eps_thres). "division_free": the same equation multiplied by
    (z_ix - z_k), (z_iy - z_k) p_ix + (z_k - z_ix) p_iy + (z_ix - z_iy) p_k = 0, which needs no
    degenerate case (beyond the paper)."""

    edge_variance: EdgeVariance = "paper"
    """How the variance of each equation (Sigma_1, weight = 1/variance) follows from the edge's
    3x3 information matrix I (covariance C = I^-1). "paper": one scalar sigma^2 per edge used
    for both of its equations; our reading of "a single variance for the entire pose
    transformation" is the mean of the diagonal of C, (C_xx + C_yy + C_tt)/3. "unit": every
    equation weighs 1 (ordinary least squares). "translation": sigma^2 = (C_xx + C_yy)/2, the
    mean translation variance. "propagated": first-order propagation of the full C into each
    equation's complex residual, E|r|^2 = |dr/dz_k|^2 (C_xx + C_yy + 2 L C_y,t + L^2 C_tt) for
    k = j_x (with -2 L C_x,t for k = j_y); see `linslam.linear.variance` (beyond the paper)."""

    scale_terms: ScaleTerms = "J1+J2"
    """Which terms of Procedure 7's J(rho) fix the map scale rho: J1 (virtual axes of length L),
    J2 (edge lengths |t_ij|) or both (the paper); "none" keeps rho = 1, the anchor frame's
    own scale (beyond the paper: the control against which J's scale recovery is measured)."""

    rotation: RotationMethod = "svd"
    """How each frame's rotation is recovered. "svd": Procedure 9, registration of the
    neighbours' and the virtual points' offsets (global) onto their measured local offsets,
    with the reflection fix R = V diag(1, det(V U^T)) U^T. "direct": arg(p_ix - p_i)."""

    position_refinement: PositionRefinement = "none"
    """Steps after the paper's method (beyond the paper; `linslam.linear.refinement`). "none":
    positions from the virtual points. "linear": a second sparse linear solve for all
    positions given the recovered rotations, the exact minimiser of GTSAM's objective over the
    positions with the rotations held (Log's translation part V(omega)^-1 R_z^T (R_i^T (p_j -
    p_i) - t_z) is linear in p for fixed angles), anchor fixed. "gauss-newton": "linear", then
    `gauss_newton_steps` Gauss-Newton steps of the full SE(2) problem, each halved until it
    lowers the objective (at most 10 times, else not taken)."""

    heading_solve: bool = False
    """With position_refinement "linear" or "gauss-newton": before the position solve, the
    recovered headings are replaced by the exact minimiser of the rotation measurements' part
    of the objective, sum w_ij wrap(theta_j - theta_i - theta_ij)^2 (w_ij the heading's
    marginal information), among headings whose residuals wrap as at the recovered ones: one
    Laplacian solve (`linslam.linear.headings`; beyond the paper). The virtual-point solution
    settles the 2 pi ambiguities that LAGO settles along a spanning tree, the rotation
    measurements then pin the relative headings that the shrinking far frames leave loose
    (a generated 100,000-pose Manhattan-like graph: the position solve's objective 3.7e6 ->
    1.0e6, after one Gauss-Newton rotation step 6.1e5 -> 3.8e5). Ignored with
    position_refinement "none": the virtual positions belong to the recovered headings."""

    gauss_newton_steps: int = 1
    """With position_refinement "gauss-newton": how many Gauss-Newton steps (each relinearised,
    refactored and halved as described there) follow the linear position solve (beyond the
    paper). On manhattan.g2o one step from L = 300 leaves f/f* = 1.027 and a second gives
    1.0000."""

    final_position_solve: bool = False
    """With position_refinement "gauss-newton" and gauss_newton_update "pose": after the steps,
    solve the positions once more given the final rotations (the "linear" solve; beyond the
    paper). With the rotations held it is exact, so it never raises the objective; one
    Gauss-Newton step leaves f/f* = 1.027 on manhattan.g2o, and this solve after it 1.0000.
    With gauss_newton_update "rotation" every step already ends with it (nothing is
    repeated)."""

    gauss_newton_update: GaussNewtonUpdate = "pose"
    """What a Gauss-Newton step changes (beyond the paper). "pose": the SE(2) step applied to
    every pose, T <- T Exp(alpha xi), alpha halved until the objective falls. "rotation": only
    the step's heading increments are taken, theta <- theta + alpha omega, and the positions are
    solved exactly at the new headings (the "linear" solve), alpha halved on the headings
    until the objective falls. The step's position part is first order in the heading errors,
    which along a long drifting chain move positions by metres: on a 30,000-pose Manhattan-like
    graph the full pose step raises the objective from 1.1e5 to 6.1e7 (taken at alpha 1/8:
    9.3e4), its headings with exact positions lower it to 2.6e4. Where the pose step is taken
    whole, one "rotation" step equals one "pose" step plus `final_position_solve`."""

    gauss_newton_solver: GaussNewtonSolver = "direct"
    """How each Gauss-Newton step's 3n x 3n normal equations are solved (beyond the paper).
    "direct": factored (CHOLMOD or SuperLU), the exact step. "pcg": at most
    `gauss_newton_cg_iterations` conjugate-gradient iterations preconditioned by the linear
    position solve's factor and a factor of the rotation block (`linslam.linear.truncated`),
    a truncated step at a fraction of the factorization's cost. "reuse": the first step
    factored, each later one by CG preconditioned with that factor."""

    gauss_newton_cg_iterations: int = 10
    """With gauss_newton_solver "pcg": the CG iterations per Gauss-Newton step."""

    eps_thres: float = 1e-9
    """epsilon_thres of Procedures 2-3, in the measurement's length unit: a virtual point j_x or
    j_y closer than this to i_x (or i_y) in frame i counts as coincident. The default is far
    above the rounding error of z_k = t + L r (about 1e-16 |t|) and far below any physical
    separation; raise it (say 1e-3) to treat near-coincidences as coincidences too."""

    solver: SolverName = "auto"
    """Sparse solver for the normal equations: "cholmod" (scikit-sparse, the complex Hermitian
    matrix factored directly), "scipy" (SuperLU), or "auto" (CHOLMOD when importable)."""

    ordering: OrderingName = "auto"
    """Fill-reducing ordering of the node graph for CHOLMOD, computed once per graph structure
    and shared (expanded per block) by the virtual, position and Gauss-Newton systems: "amd",
    "metis", "nesdis" (CHOLMOD's nested dissection), "colamd", "natural" (none), or "auto"
    (AMD up to 50,000 poses, METIS beyond; see `linslam.linear.structure`). SciPy's
    SuperLU uses its own minimum-degree ordering whatever this says (solver plumbing)."""

    anchor: int | None = None
    """Pose (0-based index) whose frame fixes the gauge: p_a = 0, p_ax = L rho, p_ay = i L rho.
    None means the pose `anchor_choice` names. The estimate is returned in this pose's frame
    when it is given, else in the graph's anchor's (as every back-end returns it)."""

    anchor_choice: AnchorChoice = "graph"
    """With `anchor` None, the pose that fixes the gauge (beyond the paper). "graph": the
    graph's anchor (its first FIXed pose, else pose 0). "center": the pose in the middle of
    the graph in hops (`PoseGraph.central_pose`), which halves the longest distance to the
    anchor. The anchored least-squares solution shrinks with the distance from its anchor
    (on a generated 30,000-pose Manhattan graph the median |p_ix - p_i| is below 1e-3 L), so
    the far frames' rotations come from tiny vectors. The choice matters at scale but not in
    one direction: `linear-best` f/f* from pose 0 / from the centre on generated Manhattan
    graphs (seeds 0, 1) is 1.002 / 1.004 and 1.017 / 1.049 at 1,000 poses, 1.105 / 1.104 and
    1.147 / 1.036 at 3,500, 1.112 / 1.145 and 1.243 / 1.029 at 10,000, 1.606 / 2.535 and
    1.028 / 1.114 at 20,000, 5.860 / 1.128 and 1.140 / 1.209 at 30,000; on manhattan.g2o
    1.027 / 1.069. So "graph" stays the default of both presets."""

    gps_mode: GpsMode = "triangles"
    """How the graph's GPS fixes enter (see `linslam.linear.gps`). "triangles" (the paper,
    section 4.2): similarity-triangle equations on node positions (Procedures 5, 6), which fix
    the map's shape only; gauge and scale still come from the anchor and Procedure 7.
    "absolute" (beyond the paper): each fix is the linear equation p_g = z_g in the GPS planar
    frame, weight 1/sigma_g^2; non-homogeneous, so it fixes gauge and scale: no anchor, no rho.
    "both": triangles and absolute equations (the two share the fixes' errors, so each fix's
    information counts more than once). "none": the fixes are ignored. Every later stage
    (position solve, Gauss-Newton step) includes the same equations. In the virtual-point solve
    the GPS weights are put in the edge equations' units (`linslam.linear.gps.
    weight_calibration`, beyond the paper). Default: the paper's."""

    gps_adjacent: bool = True
    """Add Procedure 5's triangles of consecutive fixes (the paper builds both kinds)."""

    delta_req: int = 100
    """Delta_req of Procedure 6: the number of cross-node triangles wanted (0: none). The paper
    gives no value; 100 triangles over a few hundred fixes tie the whole map together at a
    negligible cost (one sparse row each). Many more are not better: triangles that share fixes
    share their errors but are weighted as independent, so GPS becomes over-confident (measured
    on 3000-pose drifting grids with 300 fixes: best ATE at 30-100, worse at 1000)."""

    f_max: int = 100_000
    """f_max of Procedure 6: the most random triples drawn. The paper gives no value; with
    p_thres = 2 a random triple of fixes spread over a map is accepted in roughly one draw of
    ten, so 1000 draws per wanted triangle is a wide margin that still costs milliseconds."""

    p_thres: float = 2.0
    """p_thres (called k_thres in Procedure 6's input line) of Procedure 6: a triangle is kept
    when its longest side is less than p_thres times its shortest (> 1). The paper gives no
    value; 2 keeps well-shaped triangles (a skinny one defines its shape poorly)."""

    gps_eps_thres: float = 1e-3
    """epsilon_thres of Procedures 5 and 6, metres: two fixes closer than this count as the same
    point and their triplet is skipped. Default 1 mm: distinct to any receiver; larger values
    (a few sigma) drop triangles whose shape is mostly noise."""

    gps_weighting: GpsWeighting = "paper"
    """Variance of a triangle equation. "paper": Sigma_3 of section 4.3, sigma_ij^2 + sigma_ik^2
    for the two GPS translations at the apex i (sigma_ij^2 = sigma_i^2 + sigma_j^2, our
    reading). "per-fix" (beyond the paper): each fix's own sigma propagated to first order,
    sigma_k^2 + |w|^2 sigma_j^2 + |1 - w|^2 sigma_i^2."""

    gps_projection: GpsProjection = "local"
    """Planar frame of the fixes: "local", a transverse Mercator centred at the first fix (scale 1
    there, continuous across UTM zone boundaries), or "utm", the UTM zone of the first fix (the
    paper's option; its scale factor 0.9996-1.001 shows in absolute equations)."""

    scale_from_gps: bool = False
    """Beyond the paper: with "triangles", take rho from the GPS (least squares between the
    estimate's distances and the WGS84 geodesic distances of the fixes that form the triangles'
    sides and of consecutive fixes) instead of Procedure 7's J(rho). Ignored with absolute
    equations (they fix the scale themselves)."""

    gps_seed: int = 0
    """Seed of Procedure 6's random draws (the same seed gives the same triangles)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, positive=("axis_length",), non_negative=("eps_thres",))
        if self.axis_length > MAX_AXIS_LENGTH:
            raise ValueError(
                f"axis_length must be at most {MAX_AXIS_LENGTH:g}, got {self.axis_length!r}"
            )
        if not (isinstance(self.gauss_newton_steps, int) and self.gauss_newton_steps >= 1):
            raise ValueError(f"gauss_newton_steps must be an integer >= 1, got "
                             f"{self.gauss_newton_steps!r}")
        if not (isinstance(self.gauss_newton_cg_iterations, int)
                and self.gauss_newton_cg_iterations >= 1):
            raise ValueError(f"gauss_newton_cg_iterations must be an integer >= 1, got "
                             f"{self.gauss_newton_cg_iterations!r}")
        if self.anchor is not None and self.anchor < 0:
            raise ValueError(f"anchor must be a pose index >= 0, got {self.anchor!r}")
        if self.delta_req < 0 or self.f_max < 0:
            raise ValueError(f"delta_req and f_max must be >= 0, got {self.delta_req}, "
                             f"{self.f_max}")
        if not self.p_thres > 1:
            raise ValueError(f"p_thres must be > 1, got {self.p_thres!r}")
        if not self.gps_eps_thres >= 0:
            raise ValueError(f"gps_eps_thres must be >= 0, got {self.gps_eps_thres!r}")
        for name, options in (("gps_mode", GpsMode), ("gps_weighting", GpsWeighting),
                              ("gps_projection", GpsProjection),
                              ("gauss_newton_solver", GaussNewtonSolver),
                              ("gauss_newton_update", GaussNewtonUpdate)):
            if getattr(self, name) not in get_args(options):
                raise ValueError(f"{name} must be one of {', '.join(get_args(options))}, "
                                 f"got {getattr(self, name)!r}")


def paper_preset() -> LinearConfig:
    """The paper's method as written: paper equations, L = 1, one scalar variance per edge,
    J1 + J2 scale, Procedure 9 rotations, no refinement."""
    return LinearConfig()


def best_preset() -> LinearConfig:
    """The most accurate combination of knobs, near a time budget (beyond the paper).

    Rule (issue 11): among the combinations whose time is within 2x of `linear-paper`'s on
    the same graph, the most accurate by f/f* against the best-known optimum
    (`linslam.optimum`) and ATE against the truth (generated graphs) or against that optimum
    (real files). Graphs: 8 generated (manhattan 3500 and intel-like 1728 poses, seeds 0-1,
    per-edge noise spread 1 and 4) plus intel, manhattan and city10000. Grid: axis_length
    (30, 100, 300, 1000) x edge_variance ("paper", "propagated") x refinement (the position
    solve alone; one or two exact Gauss-Newton steps; truncated conjugate-gradient steps, with
    the block preconditioner or reusing the first step's factor; each Gauss-Newton variant as
    pose steps with or without the final position solve, or as rotation steps,
    `gauss_newton_update`), division-free equations, J1 + J2, SVD rotations; the
    earlier sweep (experiments/results/sweep_linear.csv.gz) had already ruled out L <= 10 and
    the paper form with refinement. Record: `python -m experiments.choose_linear_best`
    (experiments/results/choose_linear_best.json).

    Figures (f/f* on intel / manhattan / city10000; generated: geometric mean and worst f/f*,
    geometric mean and worst of ATE / ATE(optimum) against the truth; ATE against the optimum
    on the real files, LAGO's being 0.017 / 0.246 / 0.0047 m):
    - this preset, L = 300, "propagated", the heading solve (`heading_solve`: the rotation
      measurements' exact minimiser in the recovered rotations' basin), the position solve,
      one Gauss-Newton rotation step (its headings, the positions solved exactly at them):
      1.0000 / 1.0000 / 1.0000; generated 1.00001, worst 1.0001, ATE 1.0025 (worst 1.019);
      0.00023 / 0.00092 / 0.00049 m. With the heading solve the virtual-point solution
      contributes only the 2 pi multiples of the rotation residuals, so every L and both
      variances of the grid give these figures to the digits shown; at scale those multiples
      are what LAGO's spanning tree gets wrong (a generated 100,000-pose Manhattan-like graph,
      f* = 8.97e4 from LM: this preset f/f* 4.27 and ATE against the truth 10 m, without the
      heading solve 6.78 and 25 m, LAGO 363 and 109 m, linear-paper 1953).
    - the same without the heading solve (the previous preset): 1.0000 on the three files;
      generated 1.00004, worst 1.0002, ATE 1.009 (worst 1.073); 0.00025 / 0.0010 / 0.00044 m.
    - the step as a pose step, then the final position solve (the preset before), no heading
      solve: the same on the three files, where the pose step is taken whole (and the two are
      then the same computation), but generated 1.017, worst 1.144 (manhattan seed 1, spread
      4: the pose step halved twice), ATE 1.000 (worst 1.073).
    - a pose step without the final position solve (the preset before): 1.0005 / 1.027 / 1.0027;
      generated 1.069, worst 1.162, ATE 1.001 (worst 1.080); 0.0008 / 0.0045 / 0.0029 m.
    - "linear" only: 1.051 / 1.065 / 1.193; generated 1.143, worst 1.433, ATE 1.081 (worst
      2.16); 0.053 / 0.21 / 0.20 m (since the position solve is exact, manhattan's 1.164
      became 1.065); with the heading solve 1.051 / 1.011 / 1.181, generated 1.109, worst
      1.272, ATE 1.105 (worst 2.21).
    - two Gauss-Newton steps and the final solve: 1.0000 on all three; generated 1.004, worst
      1.036, ATE 0.996; 1.3e-5 / 4.1e-5 / 1.5e-5 m. Two rotation steps: generated 1.00000,
      worst 1.00000, ATE 1.000; 2.9e-6 / 7.5e-6 / 3.0e-6 m (with the heading solve 3.4e-6 /
      5.8e-6 / 2.8e-6 m).
    - truncated steps (`gauss_newton_solver = "pcg"`, 10 CG iterations), one step and the
      final solve: 1.0012 / 1.0013 / 1.0015; generated 1.005, worst 1.017, but ATE 1.056
      (worst 2.06) and 0.035 / 0.16 / 0.034 m: CG leaves the long-wavelength error that costs
      little in f and much in ATE; two truncated steps 1.0004 / 1.0006 / 1.0001, ATE 1.038
      (worst 1.89). "reuse" (a factored step, then CG with its factor) does no better (ATE
      1.041).
    - L = 100 and 1000 are within 0.1 % of L = 300; the "paper" variance fails manhattan.g2o
      with every refinement (1.49-1.64 after Gauss-Newton steps, 0.2 m).

    Time, as a multiple of linear-paper's on intel / manhattan / city10000 (`python -m
    experiments.bench --repeats 5 --variants`, one process, BLAS on one thread, medians; runs
    on the 2-core machine, whose neighbours move ratios by 20 % between runs): this preset
    2.70-2.77 / 3.20-3.29 / 2.68-2.96x over four runs (experiments/bench_baseline.json:
    2.70 / 3.29 / 2.68x), the
    heading solve adding 4-7 % (0.7 / 1.4 / 5.1 ms; linear-best with and without it timed in
    turn, median ratio 1.07 / 1.07 / 1.04); without it (the previous preset) 2.54-2.72 /
    2.99-3.30 / 2.51-2.71x over eight runs; the pose step with the final position solve
    2.25-2.97 / 3.10-3.45 / 1.92-2.80x (linear-paper itself
    became faster again, 10-11 ms on manhattan against 11.4 before and 14.3 before that, once
    the direct methods stopped evaluating the cost inside their timing, so the multiples grew
    while linear-best's time fell, 39 to 31-33 ms there); a pose step alone 1.7-2.8x; "linear"
    only 1.06-1.7x; two steps 2.8-4.8x. Strictly, only "linear" stays within 2x on all three
    files: a Gauss-Newton step (Jacobians, the 3n x 3n system, its factorization, the cost)
    alone takes about as long as linear-paper's whole solve, and CHOLMOD's numeric
    factorizations alone (the complex, two position and the Gauss-Newton systems: 2.4 + 2.3 +
    4.4 + 2.3 ms on manhattan) are 4.7x the paper's. We chose the heading solve and one
    rotation step over the rule's "linear": they reach the optimum on the three real files
    (f/f* 1.0000, the issue's target <= 1.01) with ATE against the optimum 10-270x below
    LAGO's, and on every generated graph (worst 1.0001), for one n x n Laplacian, one
    Gauss-Newton and one 2n x 2n position factorization more (another n x n Laplacian one
    when the translation information is isotropic, as in city10000 and the generated
    families); the budget is the rule's, the deviation is reported. Set
    `gauss_newton_steps=2` for the optimum to 1e-5 m, or `position_refinement=linear`
    (with `heading_solve=false`) to keep the budget strictly.

    The earlier preset (L = 30, the paper's scalar variance) was metres off on manhattan.g2o
    (1.14 m against 0.005 m with L >= 100 and propagated variances); the `knobs` experiment
    explains why (near-coincident loop closures with near-singular translation information) and
    reproduces it on the `resimulate:manhattan` family.
    """
    return LinearConfig(
        axis_length=300.0,
        equation_form="division_free",
        edge_variance="propagated",
        position_refinement="gauss-newton",
        gauss_newton_steps=1,
        gauss_newton_update="rotation",
        final_position_solve=True,
        heading_solve=True,
    )


PRESETS = {"paper": paper_preset, "best": best_preset}


@functools.lru_cache(maxsize=64)
def preset_name(config: LinearConfig) -> str:
    """"paper" or "best" when `config` equals that preset (the anchor and solver aside),
    else "custom"."""
    c = dataclasses.replace(config, anchor=None, solver="auto")
    for name, factory in PRESETS.items():
        if dataclasses.replace(factory(), anchor=None, solver="auto") == c:
            return name
    return "custom"
