"""The linear virtual-coordinate back-end (Wu, "A linear SLAM backend optimization algorithm
based on virtual coordinate system in 2D space").

The pipeline, one module per step:

- `equations`: Procedures 1-4, every edge as two complex linear equations on virtual points;
- `variance`: the equation weights Sigma_1 from each edge's information matrix;
- `sparse_solve`: the weighted least-squares solve (CHOLMOD or SciPy) with the gauge fixed;
- `scale`: Procedure 7, the map scale rho from the quartic J(rho);
- `rotations`: Procedure 9, each frame's rotation by point-set registration;
- `refinement` (the sequence), `gauss_newton`, `headings`, `truncated`: the optional
  refinements that go beyond the paper;
- `factor_cache`: the CHOLMOD handle and the caches the solvers share;
- `config`: `LinearConfig`, its option groups and the presets;
- `backend`: `solve_linear(graph, config)` and the registered methods `linear`,
  `linear-paper` and `linear-best`.
"""

from linslam.linear.backend import finish_linear, solve_linear, solve_virtual
from linslam.linear.config import LinearConfig, best_preset, paper_preset
from linslam.linear.equations import count_coincident

__all__ = [
    "LinearConfig",
    "best_preset",
    "count_coincident",
    "finish_linear",
    "paper_preset",
    "solve_linear",
    "solve_virtual",
]
