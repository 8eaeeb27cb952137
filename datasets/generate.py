"""`generate`: one call from a kind and a seed to a labelled pose graph (with GPS, outliers).

This is what `linslam generate KIND --n N --seed S ... -o PREFIX` runs: `generate(config)` builds
the graph, `write_outputs(prefix, graph)` writes PREFIX.g2o (vertices = odometry dead reckoning,
the guess a front-end would hand over; no truth in it), PREFIX.truth.csv, PREFIX.gps.csv (when
the graph has GPS) and PREFIX.labels.csv.

Random streams: the base graph, the GPS fixes and the outliers each draw from their own stream
derived from `seed`, so adding GPS or outliers leaves the base graph unchanged and two runs with
the same config give identical arrays and identical file bytes.
"""

from __future__ import annotations

import dataclasses
import os
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from datasets.assemble import FloatArray, streams
from datasets.gps import GpsConfig, GpsError, attach_gps
from datasets.intel_like import IntelConfig, generate_intel
from datasets.manhattan import ManhattanConfig, generate_manhattan
from datasets.noise import MAX_SPREAD, NoiseModel
from datasets.outliers import OutlierConfig, OutlierPolicy, inject_outliers
from linslam import se2
from linslam.config import check_fields, field_types
from linslam.errors import InputError
from linslam.graph import MAX_INFORMATION_CONDITION, EdgeKind, PoseGraph
from linslam.spanning import spanning_tree_guess

Kind = Literal["manhattan", "intel", "resimulate:intel", "resimulate:manhattan"]
KINDS: tuple[str, ...] = ("manhattan", "intel", "resimulate:intel", "resimulate:manhattan")

#: stream indices under SeedSequence(seed): 0-2 belong to the base generator
_GPS_STREAM, _OUTLIER_STREAM = 3, 4

#: (smallest, largest, unit, meaning) of the noise and GPS options that have a physical sense:
#: a nanometre (nanoradian) to a kilometre of odometry noise per step, GPS from a micrometre to
#: 100 km; outside them the draws overflow (1e308 raised OverflowError), underflow to a zero
#: variance, or give information no back-end can weigh
PHYSICAL_RANGES: dict[str, tuple[float, float, str, str]] = {
    "noise_t": (1e-9, 1e3, "m", "translation noise sigma"),
    "noise_t_y": (1e-9, 1e3, "m", "lateral translation noise sigma"),
    "noise_r": (1e-9, float(np.pi), "rad", "rotation noise sigma"),
    "noise_dof": (1.0, 1e9, "", "Student-t degrees of freedom (1: Cauchy)"),
    "noise_spread": (1.0, MAX_SPREAD, "", "per-edge sigma spread"),
    "gps_sigma": (1e-6, 1e5, "m", "GPS error sigma"),
    "gps_bias_sigma": (0.0, 1e5, "m", "Gauss-Markov bias sigma"),
    "gps_multipath_m": (0.0, 1e5, "m", "multipath offset"),
    "gps_tau": (1e-3, 1e9, "s", "Gauss-Markov time constant"),
    "keyframe_hz": (1e-6, 1e6, "Hz", "pose rate"),
    "gps_rate_hz": (1e-9, 1e6, "Hz", "GPS rate"),
}


GPS_OPTIONS: dict[str, str] = {
    "gps_every": "every", "gps_rate_hz": "rate_hz", "keyframe_hz": "keyframe_hz",
    "gps_sigma": "sigma_m", "gps_dropout": "dropout", "gps_multipath_prob": "multipath_prob",
    "gps_multipath_m": "multipath_m", "gps_origin_lat": "origin_lat",
    "gps_origin_lon": "origin_lon", "gps_error": "error", "gps_bias_sigma": "bias_sigma_m",
    "gps_tau": "tau_s",
}
"""Generator option -> the `GpsConfig` field it sets (one option per field)."""


def option_name(field: str) -> str:
    """The command-line spelling of a config field: noise_t -> --noise-t."""
    return "--" + field.replace("_", "-")


def check_physical_ranges(config: object) -> None:
    """Raise an `InputError` naming the first option outside its `PHYSICAL_RANGES` range."""
    for name, (low, high, unit, meaning) in PHYSICAL_RANGES.items():
        value = getattr(config, name)
        if value is not None and not low <= value <= high:
            raise InputError(
                f"{option_name(name)} {value!r} is out of range: the {meaning} must be within "
                f"[{low:g}, {high:g}]{' ' + unit if unit else ''}"
            )


def check_conditioning(sigmas: tuple[float, float, float], spread: float) -> None:
    """Refuse sigmas (x, y, theta) whose edges' information would be ill-conditioned.

    An edge's covariance is D R D with D the sigmas (each scaled by a factor in [1/s, s]) and
    R a correlation matrix whose x-y entry is at most 0.5 (s - 1)/s, so its condition number
    is at most (max sigma / min sigma)^2 s^4 (1 + rho) / (1 - rho); the graph refuses
    information at `MAX_INFORMATION_CONDITION`.
    """
    rho = 0.5 * (spread - 1.0) / spread
    bound = (max(sigmas) / min(sigmas)) ** 2 * spread**4 * (1.0 + rho) / (1.0 - rho)
    if not bound < MAX_INFORMATION_CONDITION:
        sx, sy, sr = sigmas
        raise InputError(
            f"noise sigmas {sx!r} m (x), {sy!r} m (y), {sr!r} rad (theta) with --noise-spread "
            f"{spread!r} give information matrices with condition number up to {bound:.3g} "
            f">= {MAX_INFORMATION_CONDITION:.0e}: bring --noise-t, --noise-t-y and --noise-r "
            "closer together (or lower --noise-spread)"
        )


@dataclass(frozen=True)
class GenerateConfig:
    """Everything `linslam generate` can set; None means the kind's own default."""

    kind: Kind = "manhattan"
    """manhattan, intel, resimulate:intel or resimulate:manhattan."""
    n: int | None = None
    """Number of poses (default: 3500 manhattan, 1728 intel, the whole real graph)."""
    seed: int = 0
    """Seed of every random draw."""
    noise_t: float | None = None
    """Translation noise sigma per axis, metres (default 0.0224 manhattan, 0.015 intel)."""
    noise_r: float | None = None
    """Rotation noise sigma, radians (default 0.0224 manhattan, 0.005 intel)."""
    noise_dof: float | None = None
    """Student-t degrees of freedom for heavy-tailed noise; None: Gaussian."""
    noise_spread: float = 1.0
    """Per-edge spread s >= 1 of the noise: every edge gets its own covariance, the sigmas of
    x, y, theta each scaled by a log-uniform factor in [1/s, s] plus a random x-y correlation
    (at most 0.5 (s-1)/s), drawn from it and written as its information. 1: one shared
    matrix (see `datasets.noise`)."""
    noise_t_y: float | None = None
    """Lateral (y) translation sigma, metres, for anisotropic noise (default: noise_t, or the
    kind's default). M3500's written information claims 0.15 m x, 0.05 m y, 0.01 rad."""
    lc_prob: float | None = None
    """Manhattan only: probability of a loop closure at distance 0 (default 0.11, M3500's);
    small values (0.002) give few closures and strong drift, the setting where GPS matters."""
    # The GPS options are `GpsConfig`'s fields under the names configs and the command line
    # use (`GPS_OPTIONS`), with its defaults; see `datasets.gps` for what each means.
    gps_every: int | None = None
    """GpsConfig.every; None (and no gps_rate_hz): no GPS."""
    gps_rate_hz: float | None = GpsConfig.rate_hz
    """GpsConfig.rate_hz: GPS rate in Hz on the pose timeline instead of gps_every."""
    keyframe_hz: float = GpsConfig.keyframe_hz
    """GpsConfig.keyframe_hz: pose (keyframe) rate in Hz, for gps_rate_hz."""
    gps_sigma: float = GpsConfig.sigma_m
    """GpsConfig.sigma_m: GPS error sigma per horizontal axis, metres."""
    gps_dropout: float = GpsConfig.dropout
    """GpsConfig.dropout: probability that a scheduled GPS fix is missing."""
    gps_multipath_prob: float = GpsConfig.multipath_prob
    """GpsConfig.multipath_prob: probability that a GPS fix carries a multipath offset."""
    gps_multipath_m: float = GpsConfig.multipath_m
    """GpsConfig.multipath_m: length of a multipath offset, metres."""
    gps_origin_lat: float = GpsConfig.origin_lat
    """GpsConfig.origin_lat: latitude of the world origin, degrees."""
    gps_origin_lon: float = GpsConfig.origin_lon
    """GpsConfig.origin_lon: longitude of the world origin, degrees."""
    gps_error: GpsError = GpsConfig.error
    """GpsConfig.error: "white" or "gauss-markov" (a time-correlated bias)."""
    gps_bias_sigma: float = GpsConfig.bias_sigma_m
    """GpsConfig.bias_sigma_m: Gauss-Markov bias sigma per axis, metres."""
    gps_tau: float = GpsConfig.tau_s
    """GpsConfig.tau_s: Gauss-Markov time constant, seconds (pose k at k / keyframe_hz)."""
    outliers: float | None = None
    """Outlier ratio (false loop closures per loop closure, see outlier_ratio_of)."""
    outlier_count: int | None = None
    """Number of false loop closures; overrides outliers."""
    outlier_policy: OutlierPolicy = "random"
    """random, local, group or local-group."""
    outlier_ratio_of: Literal["loops", "edges"] = "loops"
    """What the outlier ratio counts against."""
    outlier_group_size: int = 10
    """Edges per group for the group policies."""
    outlier_information: Literal["like-inliers", "fixed"] = "like-inliers"
    """Information of the false closures."""
    data_dir: str | None = None
    """Directory of the real data sets for resimulate kinds (default: the registry's)."""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise InputError(f"unknown kind {self.kind!r}; expected one of " + ", ".join(KINDS))
        check_choices(self)
        try:
            check_fields(
                self,
                counts=("n", "seed", "gps_every", "outlier_count", "outlier_group_size"),
                positive=("noise_t", "noise_r", "noise_t_y", "noise_dof", "gps_rate_hz",
                          "keyframe_hz", "gps_sigma"),
                non_negative=("outliers", "gps_multipath_m"),
                closed_unit=("gps_dropout", "gps_multipath_prob"),
            )
        except ValueError as err:  # "noise_t must be ..." -> "--noise-t must be ..."
            name, _, rest = str(err).partition(" ")
            raise InputError(f"{option_name(name)} {rest}") from None
        if self.n is not None and self.n < 2:
            raise InputError(f"--n must be >= 2, got {self.n}")
        if self.noise_r is not None and self.noise_r > np.pi:
            raise InputError(f"--noise-r must be at most pi (radians), got {self.noise_r!r}")
        if not (np.isfinite(self.noise_spread) and self.noise_spread >= 1):
            raise InputError(f"--noise-spread must be >= 1, got {self.noise_spread!r}")
        check_physical_ranges(self)
        if not (abs(self.gps_origin_lat) <= 90 and abs(self.gps_origin_lon) <= 180):
            raise InputError(f"gps origin ({self.gps_origin_lat!r}, {self.gps_origin_lon!r}) "
                             "is not a latitude in [-90, 90] and a longitude in [-180, 180]")
        if self.kind.startswith("resimulate:") and (
            self.noise_t is not None or self.noise_r is not None
        ):
            raise InputError(
                f"{self.kind} draws noise from the real graph's own information; "
                "--noise-t/--noise-r do not apply"
            )
        if self.lc_prob is not None and (self.kind != "manhattan" or not 0 <= self.lc_prob <= 1):
            raise InputError(f"lc_prob applies to manhattan only, in [0, 1]; got {self.lc_prob!r}")
        if self.kind.startswith("resimulate:") and (
            self.noise_spread != 1 or self.noise_t_y is not None
        ):
            raise InputError(f"{self.kind}: --noise-spread/--noise-t-y do not apply")
        for name in ("noise_t", "noise_r", "noise_t_y"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise InputError(f"--{name.replace('_', '-')} must be > 0, got {v!r}")

    def gps_config(self) -> GpsConfig | None:
        """The GPS synthesis config, or None without GPS."""
        if self.gps_every is None and self.gps_rate_hz is None:
            return None
        return GpsConfig(**{field: getattr(self, option)
                            for option, field in GPS_OPTIONS.items()})

    def outlier_config(self) -> OutlierConfig | None:
        """The outlier injection config, or None without outliers."""
        if self.outlier_count is None and not self.outliers:
            return None
        return OutlierConfig(
            policy=self.outlier_policy,
            count=self.outlier_count,
            ratio=self.outliers,
            ratio_of=self.outlier_ratio_of,
            group_size=self.outlier_group_size,
            information=self.outlier_information,
        )


def check_choices(config: object) -> None:
    """An `InputError` for a `Literal` field set to a value outside its choices."""
    for name, tp in field_types(type(config)).items():
        if typing.get_origin(tp) is Literal:
            value = getattr(config, name)
            if value not in typing.get_args(tp):
                raise InputError(
                    f"--{name.replace('_', '-')} {value!r}: expected one of "
                    + ", ".join(map(str, typing.get_args(tp)))
                )


#: peak bytes of `generate` per pose and per pose squared (tracemalloc peaks, rounded up; the
#: measurements are in experiments/evidence/generator_memory.md). The Manhattan-like world
#: grows with n, so its close pairs, and its memory, grow linearly; the Intel-like one keeps
#: its size, so its close pairs grow as n^2.
_MEMORY_MODEL = {"manhattan": (6_000.0, 0.0), "intel": (3_000.0, 1.5)}
#: bytes per requested outlier edge (its measurement, information, label and bookkeeping)
_OUTLIER_BYTES = 1_000.0


def memory_estimate_bytes(config: GenerateConfig) -> float:
    """About how many bytes `generate(config)` needs at its peak (None for resimulate kinds,
    which are bounded by their real graph)."""
    n = float(config.n if config.n is not None else (3500 if config.kind == "manhattan" else 1728))
    per_pose, per_pair = _MEMORY_MODEL.get(config.kind, (5_000.0, 0.0))
    edges = 3.0 * n  # both generators make fewer than 3 edges per pose
    outliers = float(config.outlier_count or 0) + (config.outliers or 0.0) * edges
    return per_pose * n + per_pair * n * n + _OUTLIER_BYTES * outliers


def physical_memory_bytes() -> float | None:
    """The machine's physical memory, when the platform says."""
    try:
        return float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(config: GenerateConfig) -> None:
    """Refuse, before allocating anything, a graph that cannot fit in this machine's memory."""
    need = memory_estimate_bytes(config)
    have = physical_memory_bytes()
    if have is not None and need > have:
        given = [f"--{k.replace('_', '-')} {v}" for k, v in
                 (("n", config.n), ("outliers", config.outliers),
                  ("outlier_count", config.outlier_count)) if v is not None]
        raise InputError(
            f"generating {config.kind} with {' '.join(given) or 'its defaults'} needs about "
            f"{need / 1e9:.3g} GB of memory; this machine has {have / 1e9:.3g} GB"
        )


def _noise(default: NoiseModel, config: GenerateConfig) -> NoiseModel:
    sx, sy, sr = (float(v) for v in np.sqrt(np.diag(default.scale)))
    t, ty = config.noise_t, config.noise_t_y
    sigmas = (
        sx if t is None else t,
        ty if ty is not None else (sy if t is None else t),
        sr if config.noise_r is None else config.noise_r,
    )
    check_conditioning(sigmas, config.noise_spread)
    return NoiseModel.from_sigmas(*sigmas, config.noise_dof, config.noise_spread)


def base_graph(config: GenerateConfig) -> PoseGraph:
    """The kind's graph before GPS and outliers."""
    if config.kind == "manhattan":
        m = ManhattanConfig()
        m = dataclasses.replace(m, n_poses=config.n or m.n_poses, noise=_noise(m.noise, config))
        if config.lc_prob is not None:
            m = dataclasses.replace(m, lc_prob=config.lc_prob)
        return generate_manhattan(m, config.seed)
    if config.kind == "intel":
        c = IntelConfig()
        c = dataclasses.replace(c, n_poses=config.n or c.n_poses, noise=_noise(c.noise, config))
        return generate_intel(c, config.seed)
    from datasets.resimulate import resimulate_dataset

    name = config.kind.split(":", 1)[1]
    return resimulate_dataset(name, config.seed, config.n, config.noise_dof, config.data_dir)


def generate(config: GenerateConfig | str, **changes: object) -> PoseGraph:
    """A generated graph with truth, labels and the configured GPS and outliers.

    `generate("intel", seed=3)` is `generate(GenerateConfig(kind="intel", seed=3))`.
    """
    if isinstance(config, str):
        config = GenerateConfig(kind=config, **changes)  # type: ignore[arg-type]
    elif changes:
        config = dataclasses.replace(config, **changes)  # type: ignore[arg-type]
    check_memory(config)
    graph = base_graph(config)
    rngs = streams(config.seed, 5)
    outlier_config = config.outlier_config()
    if outlier_config is not None:
        graph = inject_outliers(graph, outlier_config, rngs[_OUTLIER_STREAM])
    gps_config = config.gps_config()
    if gps_config is not None:
        graph = attach_gps(graph, gps_config, rngs[_GPS_STREAM])
    return graph


def dead_reckoning(graph: PoseGraph) -> FloatArray:
    """Poses composed along the odometry edges (a spanning tree of the non-outlier edges where
    the odometry does not reach), starting at the true first pose when there is a truth."""
    kinds = graph.kinds()
    odometry = graph.with_edges(kinds == EdgeKind.ODOMETRY)
    tree = odometry if odometry.components()[0] == 1 else graph.with_edges(
        kinds != EdgeKind.OUTLIER
    )
    poses = spanning_tree_guess(tree.replace(initial=None), root=0)
    if graph.truth is not None:
        poses = se2.compose(graph.truth[0], poses)
    return poses


def write_outputs(prefix: str | Path, graph: PoseGraph) -> dict[str, Path]:
    """Write PREFIX.g2o, PREFIX.truth.csv, PREFIX.gps.csv (with GPS), PREFIX.labels.csv: the
    whole set or, when any file fails, none of them (`atomic_group`)."""
    from linslam.io import write_g2o, write_gps_csv, write_labels_csv, write_trajectory_csv
    from linslam.io.atomic import atomic_group

    base = str(prefix)
    paths = {
        "graph": Path(base + ".g2o"),
        "truth": Path(base + ".truth.csv"),
        "labels": Path(base + ".labels.csv"),
    }
    if graph.truth is None:
        del paths["truth"]
    if graph.gps is not None:
        paths["gps"] = Path(base + ".gps.csv")
    with atomic_group():
        write_g2o(paths["graph"], graph, dead_reckoning(graph))
        if graph.truth is not None:
            write_trajectory_csv(paths["truth"], graph.ids, graph.truth)
        write_labels_csv(paths["labels"], graph.kinds())
        if graph.gps is not None:
            gps = graph.gps
            write_gps_csv(paths["gps"], graph.ids[gps.node], gps.lat, gps.lon, gps.sigma_m)
    return paths


def config_from_cli(kind: str, **options: object) -> GenerateConfig:
    """A `GenerateConfig` from command-line or TOML options.

    Options that are None keep their defaults; an unknown option name is an `InputError` that
    lists the known ones.
    """
    known = {f.name for f in dataclasses.fields(GenerateConfig)}
    unknown = sorted(set(options) - known)
    if unknown:
        raise InputError(
            f"unknown generator option(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}"
        )
    given = {k: v for k, v in options.items() if v is not None}
    try:
        return GenerateConfig(kind=kind, **given)  # type: ignore[arg-type]
    except TypeError as err:
        raise InputError(f"generator options: {err}") from None
