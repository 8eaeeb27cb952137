"""`Estimate`: what every back-end returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from linslam.types import FloatArray


@dataclass(frozen=True, eq=False)
class Estimate:
    """A back-end's result on one graph.

    Timings use `time.perf_counter` seconds. `setup_s` is the Python-side construction of the
    problem (for GTSAM: building the factor graph and values), `solve_s` the optimisation itself;
    back-ends with phases of their own add them to `phases` (the linear method: build, factorize,
    solve, scale, rotations, refinement).
    """

    poses: FloatArray
    """Estimated poses (x, y, theta), shape (n, 3), in the graph's pose order."""
    method: str
    """Registered name of the back-end that produced it."""
    config: dict[str, Any]
    """The resolved configuration (field name -> JSON-serialisable value)."""
    setup_s: float = 0.0
    """Seconds spent building the problem before the solve."""
    solve_s: float = 0.0
    """Seconds spent in the solve proper."""
    phases: dict[str, float] = field(default_factory=dict)
    """Seconds per named phase of the back-end (a finer breakdown of setup and solve)."""
    iterations: int = 0
    """Iterations of the optimiser (0 for a direct method, steps for the EKF)."""
    cost: float | None = None
    """The back-end's own final objective, when its solve computes one: GTSAM's optimisers'
    graph.error, the linear back-end's Gauss-Newton refinement's edge cost. None for direct
    methods (LAGO, FAST-Sync, the EKF, the linear back-end without Gauss-Newton), which never
    evaluate it: the harness scores every estimate itself (`linslam.cost.graph_cost`), outside
    the back-end's timing."""
    cost_history: tuple[float, ...] = ()
    """Objective after each iteration (the first entry is the initial objective)."""
    status: str = "ok"
    """"converged", "max_iterations", "ok" (direct methods), or "failed"."""
    message: str = ""
    """Human-readable detail on the status."""
    diagnostics: dict[str, Any] = field(default_factory=dict)
    """Back-end specific diagnostics (arrays allowed); not written to JSON unless scalar/list."""

    @property
    def total_s(self) -> float:
        return self.setup_s + self.solve_s
