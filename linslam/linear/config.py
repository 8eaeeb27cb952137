"""`LinearConfig`: the linear back-end's core knobs and its option groups, and two presets.

The core knobs shape the virtual-point equations; the stages after them are option groups in
the jaxls manner: `refine` (`RefineOptions`, off with `position_refinement="none"`), `gps`
(`GpsOptions`, off with `gps_mode="none"`) and `solver_options` (`SolverOptions`). Every knob
keeps its flat `--set` key (`FLAT_KEYS`): `LinearConfig(gauss_newton_steps=2)` and
`dataclasses.replace(config, solver="scipy")` land the key in its group, and the resolved
config (`linslam.config.to_dict`) lists the flat keys in their historical order.

`paper_preset()` is the paper's method as written; `best_preset()` the combination a grid over
generated and real graphs found most accurate near a time budget. The measurements behind it
are recorded in experiments/evidence/linear_best_evidence.md, not here.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

from linslam.config import check_fields, field_types

EquationForm = Literal["paper", "division_free"]
EdgeVariance = Literal["paper", "unit", "translation", "propagated"]
ScaleTerms = Literal["J1+J2", "J1", "J2", "none"]
RotationMethod = Literal["svd", "direct"]
PositionRefinement = Literal["none", "linear", "gauss-newton"]
AnchorChoice = Literal["graph", "center"]
GaussNewtonSolver = Literal["direct", "pcg", "reuse"]
GaussNewtonUpdate = Literal["pose", "rotation"]
SolverName = Literal["auto", "cholmod", "scipy"]
OrderingName = Literal[
    "auto", "amd", "metis", "nesdis", "colamd", "natural", "cheapest"
]
GpsMode = Literal["triangles", "absolute", "both", "none"]
GpsWeighting = Literal["paper", "per-fix"]
GpsProjection = Literal["local", "utm"]


MAX_AXIS_LENGTH = 1e12
"""Largest axis_length accepted. The equations carry a translation t only within the rounding
of z = t + L r (about 1e-16 L), so at L = 1e12 translations below 1e-4 units are already
lost, and far larger L overflow (L^2 in the scale polynomial)."""


def _check_choice(name: str, value: object, options: Any) -> None:
    if value not in get_args(options):
        raise ValueError(f"{name} must be one of {', '.join(get_args(options))}, got {value!r}")


@dataclass(frozen=True)
class RefineOptions:
    """Step 6, after the paper's method (beyond the paper; `linslam.linear.refinement`)."""

    position_refinement: PositionRefinement = "none"
    """"linear": a second sparse solve for the positions given the recovered rotations, exact
    for GTSAM's objective with the rotations held; "gauss-newton": then Gauss-Newton steps of
    the full SE(2) problem; "none": the stage is off (positions from the virtual points)."""

    heading_solve: bool = False
    """Before the position solve, replace the headings by the exact minimiser of the rotation
    measurements' part of the objective in their basin (`linslam.linear.headings`)."""

    gauss_newton_steps: int = 1
    """With "gauss-newton": how many steps follow the position solve, each relinearised,
    refactored and halved (at most 10 times) until it lowers the objective."""

    final_position_solve: bool = False
    """With "gauss-newton" and "pose" steps: solve the positions once more at the final
    rotations (exact, so it never raises the objective)."""

    gauss_newton_update: GaussNewtonUpdate = "pose"
    """"pose": the SE(2) step applied to every pose; "rotation": only its heading increments,
    with the positions solved exactly at the new headings."""

    gauss_newton_solver: GaussNewtonSolver = "direct"
    """How each step's 3n x 3n system is solved: "direct" (factored), "pcg" (truncated
    preconditioned CG, `linslam.linear.truncated`), "reuse" (first step factored, then CG)."""

    gauss_newton_cg_iterations: int = 10
    """With "pcg" or "reuse": the CG iterations per Gauss-Newton step."""

    local_anchor_hops: int | None = None
    """With the heading solve: the radius, in hops, within which an anchored solution is
    trusted. When some node is farther than this from the anchor, the headings are also solved
    from local anchors (cells within this many hops of their own seeds, each solved anchored at
    its seed, then aligned; `linslam.linear.partition`) and the refinement starts from them:
    `solve_linear` then skips the global virtual-point solve (beyond the radius its rotations
    are the ones the local anchors replace, and its factorization is the method's largest),
    unless GPS fixes or extra equations need it. Given an already solved stage
    (`finish_linear`) the heading solve runs from both estimates and keeps the one whose
    basin's minimiser has the lower rotation cost. None: off (the graph is never cut)."""

    def __post_init__(self) -> None:
        if self.local_anchor_hops is not None and not (
                isinstance(self.local_anchor_hops, int) and self.local_anchor_hops >= 1):
            raise ValueError(f"local_anchor_hops must be an integer >= 1 or None, got "
                             f"{self.local_anchor_hops!r}")
        if not (isinstance(self.gauss_newton_steps, int) and self.gauss_newton_steps >= 1):
            raise ValueError(f"gauss_newton_steps must be an integer >= 1, got "
                             f"{self.gauss_newton_steps!r}")
        if not (isinstance(self.gauss_newton_cg_iterations, int)
                and self.gauss_newton_cg_iterations >= 1):
            raise ValueError(f"gauss_newton_cg_iterations must be an integer >= 1, got "
                             f"{self.gauss_newton_cg_iterations!r}")
        _check_choice("gauss_newton_solver", self.gauss_newton_solver, GaussNewtonSolver)
        _check_choice("gauss_newton_update", self.gauss_newton_update, GaussNewtonUpdate)

    @property
    def enabled(self) -> bool:
        """False when `position_refinement` is "none"."""
        return self.position_refinement != "none"


@dataclass(frozen=True)
class GpsOptions:
    """How the graph's GPS fixes enter (paper section 4.2; `linslam.linear.gps`)."""

    mode: GpsMode = "triangles"
    """"triangles" (the paper): similarity triangles on node positions, which fix the shape
    only; "absolute": p_g = z_g in the GPS frame, fixing gauge and scale; "both"; "none": off."""

    adjacent: bool = True
    """Add Procedure 5's triangles of consecutive fixes (the paper builds both kinds)."""

    delta_req: int = 100
    """Delta_req of Procedure 6: cross-node triangles wanted (0: none). Triangles sharing
    fixes share errors but are weighted as independent, so many more are not better."""

    f_max: int = 100_000
    """f_max of Procedure 6: the most random triples drawn."""

    p_thres: float = 2.0
    """p_thres of Procedure 6 (> 1): a triangle is kept when its longest side is less than
    p_thres times its shortest (a skinny one defines its shape poorly)."""

    eps_thres: float = 1e-3
    """epsilon_thres of Procedures 5 and 6, metres: closer fixes count as one point and their
    triplet is skipped."""

    weighting: GpsWeighting = "paper"
    """Triangle variance: "paper", Sigma_3 of section 4.3; "per-fix", each fix's sigma
    propagated to first order (beyond the paper)."""

    projection: GpsProjection = "local"
    """Planar frame of the fixes: "local", a transverse Mercator at the first fix; "utm", the
    first fix's UTM zone (the paper's; its scale factor shows in absolute equations)."""

    scale_from_gps: bool = False
    """With "triangles": rho fitted to the fixes' geodesic distances instead of Procedure 7's
    J(rho) (beyond the paper; absolute equations fix the scale themselves)."""

    seed: int = 0
    """Seed of Procedure 6's random draws (the same seed gives the same triangles)."""

    def __post_init__(self) -> None:
        if self.delta_req < 0 or self.f_max < 0:
            raise ValueError(f"delta_req and f_max must be >= 0, got {self.delta_req}, "
                             f"{self.f_max}")
        if not self.p_thres > 1:
            raise ValueError(f"p_thres must be > 1, got {self.p_thres!r}")
        if not self.eps_thres >= 0:
            raise ValueError(f"gps_eps_thres must be >= 0, got {self.eps_thres!r}")
        _check_choice("gps_mode", self.mode, GpsMode)
        _check_choice("gps_weighting", self.weighting, GpsWeighting)
        _check_choice("gps_projection", self.projection, GpsProjection)

    @property
    def enabled(self) -> bool:
        """False when `mode` is "none" (the fixes are ignored)."""
        return self.mode != "none"


@dataclass(frozen=True)
class SolverOptions:
    """Sparse linear algebra shared by every linear system of the back-end."""

    solver: SolverName = "auto"
    """"cholmod" (scikit-sparse, complex Hermitian factored directly), "scipy" (SuperLU), or
    "auto" (CHOLMOD when importable)."""

    ordering: OrderingName = "auto"
    """CHOLMOD's fill-reducing node ordering, shared by every system ("auto": AMD up to 50,000
    poses, METIS beyond; "cheapest": the fewer-flops of AMD and NESDIS, for sweeps that reuse
    one structure; `linslam.linear.structure.Ordering`). SuperLU uses its own."""

    blas_threads: int | None = None
    """BLAS threads during the solve; None ("auto"): one while every system is factored
    simplicially, the usable cores when one is large enough for the supernodal factorization's
    dense blocks, at most the BLAS threads in force when the solve starts (a caller's limit
    holds; `linslam.linear.threads`). Set for the solve; reported as
    `diagnostics["blas_threads"]`."""

    def __post_init__(self) -> None:
        if self.blas_threads is not None and not (
                isinstance(self.blas_threads, int) and self.blas_threads >= 1):
            raise ValueError(f"blas_threads must be an integer >= 1 or None, got "
                             f"{self.blas_threads!r}")


_REFINE_OFF = RefineOptions()
_GPS_OFF = GpsOptions(mode="none")

#: flat `--set` key -> (group attribute, or None for a core knob; field), in `to_dict` order
FLAT_KEYS: dict[str, tuple[str | None, str]] = {
    "axis_length": (None, "axis_length"),
    "equation_form": (None, "equation_form"),
    "edge_variance": (None, "edge_variance"),
    "scale_terms": (None, "scale_terms"),
    "rotation": (None, "rotation"),
    **{name: ("refine", name) for name in (
        "position_refinement", "heading_solve", "gauss_newton_steps", "final_position_solve",
        "gauss_newton_update", "gauss_newton_solver", "gauss_newton_cg_iterations",
        "local_anchor_hops")},
    "eps_thres": (None, "eps_thres"),
    "solver": ("solver_options", "solver"),
    "ordering": ("solver_options", "ordering"),
    "blas_threads": ("solver_options", "blas_threads"),
    "anchor": (None, "anchor"),
    "anchor_choice": (None, "anchor_choice"),
    "gps_mode": ("gps", "mode"),
    "gps_adjacent": ("gps", "adjacent"),
    "delta_req": ("gps", "delta_req"),
    "f_max": ("gps", "f_max"),
    "p_thres": ("gps", "p_thres"),
    "gps_eps_thres": ("gps", "eps_thres"),
    "gps_weighting": ("gps", "weighting"),
    "gps_projection": ("gps", "projection"),
    "scale_from_gps": ("gps", "scale_from_gps"),
    "gps_seed": ("gps", "seed"),
}

_GROUP_TYPES: dict[str, type] = {
    "refine": RefineOptions, "gps": GpsOptions, "solver_options": SolverOptions,
}
_UNSET: Any = object()


@dataclass(frozen=True, init=False)
class LinearConfig:
    """Configuration of the linear virtual-coordinate back-end (defaults: the paper's method).

    Core knobs, then the option groups; a disabled group keeps its other fields, so a resolved
    config shows every knob as it was set."""

    axis_length: float = 1.0
    """L, the distance of the virtual points from node i along its axes (the paper: 1). A
    rotation error dtheta moves j_x by L dtheta, a translation error dt by dt, so L sets how
    much the equations weigh rotations."""

    equation_form: EquationForm = "paper"
    """"paper": p_iy - p_k = w (p_ix - p_k), w a complex ratio, with the paper's degenerate
    cases; "division_free": the same times (z_ix - z_k), which has none (beyond the paper)."""

    edge_variance: EdgeVariance = "paper"
    """Each equation's variance from the edge's covariance: "paper" (mean of its diagonal),
    "unit", "translation", or "propagated" (first order, `linslam.linear.variance`)."""

    scale_terms: ScaleTerms = "J1+J2"
    """Terms of Procedure 7's J(rho) that fix the scale (the paper: both); "none" keeps rho = 1,
    the control against which J's scale recovery is measured."""

    rotation: RotationMethod = "svd"
    """"svd": Procedure 9's registration of neighbours and virtual points; "direct":
    arg(p_ix - p_i)."""

    eps_thres: float = 1e-9
    """epsilon_thres of Procedures 2-3, in the measurement's length unit: closer virtual points
    count as coincident (far above rounding, far below any physical separation)."""

    anchor: int | None = None
    """Pose whose frame fixes the gauge (p_a = 0, p_ax = L rho, p_ay = i L rho); None: the pose
    `anchor_choice` names. Given, the estimate is returned in its frame."""

    anchor_choice: AnchorChoice = "graph"
    """With `anchor` None: "graph", the graph's anchor; "center", the pose in the middle of the
    graph in hops, which halves the longest distance to the anchor (beyond the paper)."""

    refine: RefineOptions = field(default_factory=RefineOptions)
    """Step 6, the refinement after the paper's method (`enabled` False: off)."""

    solver_options: SolverOptions = field(default_factory=SolverOptions)
    """The sparse solver and ordering."""

    gps: GpsOptions = field(default_factory=GpsOptions)
    """The GPS equations (`enabled` False: the fixes are ignored)."""

    def __init__(
        self,
        *,
        axis_length: float = 1.0,
        equation_form: EquationForm = "paper",
        edge_variance: EdgeVariance = "paper",
        scale_terms: ScaleTerms = "J1+J2",
        rotation: RotationMethod = "svd",
        eps_thres: float = 1e-9,
        anchor: int | None = None,
        anchor_choice: AnchorChoice = "graph",
        refine: RefineOptions | None = _UNSET,
        solver_options: SolverOptions = _UNSET,
        gps: GpsOptions | None = _UNSET,
        **flat: Any,
    ) -> None:
        groups: dict[str, Any] = {
            "refine": RefineOptions() if refine is _UNSET else refine or _REFINE_OFF,
            "solver_options": SolverOptions() if solver_options is _UNSET else solver_options,
            "gps": GpsOptions() if gps is _UNSET else gps or _GPS_OFF,
        }
        changes: dict[str, dict[str, Any]] = {}
        for key, value in flat.items():
            group, name = FLAT_KEYS.get(key, (None, key))
            if group is None:  # core knobs are named arguments: this key is unknown
                raise TypeError(f"LinearConfig got an unexpected keyword argument {key!r}")
            changes.setdefault(group, {})[name] = value
        for group, fields in changes.items():
            groups[group] = dataclasses.replace(groups[group], **fields)
        core = dict(axis_length=axis_length, equation_form=equation_form,
                    edge_variance=edge_variance, scale_terms=scale_terms, rotation=rotation,
                    eps_thres=eps_thres, anchor=anchor, anchor_choice=anchor_choice)
        for name, value in {**core, **groups}.items():
            object.__setattr__(self, name, value)
        self.__post_init__()

    def __post_init__(self) -> None:
        check_fields(self, positive=("axis_length",), non_negative=("eps_thres",))
        if self.axis_length > MAX_AXIS_LENGTH:
            raise ValueError(
                f"axis_length must be at most {MAX_AXIS_LENGTH:g}, got {self.axis_length!r}"
            )
        if self.anchor is not None and self.anchor < 0:
            raise ValueError(f"anchor must be a pose index >= 0, got {self.anchor!r}")

    @property
    def refinement(self) -> RefineOptions | None:
        """The refinement stage, None when it is off."""
        return self.refine if self.refine.enabled else None

    @property
    def gps_options(self) -> GpsOptions | None:
        """The GPS stage, None when it is off."""
        return self.gps if self.gps.enabled else None

    @classmethod
    def flat_field_types(cls) -> dict[str, Any]:
        """Every flat `--set` key and its type, in `to_dict` order."""
        return _flat_types()

    def flat_items(self) -> Iterator[tuple[str, Any]]:
        """(flat key, value) in `to_dict` order."""
        for key, (group, name) in FLAT_KEYS.items():
            yield key, getattr(self if group is None else getattr(self, group), name)

    def flat_value(self, key: str) -> Any:
        """The value of one flat key."""
        group, name = FLAT_KEYS[key]
        return getattr(self if group is None else getattr(self, group), name)


@functools.cache
def _flat_types() -> dict[str, Any]:
    core = {k: v for k, v in field_types(LinearConfig).items() if k not in _GROUP_TYPES}
    return {
        key: core[name] if group is None else field_types(_GROUP_TYPES[group])[name]
        for key, (group, name) in FLAT_KEYS.items()
    }


#: the flat keys a `VirtualStage` (steps 1-3) depends on: the core equation knobs, the
#: solver options and the GPS group (but its scale_from_gps, which step 4 reads)
STAGE_FIELDS = tuple(
    key for key, (group, _) in FLAT_KEYS.items()
    if (group is None and key not in ("scale_terms", "rotation"))
    or (group in ("gps", "solver_options") and key != "scale_from_gps")
)


def paper_preset() -> LinearConfig:
    """The paper's method as written: paper equations, L = 1, one scalar variance per edge,
    J1 + J2 scale, Procedure 9 rotations, no refinement."""
    return LinearConfig()


def best_preset() -> LinearConfig:
    """The most accurate combination of knobs near a time budget (beyond the paper): L = 300,
    division-free equations, propagated variances, the heading solve (with local anchors on
    graphs that reach beyond their radius from the anchor), the position solve and one
    Gauss-Newton rotation step. Its evidence: experiments/evidence/linear_best_evidence.md,
    and for the local anchors experiments/evidence/local_anchors_evidence.md."""
    return LinearConfig(
        axis_length=300.0,
        equation_form="division_free",
        edge_variance="propagated",
        position_refinement="gauss-newton",
        gauss_newton_steps=1,
        gauss_newton_update="rotation",
        final_position_solve=True,
        heading_solve=True,
        local_anchor_hops=150,
    )


PRESETS = {"paper": paper_preset, "best": best_preset}


@functools.lru_cache(maxsize=64)
def preset_name(config: LinearConfig) -> str:
    """"paper" or "best" when `config` equals that preset (the anchor and solver aside),
    else "custom". A config paired with outlier knobs (`linslam.methods.WithRemoval`) names a
    preset only when those knobs are the defaults."""
    removal = getattr(config, "removal", None)
    if removal is not None:
        if removal != type(removal)():
            return "custom"
        config = config.backend  # type: ignore[attr-defined]
    def neutral(c: LinearConfig) -> LinearConfig:
        auto = dataclasses.replace(c.solver_options, solver="auto")
        return dataclasses.replace(c, anchor=None, solver_options=auto)

    c = neutral(config)
    for name, factory in PRESETS.items():
        if neutral(factory()) == c:
            return name
    return "custom"
