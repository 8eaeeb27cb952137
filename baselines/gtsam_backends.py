"""Registers the GTSAM-based back-ends with `linslam.methods` (imported by the registry).

- `gtsam-lm`: Levenberg-Marquardt from the spanning-tree guess (`LMConfig`)
- `gtsam-gn`: Gauss-Newton (`GaussNewtonConfig`)
- `gtsam-dogleg`: Powell's Dogleg (`DoglegConfig`)
- `gtsam-gnc`: GNC around LM, loss TLS (default) or GM, odometry known inliers (`GncConfig`)
- `gtsam-lm-huber`: LM with a Huber kernel, k = 1.345 (`HuberLMConfig`)
- `gtsam-lm-cauchy`: LM with a Cauchy kernel, k = 2.3849 (`CauchyLMConfig`)
- `gtsam-lm-dcs`: LM with Dynamic Covariance Scaling, phi = 10 (`DcsLMConfig`)

Every LM-based method is registered with the outlier-removal phase (`--set
outlier_removal=true` removes outliers by path composition first, `linslam.methods`); every
robust one reports `rejected_edges`.
- `lago`: GTSAM's LAGO with diagonalised noise (`LagoConfig`)
- `lago+lm`: LM from LAGO's estimate (`LMConfig(initial="lago")`)
- `fastsync`: GTSAM's FAST-Sync chordal initialiser, isotropic noise (`FastSyncConfig`)
- `linear+lm`: LM from the linear back-end's estimate (`LMConfig(initial="linear")`)
- `shonan`: GTSAM's certifiable Shonan rotation averaging, then positions by linear least
  squares given the rotations (`ShonanConfig`; refuses graphs above `max_poses`)
- `shonan+lm`: LM from Shonan's estimate (`LMConfig(initial="shonan")`)

Every solve is `solve(graph, config, initial=None)`: the iterative ones start from `initial`
(poses or an `Estimate`) when given, else from `config.initial`; LAGO and FAST-Sync are direct
and raise `InputError` when given one.
"""

from __future__ import annotations

from baselines.fastsync import FastSyncConfig, solve_fastsync
from baselines.gtsam_gnc import GncConfig, solve_gnc
from baselines.gtsam_optim import (
    DoglegConfig,
    GaussNewtonConfig,
    LMConfig,
    solve_dogleg,
    solve_gn,
    solve_lm,
)
from baselines.gtsam_robust import (
    CauchyLMConfig,
    DcsLMConfig,
    HuberLMConfig,
    solve_lm_cauchy,
    solve_lm_dcs,
    solve_lm_huber,
)
from baselines.lago import LagoConfig, solve_lago
from baselines.shonan import ShonanConfig, solve_shonan
from linslam.methods import named, register

register(
    "gtsam-lm",
    named(solve_lm, "gtsam-lm"),
    LMConfig,
    "GTSAM Levenberg-Marquardt, full information, from the spanning-tree guess",
    removal=True,
)
register("gtsam-gn", solve_gn, GaussNewtonConfig, "GTSAM Gauss-Newton, full information")
register("gtsam-dogleg", solve_dogleg, DoglegConfig, "GTSAM Powell's Dogleg, full information")
register(
    "gtsam-gnc",
    solve_gnc,
    GncConfig,
    "GTSAM graduated non-convexity around LM (TLS or GM), odometry as known inliers",
    removal=True,
)
register(
    "gtsam-lm-huber", solve_lm_huber, HuberLMConfig, "GTSAM LM with a Huber kernel on every edge",
    removal=True,
)
register(
    "gtsam-lm-cauchy",
    solve_lm_cauchy,
    CauchyLMConfig,
    "GTSAM LM with a Cauchy kernel on every edge",
    removal=True,
)
register(
    "gtsam-lm-dcs",
    solve_lm_dcs,
    DcsLMConfig,
    "GTSAM LM with Dynamic Covariance Scaling (DCS) on every edge",
    removal=True,
)
register(
    "lago",
    solve_lago,
    LagoConfig,
    "GTSAM LAGO (linear orientations, then positions), covariances diagonalised",
)
register(
    "lago+lm",
    named(solve_lm, "lago+lm"),
    lambda: LMConfig(initial="lago"),
    "GTSAM LM from LAGO's estimate",
    removal=True,
)
register(
    "fastsync",
    solve_fastsync,
    FastSyncConfig,
    "GTSAM FAST-Sync chordal relaxation, isotropic noise per edge",
)
register(
    "linear+lm",
    named(solve_lm, "linear+lm"),
    lambda: LMConfig(initial="linear"),
    "GTSAM LM from the linear back-end's estimate",
    removal=True,
)
register(
    "shonan",
    solve_shonan,
    ShonanConfig,
    "GTSAM Shonan certifiable rotation averaging, then positions given the rotations",
)
register(
    "shonan+lm",
    named(solve_lm, "shonan+lm"),
    lambda: LMConfig(initial="shonan"),
    "GTSAM LM from Shonan's estimate",
    removal=True,
)
