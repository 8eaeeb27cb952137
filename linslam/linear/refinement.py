"""Step 6 of the linear back-end: the configured refinement after the paper's method (BEYOND THE
PAPER; `position_refinement`, `gauss_newton_*`, `final_position_solve`).

With `heading_solve` the recovered rotations are first re-estimated from the rotation
measurements alone, in their basin (`linslam.linear.headings`). "linear": the positions given
the recovered rotations (`gauss_newton.position_system`), the exact
minimiser of GTSAM's objective over the positions with the rotations held. "gauss-newton":
then `gauss_newton_steps` Gauss-Newton steps of the full SE(2) problem, each solved by a
factorization ("direct"), by preconditioned conjugate gradients ("pcg") or, after a factored
first step, by conjugate gradients preconditioned with that factor ("reuse";
`linslam.linear.truncated`), and applied to the poses ("pose") or to the headings alone with
the positions solved exactly at them ("rotation", `gauss_newton.gauss_newton_step`); then, with
`final_position_solve` after "pose" steps, the positions once more given the final
rotations. Holding the rotations, the position solve is exact, so that last solve
never raises the objective (it is kept only when it lowers it, which guards against rounding).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from linslam import se2
from linslam.graph import PoseGraph
from linslam.linear.config import LinearConfig
from linslam.linear.gauss_newton import (
    EdgeSystem,
    gauss_newton_step,
    gauss_newton_system,
    objective,
    poses_at_headings,
)
from linslam.linear.headings import heading_solve
from linslam.linear.laplacian import translation_laplacian
from linslam.linear.truncated import (
    PcgStep,
    factor_preconditioner,
    laplacian_preconditioner,
    pcg_delta,
)
from linslam.types import ComplexArray, FloatArray

if TYPE_CHECKING:
    from collections.abc import Callable

    from linslam.linear.gps import PositionRows


@dataclass(frozen=True)
class Refined:
    """What the refinement returns."""

    poses: FloatArray
    """The refined poses (n, 3), in the frame of the virtual solution."""
    cost: float | None
    """GTSAM's objective at `poses` (edges only) when a step computed it, else None."""
    iterations: int
    """Gauss-Newton steps taken."""
    message: str
    """A summary for the estimate's message ("" without Gauss-Newton steps)."""
    diagnostics: dict[str, Any] = field(default_factory=dict)
    """gn_* entries (costs, step lengths, CG iterations and residuals) and final_position_*."""


def refine_estimate(
    graph: PoseGraph,
    config: LinearConfig,
    theta: FloatArray,
    positions: ComplexArray,
    anchor: int,
    fixed_anchor: int | None,
    rows: PositionRows | None,
) -> Refined:
    """Run `config`'s refinement from the rotations `theta` and the virtual positions."""
    solver, ordering = config.solver_options.solver, config.solver_options.ordering
    if config.refine.position_refinement == "none":
        return Refined(se2.from_heading(positions, theta), None, 0, "")
    if config.refine.heading_solve:
        theta = heading_solve(graph, theta, anchor, solver, ordering)
    poses, position_factor = poses_at_headings(
        graph, theta, fixed_anchor, positions[anchor], solver, rows, ordering
    )
    if config.refine.position_refinement != "gauss-newton":
        return Refined(poses, None, 0, "")

    cg_steps: list[PcgStep] = []
    delta_at = step_solver(graph, config, fixed_anchor, rows, position_factor, cg_steps)
    del position_factor  # (kept by `delta_at` when it preconditions with it) the memory of an
    # unused factor serves the Gauss-Newton system's
    alphas: list[float] = []
    before: float | None = None
    after: float | None = None
    rotation = config.refine.gauss_newton_update == "rotation"
    for _ in range(config.refine.gauss_newton_steps):
        poses, cost_in, after, alpha = gauss_newton_step(
            graph, poses, fixed_anchor, solver, extra=rows,
            ordering=ordering, cost_before=after, delta_at=delta_at,
            update=config.refine.gauss_newton_update,
            anchor_position=complex(poses[anchor, 0], poses[anchor, 1]),
        )
        before = cost_in if before is None else before
        alphas.append(alpha)
        if alpha == 0:  # no step lowered the cost: the next would start from the same point
            break
    assert before is not None and after is not None
    diagnostics: dict[str, Any] = dict(
        gn_cost_before=before, gn_cost_after=after, gn_accepted=alphas[0] > 0, gn_step=alphas[0],
        gn_steps=alphas,
    )
    if cg_steps:
        diagnostics.update(
            gn_cg_iterations=[step.iterations for step in cg_steps],
            gn_cg_residuals=[step.relative_residual for step in cg_steps],
        )
    steps = ", ".join(f"x{a:g}" for a in alphas)
    message = f"Gauss-Newton steps {steps}" if alphas[0] > 0 else "Gauss-Newton step rejected"
    message += f" (cost {before:.6g} -> {after:.6g})"
    if rotation:  # the positions are already the exact solve at the final headings
        if alphas[0] > 0:
            message += "; positions solved at the step's headings"
    elif config.refine.final_position_solve:
        candidate, _ = poses_at_headings(
            graph, poses[:, 2], fixed_anchor, complex(poses[anchor, 0], poses[anchor, 1]),
            solver, rows, ordering,
        )
        final_cost = objective(graph, candidate, rows)
        kept = final_cost < after
        diagnostics.update(final_position_cost=final_cost, final_position_kept=kept)
        if kept:
            poses, after = candidate, final_cost
            message += f"; positions re-solved (cost -> {final_cost:.6g})"
    return Refined(poses, after if rows is None else None, len(alphas), message, diagnostics)


def step_solver(
    graph: PoseGraph,
    config: LinearConfig,
    fixed_anchor: int | None,
    rows: PositionRows | None,
    position_factor: EdgeSystem | None,
    record: list[PcgStep],
) -> Callable[[FloatArray], FloatArray] | None:
    """The Gauss-Newton step of `config.refine.gauss_newton_solver` as a function of the poses
    (None: the exact, factored step); truncated steps are appended to `record`."""
    solver, ordering = config.solver_options.solver, config.solver_options.ordering
    iterations = config.refine.gauss_newton_cg_iterations
    if config.refine.gauss_newton_solver == "reuse":
        first: list[EdgeSystem] = []

        def reuse(T: FloatArray) -> FloatArray:
            if not first:
                first.append(gauss_newton_system(
                    graph, T, fixed_anchor, solver, rows, ordering
                ))
                return np.asarray(first[0].step()).reshape(-1, 3)
            step = pcg_delta(graph, T, fixed_anchor, first[0], iterations, solver, rows,
                             ordering)
            record.append(step)
            return step.delta

        return reuse
    if config.refine.gauss_newton_solver != "pcg":
        return None
    if rows is None and fixed_anchor is not None:
        precondition = laplacian_preconditioner(
            translation_laplacian(graph, fixed_anchor, solver, ordering)
        )
    else:  # GPS rows: the position solve's own factor holds them
        assert position_factor is not None  # with rows the 2n system is always factored
        precondition = factor_preconditioner(position_factor)

    def pcg(T: FloatArray) -> FloatArray:
        step = pcg_delta(graph, T, fixed_anchor, precondition, iterations, solver, rows,
                         ordering)
        record.append(step)
        return step.delta

    return pcg
