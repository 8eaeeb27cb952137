"""Re-simulation of a real graph: its optimum as ground truth, fresh noise on its own edge set.

Experiments get the real topology (which poses are joined, the real information matrices) with
a known truth. The truth is the best-known maximum-likelihood optimum of the real graph
(`linslam.optimum.best_known_optimum`: GTSAM LM to tight tolerances from several starts, the
lowest cost wins, cached on disk) unless the caller passes it. Each edge's new error is drawn
with covariance `inverse(information)` of that edge (`datasets.noise.draw_with_scale`), so the
graph's own information is exactly the information of the new noise; with Student-t noise the
information is rescaled by (dof - 2) / dof to match (see `datasets.noise`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from datasets.assemble import FloatArray, streams
from datasets.noise import draw_with_scale, information_for, perturb
from linslam import se2
from linslam.errors import InputError
from linslam.graph import PoseGraph

_OPTIMA: dict[str, FloatArray] = {}


def reference_optimum(graph: PoseGraph) -> FloatArray:
    """The graph's best-known optimum (n, 3) (`linslam.optimum.best_known_optimum`, read from
    the user's cache folder when it holds it; kept for the process's lifetime)."""
    from linslam.optimum import best_known_optimum, graph_hash

    key = graph_hash(graph)
    if key not in _OPTIMA:
        _OPTIMA[key] = best_known_optimum(graph).poses.copy()
    return _OPTIMA[key].copy()


def resimulate(
    graph: PoseGraph,
    seed: int,
    optimum: ArrayLike | None = None,
    n: int | None = None,
    dof: float | None = None,
) -> PoseGraph:
    """The graph with truth = its optimum and measurements redrawn with its own information.

    `n` keeps only the first n poses and the edges among them (the odometry chain keeps it
    connected); `dof` draws Student-t errors instead of Gaussian ones.
    """
    truth = reference_optimum(graph) if optimum is None else np.asarray(optimum, np.float64)
    if truth.shape != (graph.n_poses, 3):
        raise InputError(
            f"resimulate: optimum has shape {truth.shape}, expected ({graph.n_poses}, 3)"
        )
    if n is not None and n < graph.n_poses:
        if n < 2:
            raise InputError(f"resimulate: n must be >= 2, got {n}")
        keep = (graph.i < n) & (graph.j < n)
        graph = graph.with_edges(keep).replace(
            n_poses=n,
            vertex_ids=None if graph.vertex_ids is None else graph.vertex_ids[:n],
            initial=None if graph.initial is None else graph.initial[:n],
            fixed=None if graph.fixed is None else graph.fixed[graph.fixed < n],
            gps=None,
        )
        truth = truth[:n]
        if graph.components()[0] > 1:
            raise InputError(f"resimulate: the first {n} poses of {graph.name} are not connected")
    (rng_noise,) = streams(seed, 1)
    covariance = np.linalg.inv(graph.information)
    covariance = 0.5 * (covariance + np.swapaxes(covariance, 1, 2))
    e = draw_with_scale(rng_noise, covariance, dof)
    T_i_j = se2.between(truth[graph.i], truth[graph.j])
    return graph.replace(
        measurement=perturb(T_i_j, e),
        information=information_for(covariance, dof) if dof is not None else graph.information,
        truth=truth.copy(),
        kind=graph.kinds(),
        initial=None,
        gps=None,
        name=f"resimulate:{graph.name}(seed={seed})",
    )


def resimulate_dataset(
    name: str,
    seed: int,
    n: int | None = None,
    dof: float | None = None,
    data_dir: str | Path | None = None,
    optimum: ArrayLike | None = None,
) -> PoseGraph:
    """`resimulate:NAME`: re-simulate the registry's data set NAME read from the data directory."""
    from datasets.registry import load

    graph = load(name, data_dir)
    out = resimulate(graph, seed, optimum=optimum, n=n, dof=dof)
    return out.replace(name=f"resimulate:{name}(seed={seed})")
