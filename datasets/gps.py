"""GPS synthesis: noisy fixes of the true positions at a lower rate than the keyframes.

The graph's world frame is taken as a local planar frame (x east, y north, metres) anchored at
`origin` (default Hangzhou, 30.27 N 120.15 E) through `linslam.geo.LocalProjection`, the same
transverse Mercator the back-ends use, so projecting the synthesised latitude/longitude back
gives the noisy planar positions to well under a millimetre.

Which poses get a fix: every `every`-th pose, or, with `rate_hz`, the poses nearest in time to
fixes at that rate on a pose timeline (pose k at time k / `keyframe_hz`); a rate at or above
the keyframe rate gives every pose one fix. Each fix is dropped with probability `dropout`;
the rest get a Gaussian error of `sigma_m` per horizontal axis, and with probability
`multipath_prob` an extra multipath offset of `multipath_m` metres in a uniformly random
direction. `sigma_m` of every fix is the nominal sigma: a receiver does not know it suffered
multipath.

Error model (`error`): "white" draws every fix's error independently. "gauss-markov" adds a
time-correlated bias per axis, a first-order Gauss-Markov process with standard deviation
`bias_sigma_m` and time constant `tau_s` on the pose timeline (fix at pose k at time
k / keyframe_hz): b(t2) = e^{-dt/tau} b(t1) + sqrt(1 - e^{-2 dt/tau}) bias_sigma_m w, stationary
from the first fix. Real GPS errors (atmosphere, multipath, ephemeris) are correlated over
tens of seconds to minutes; automotive studies report that GPS helps a pose graph far less than
white-noise simulations suggest for this reason. With it, the sigma_m written for each fix is
the error's marginal standard deviation sqrt(sigma_m^2 + bias_sigma_m^2): per fix as honest as
white noise, only the correlation is unknown to the back-ends.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from linslam.errors import InputError
from linslam.geo import HANGZHOU, LocalProjection
from linslam.graph import GpsFixes, PoseGraph
from linslam.types import BoolArray, FloatArray, IntArray

GpsError = Literal["white", "gauss-markov"]


@dataclass(frozen=True)
class GpsConfig:
    """Parameters of GPS synthesis."""

    every: int | None = 10
    """A fix at every k-th pose (0, k, 2k, ...); ignored when `rate_hz` is set."""
    rate_hz: float | None = None
    """Fix rate in Hz on the pose timeline (pose k at k / keyframe_hz seconds)."""
    keyframe_hz: float = 1.0
    """Rate of the poses (keyframes) in Hz, for `rate_hz`."""
    sigma_m: float = 1.0
    """Standard deviation of the error per horizontal axis (east, north), metres."""
    dropout: float = 0.0
    """Probability that a scheduled fix is missing."""
    multipath_prob: float = 0.0
    """Probability that a fix carries a multipath offset (an outlier)."""
    multipath_m: float = 20.0
    """Length of a multipath offset, metres."""
    origin_lat: float = HANGZHOU[0]
    """Latitude of the planar frame's origin (the graph's world origin), degrees."""
    origin_lon: float = HANGZHOU[1]
    """Longitude of the planar frame's origin, degrees."""
    error: GpsError = "white"
    """"white": independent errors; "gauss-markov": plus a first-order Gauss-Markov bias."""
    bias_sigma_m: float = 2.0
    """Stationary standard deviation of the Gauss-Markov bias per axis, metres (a typical
    single-frequency receiver's slowly varying error; used with error "gauss-markov")."""
    tau_s: float = 60.0
    """Time constant of the Gauss-Markov bias, seconds on the pose timeline (ionospheric and
    multipath errors decorrelate over about a minute; used with error "gauss-markov")."""

    def __post_init__(self) -> None:
        if self.rate_hz is None and (self.every is None or self.every < 1):
            raise InputError("gps: give every >= 1 or rate_hz > 0")
        if self.rate_hz is not None and not (self.rate_hz > 0 and self.keyframe_hz > 0):
            raise InputError("gps: rate_hz and keyframe_hz must be > 0")
        if not self.sigma_m > 0:
            raise InputError(f"gps: sigma_m must be > 0, got {self.sigma_m!r}")
        if not (0 <= self.dropout < 1 and 0 <= self.multipath_prob <= 1):
            raise InputError("gps: need 0 <= dropout < 1 and 0 <= multipath_prob <= 1")
        if self.multipath_m < 0:
            raise InputError("gps: multipath_m must be >= 0")
        if self.error not in ("white", "gauss-markov"):
            raise InputError(f"gps: error must be white or gauss-markov, got {self.error!r}")
        if not (np.isfinite(self.bias_sigma_m) and self.bias_sigma_m >= 0):
            raise InputError(f"gps: bias_sigma_m must be >= 0, got {self.bias_sigma_m!r}")
        if not (np.isfinite(self.tau_s) and self.tau_s > 0):
            raise InputError(f"gps: tau_s must be > 0, got {self.tau_s!r}")

    @property
    def projection(self) -> LocalProjection:
        return LocalProjection(self.origin_lat, self.origin_lon)


def scheduled_nodes(n_poses: int, config: GpsConfig) -> IntArray:
    """Poses that a fix is scheduled for (before dropouts), increasing."""
    if config.rate_hz is None:
        assert config.every is not None
        return np.arange(0, n_poses, config.every, dtype=np.int64)
    duration = (n_poses - 1) / config.keyframe_hz
    times = np.arange(0.0, duration + 1e-9, 1.0 / config.rate_hz)
    nodes = np.rint(times * config.keyframe_hz).astype(np.int64)
    return np.unique(np.clip(nodes, 0, n_poses - 1))


def linear_recurrence(a: FloatArray, u: FloatArray) -> FloatArray:
    """x_k = a_k x_{k-1} + u_k (x_{-1} = 0) along axis 0, by a log-depth scan (no loop over
    k): compose the affine maps pairwise, (a2, u2) after (a1, u1) = (a1 a2, a2 u1 + u2)."""
    A = np.asarray(a, dtype=np.float64).copy()
    X = np.asarray(u, dtype=np.float64).copy()
    if A.ndim < X.ndim:
        A = A.reshape(A.shape + (1,) * (X.ndim - A.ndim)) * np.ones_like(X)
    shift = 1
    while shift < len(X):
        X[shift:] = A[shift:] * X[:-shift] + X[shift:]
        A[shift:] = A[shift:] * A[:-shift]
        shift *= 2
    return X


def gauss_markov(times: FloatArray, sigma: float, tau: float, rng: np.random.Generator,
                 dim: int = 2) -> FloatArray:
    """A stationary first-order Gauss-Markov process (std `sigma`, time constant `tau`) sampled
    at increasing `times`, shape (len(times), dim)."""
    t = np.asarray(times, dtype=np.float64)
    if len(t) == 0:
        return np.zeros((0, dim))
    a = np.exp(-np.diff(t, prepend=t[0]) / tau)
    a[0] = 0.0
    q = sigma * np.sqrt(1.0 - a * a)  # the first sample: sigma (stationary start)
    return linear_recurrence(a, q[:, None] * rng.standard_normal((len(t), dim)))


def synthesize_gps_labelled(
    truth: ArrayLike, config: GpsConfig, rng: np.random.Generator
) -> tuple[GpsFixes, BoolArray]:
    """Fixes of the true positions and a mask of the fixes given a multipath offset."""
    T = np.asarray(truth, dtype=np.float64)
    nodes = scheduled_nodes(len(T), config)
    kept = rng.random(len(nodes)) >= config.dropout
    nodes = nodes[kept]
    k = len(nodes)
    error = rng.normal(0.0, config.sigma_m, size=(k, 2))
    multipath = rng.random(k) < config.multipath_prob
    angle = rng.uniform(-np.pi, np.pi, size=k)
    offset = config.multipath_m * np.column_stack([np.cos(angle), np.sin(angle)])
    planar = T[nodes, :2] + error + np.where(multipath[:, None], offset, 0.0)
    sigma = config.sigma_m
    if config.error == "gauss-markov":  # drawn last: white-noise draws stay as they were
        planar = planar + gauss_markov(nodes / config.keyframe_hz, config.bias_sigma_m,
                                       config.tau_s, rng)
        sigma = float(np.hypot(config.sigma_m, config.bias_sigma_m))
    lat, lon = config.projection.to_geodetic(planar)
    fixes = GpsFixes(
        node=nodes,
        lat=lat,
        lon=lon,
        sigma_m=np.full(k, sigma),
        planar=planar,
    )
    return fixes, multipath


def synthesize_gps(truth: ArrayLike, config: GpsConfig, rng: np.random.Generator) -> GpsFixes:
    """Fixes of the true positions `truth` (n, 3) under `config`."""
    return synthesize_gps_labelled(truth, config, rng)[0]


def attach_gps(graph: PoseGraph, config: GpsConfig, rng: np.random.Generator) -> PoseGraph:
    """The graph with synthesised fixes of its ground truth attached (`graph.gps`)."""
    if graph.truth is None:
        raise InputError(f"gps: graph {graph.name!r} has no ground truth to synthesise GPS from")
    return graph.replace(gps=synthesize_gps(graph.truth, config, rng))
