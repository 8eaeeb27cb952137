"""Registers the GTSAM-based back-ends with `linslam.methods` (imported by the registry).

- `gtsam-lm`: Levenberg-Marquardt from the spanning-tree guess (`LMConfig`)
- `gtsam-gn`: Gauss-Newton (`GaussNewtonConfig`)
- `gtsam-dogleg`: Powell's Dogleg (`DoglegConfig`)
- `gtsam-gnc`: GNC around LM, loss TLS (default) or GM (`GncConfig`)
- `gtsam-lm-huber`: LM with a Huber kernel, k = 1.345 (`HuberLMConfig`)
- `gtsam-lm-cauchy`: LM with a Cauchy kernel, k = 2.3849 (`CauchyLMConfig`)
- `lago`: GTSAM's LAGO with diagonalised noise (`LagoConfig`)
- `lago+lm`: LM from LAGO's estimate (`LMConfig(initial="lago")`)
- `fastsync`: GTSAM's FAST-Sync chordal initialiser, isotropic noise (`FastSyncConfig`)
- `linear+lm`: LM from the linear back-end's estimate (`LMConfig(initial="linear")`)

The Python API (`baselines.gtsam_optim.solve_lm(graph, config, initial)` and friends) takes an
initial guess as poses or an `Estimate`; through the registry the guess comes from
`config.initial`.
"""

from __future__ import annotations

from typing import Any

from baselines.fastsync import FastSyncConfig, solve_fastsync
from baselines.gtsam_gnc import GncConfig, solve_gnc
from baselines.gtsam_optim import (
    CauchyLMConfig,
    DoglegConfig,
    GaussNewtonConfig,
    HuberLMConfig,
    LMConfig,
    solve_dogleg,
    solve_gn,
    solve_lm,
    solve_lm_cauchy,
    solve_lm_huber,
)
from baselines.lago import LagoConfig, solve_lago
from linslam.estimate import Estimate
from linslam.graph import PoseGraph
from linslam.methods import register


def _lm(graph: PoseGraph, config: Any) -> Estimate:
    return solve_lm(graph, config, method="gtsam-lm")


def _lago_lm(graph: PoseGraph, config: Any) -> Estimate:
    return solve_lm(graph, config, method="lago+lm")


def _linear_lm(graph: PoseGraph, config: Any) -> Estimate:
    return solve_lm(graph, config, method="linear+lm")


def _gn(graph: PoseGraph, config: Any) -> Estimate:
    return solve_gn(graph, config)


def _dogleg(graph: PoseGraph, config: Any) -> Estimate:
    return solve_dogleg(graph, config)


def _gnc(graph: PoseGraph, config: Any) -> Estimate:
    return solve_gnc(graph, config)


def _huber(graph: PoseGraph, config: Any) -> Estimate:
    return solve_lm_huber(graph, config)


def _cauchy(graph: PoseGraph, config: Any) -> Estimate:
    return solve_lm_cauchy(graph, config)


def _lago(graph: PoseGraph, config: Any) -> Estimate:
    return solve_lago(graph, config)


def _fastsync(graph: PoseGraph, config: Any) -> Estimate:
    return solve_fastsync(graph, config)


register(
    "gtsam-lm",
    _lm,
    LMConfig,
    "GTSAM Levenberg-Marquardt, full information, from the spanning-tree guess",
)
register("gtsam-gn", _gn, GaussNewtonConfig, "GTSAM Gauss-Newton, full information")
register("gtsam-dogleg", _dogleg, DoglegConfig, "GTSAM Powell's Dogleg, full information")
register(
    "gtsam-gnc",
    _gnc,
    GncConfig,
    "GTSAM graduated non-convexity around LM (loss TLS or GM), outlier weights in diagnostics",
)
register("gtsam-lm-huber", _huber, HuberLMConfig, "GTSAM LM with a Huber kernel on every edge")
register("gtsam-lm-cauchy", _cauchy, CauchyLMConfig, "GTSAM LM with a Cauchy kernel on every edge")
register(
    "lago",
    _lago,
    LagoConfig,
    "GTSAM LAGO (linear orientations, then positions), covariances diagonalised",
)
register(
    "lago+lm",
    _lago_lm,
    lambda: LMConfig(initial="lago"),
    "GTSAM LM from LAGO's estimate",
)
register(
    "fastsync",
    _fastsync,
    FastSyncConfig,
    "GTSAM FAST-Sync chordal relaxation, isotropic noise per edge",
)
register(
    "linear+lm",
    _linear_lm,
    lambda: LMConfig(initial="linear"),
    "GTSAM LM from the linear back-end's estimate",
)
