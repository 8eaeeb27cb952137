"""The delayed-state pose-graph EKF back-end (method "ekf"), the filter the paper's introduction
describes: every pose stays in the state, so the state (3n) and its dense covariance (3n x 3n)
grow with the map.

Edges are processed in time order: sorted by max(i, j), then odometry before other edges, then
the shorter span first (so (t-1, t) comes before a loop closure (s, t) ending at the same pose),
then by index. An edge with one endpoint in the state *augments* the state with the other one
(the delayed-state prediction, `ExtendedKalmanFilter.predict`): x_new = x_known (+) u with
u = z when the known pose is i, u = z^-1 when it is j, and

    P_new,new = J1 P_kk J1^T + J2 Q J2^T,    P_new,: = J1 P_k,:

with J1, J2 the Jacobians of compose and Q the measurement covariance. On an unbroken odometry
chain this is exactly "(i, i+1) augments with pose i+1"; where the chain breaks, whichever edge
first reaches a pose brings it in, and an edge whose endpoints are both still unknown waits
until one of them arrives. Every other edge (a loop closure, or a second edge between poses in
the state) is an *update* with h = between(x_i, x_j), analytic Jacobians (`between_jacobians`)
and the innovation's angle wrapped. A GPS fix on pose k (planar position) is a position update,
made once the edges up to time k are processed and pose k is in the state.

Noise models: an edge's information is GTSAM's, in the tangent space at the measurement
(z_true = z (+) Exp(d), d ~ N(0, I^-1)). The filter works in (x, y, theta) coordinates, where
that perturbation is G(z) d to first order with G = diag(R(theta), 1) (`tangent_frame`), so the
coordinate covariance is G(z) I^-1 G(z)^T. The same map relates the filter's pose covariance to
GTSAM's marginals: P_coord = G(x) Sigma_gtsam G(x)^T.

The loop over steps (edges and fixes in time order) is inherent to a filter and is the one
Python loop here; each step works on the whole active block of P with vectorised numpy
(`baselines.kalman` keeps each update's low-rank correction of P as factors and applies a batch
of them as one matrix product: the same arithmetic, ~10x faster on intel.g2o than a
memory-bound pass over P per update; `EkfConfig.pending_rank`). Before anything is allocated,
the memory of the dense covariance is estimated and the solve is refused above
`EkfConfig.memory_limit_gb` (`memory_estimate_bytes`).

Ordering note: within one time t, sorting by min(i, j) alone would put a loop closure (s, t)
before the odometry (t-1, t) and bring pose t in through the loop closure; odometry goes first
here so that the loop closure is the update.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from baselines.kalman import ExtendedKalmanFilter
from linslam import se2
from linslam.config import check_fields, to_dict
from linslam.errors import InputError, SolverError, SolverInputError
from linslam.estimate import Estimate
from linslam.graph import EdgeKind, PoseGraph, require_connected
from linslam.methods import register
from linslam.se2 import between_jacobians, compose_jacobians, tangent_frame
from linslam.types import FloatArray, IntArray

STEP_AUGMENT, STEP_UPDATE, STEP_GPS = 0, 1, 2
"""Codes of `EkfRun.step_kinds`."""

#: dense (3n)^2 arrays the filter holds: P and the scratch product of the deferred corrections
TEMPORARY_FACTOR = 2.0


@dataclass(frozen=True)
class EkfConfig:
    """Configuration of the delayed-state EKF."""

    memory_limit_gb: float = 4.0
    """Refuse graphs whose covariance (with temporaries) needs more than this many GB (1e9 B)."""
    prior_sigma: float = 1e-6
    """Standard deviation (m and rad) of the anchor pose's initial covariance. The anchor starts
    at the graph's initial pose for it (the file's vertex) or at the origin. With GPS, raise it
    so that the fixes can move the anchor."""
    joseph: bool = True
    """Joseph-form covariance update; False uses the short form P - K H P."""
    pending_rank: int = 192
    """Rank of the covariance corrections deferred before they are applied to P in one
    matrix product (`baselines.kalman`); 0 applies each update at once. Same result to
    rounding; larger is faster until the factors' reads (O(3n * rank) per step) dominate."""
    gps: bool = True
    """Fuse the graph's GPS fixes (planar positions) as position updates when it has any."""

    def __post_init__(self) -> None:
        if not self.memory_limit_gb > 0:  # inf: no limit
            raise ValueError(f"memory_limit_gb must be > 0, got {self.memory_limit_gb}")
        check_fields(self, positive=("prior_sigma",), counts=("pending_rank",))


@dataclass(frozen=True, eq=False)
class EkfRun:
    """What a filter run leaves: the estimate, the covariance and the cost of each step."""

    poses: FloatArray
    """Posterior mean of every pose, shape (n, 3), in the graph's pose order."""
    pose_covariances: FloatArray
    """Posterior covariance of each pose in (x, y, theta) coordinates, shape (n, 3, 3)."""
    P: FloatArray
    """The full posterior covariance in state order (see `slot`), shape (3n, 3n)."""
    slot: IntArray
    """Position of each pose in the state: pose p is entries 3 slot[p] .. 3 slot[p] + 2."""
    step_kinds: NDArray[np.int8]
    """STEP_AUGMENT, STEP_UPDATE or STEP_GPS for each step."""
    step_refs: IntArray
    """Edge index (augment, update) or GPS fix index of each step."""
    step_times: FloatArray
    """Seconds spent in each step."""
    step_sizes: IntArray
    """State dimension after each step."""
    schedule_s: float
    """Seconds spent ordering the steps."""
    allocate_s: float
    """Seconds spent allocating the state and converting the noise models."""
    filter_s: float
    """Seconds spent in the filter loop."""


# ----- geometry: Jacobians of the models in (x, y, theta) coordinates ------------------------


# tangent_frame, compose_jacobians and between_jacobians live in linslam.se2


def _wrap_residual(z: FloatArray, hx: FloatArray) -> FloatArray:
    y = z - hx
    y[2] = se2.wrap_angle(y[2])
    return y


# ----- memory and scheduling ----------------------------------------------------------------


def memory_estimate_bytes(n_poses: int, pending_rank: int = 192) -> float:
    """Bytes the filter needs for n poses: (3n)^2 doubles times `TEMPORARY_FACTOR`, plus the
    two (3n, pending_rank) factors of the deferred corrections."""
    d = 3.0 * n_poses
    return 8.0 * (d * d * TEMPORARY_FACTOR + 2.0 * d * pending_rank)


def check_memory(n_poses: int, limit_gb: float, pending_rank: int = 192) -> float:
    """The estimate in GB; `SolverError` naming the size when it is above `limit_gb`."""
    need_gb = memory_estimate_bytes(n_poses, pending_rank) / 1e9
    if need_gb > limit_gb:
        d = 3 * n_poses
        raise SolverInputError(
            f"ekf: {n_poses} poses need a dense {d} x {d} covariance ({d * d:.3g} doubles, "
            f"about {need_gb:.3g} GB with the update's scratch), above memory_limit_gb="
            f"{limit_gb:g}; raise it with --set memory_limit_gb=... or use a sparse back-end"
        )
    return need_gb


def schedule(
    graph: PoseGraph, gps_nodes: IntArray | None = None
) -> tuple[NDArray[np.int8], IntArray, IntArray]:
    """(kind, reference, source pose) of each filter step, in time order.

    kind is STEP_AUGMENT (the edge brings in the endpoint that is not `source`), STEP_UPDATE
    (both endpoints known) or STEP_GPS (reference = fix index). This is integer bookkeeping,
    one pass over the edges (an edge with no known endpoint is parked on both endpoints until
    one arrives).
    """
    n, m = graph.n_poses, graph.n_edges
    gi, gj = graph.i, graph.j
    lo, hi = np.minimum(gi, gj), np.maximum(gi, gj)
    not_odometry = graph.kinds() != EdgeKind.ODOMETRY
    order = np.lexsort((np.arange(m), hi - lo, not_odometry, hi))
    known = np.zeros(n, dtype=bool)
    known[graph.anchor] = True
    done = np.zeros(m, dtype=bool)
    waiting: dict[int, list[int]] = {}
    gps_waiting: dict[int, list[int]] = {}
    if gps_nodes is None:
        gps_nodes = np.zeros(0, dtype=np.int64)
    gps_order = np.argsort(gps_nodes, kind="stable")
    steps: list[tuple[int, int, int]] = []
    g = 0

    def place(e: int, arrived: list[int]) -> None:
        a, b = int(gi[e]), int(gj[e])
        if known[a] and known[b]:
            steps.append((STEP_UPDATE, e, -1))
        else:
            src, new = (a, b) if known[a] else (b, a)
            steps.append((STEP_AUGMENT, e, src))
            known[new] = True
            arrived.append(new)
        done[e] = True

    def settle(arrived: list[int]) -> None:
        while arrived:
            p = arrived.pop()
            for e in waiting.pop(p, []):
                if not done[e]:
                    place(e, arrived)
            for f in gps_waiting.pop(p, []):
                steps.append((STEP_GPS, f, -1))

    def flush_gps(before: float) -> None:
        nonlocal g
        while g < len(gps_order) and gps_nodes[gps_order[g]] < before:
            f = int(gps_order[g])
            node = int(gps_nodes[f])
            if known[node]:
                steps.append((STEP_GPS, f, -1))
            else:
                gps_waiting.setdefault(node, []).append(f)
            g += 1

    for e in order.tolist():
        flush_gps(hi[e])
        if done[e]:
            continue
        if not known[gi[e]] and not known[gj[e]]:
            waiting.setdefault(int(gi[e]), []).append(e)
            waiting.setdefault(int(gj[e]), []).append(e)
            continue
        arrived: list[int] = []
        place(e, arrived)
        settle(arrived)
    flush_gps(np.inf)
    if gps_waiting:  # only on a disconnected graph, which solve() refuses first
        raise SolverError("ekf: GPS fixes on poses the edges never reach")
    arr = np.array(steps, dtype=np.int64).reshape(-1, 3)
    return arr[:, 0].astype(np.int8), arr[:, 1], arr[:, 2]


# ----- the filter run -----------------------------------------------------------------------


def _gps_inputs(graph: PoseGraph, config: EkfConfig) -> tuple[IntArray | None, FloatArray]:
    gps = graph.gps
    if not config.gps or gps is None or len(gps) == 0:
        return None, np.zeros((0, 2))
    if gps.planar is None:
        raise SolverError(
            "ekf: the GPS fixes have no planar positions; project them to the graph's frame "
            "first, or --set gps=false"
        )
    return gps.node, gps.planar


def run_ekf(graph: PoseGraph, config: EkfConfig | None = None) -> EkfRun:
    """Run the delayed-state EKF over `graph`; refuses disconnected or too large graphs."""
    config = config or EkfConfig()
    require_connected(graph, "ekf")
    n = graph.n_poses
    check_memory(n, config.memory_limit_gb, config.pending_rank)

    t0 = time.perf_counter()
    gps_nodes, gps_xy = _gps_inputs(graph, config)
    kinds, refs, srcs = schedule(graph, gps_nodes)
    t1 = time.perf_counter()

    anchor = graph.anchor
    x0 = graph.initial[anchor] if graph.initial is not None else np.zeros(3)
    G0 = tangent_frame(x0)
    P0 = G0 @ np.diag(np.full(3, config.prior_sigma**2)) @ G0.T
    ekf = ExtendedKalmanFilter(x0, P0, capacity=3 * n, max_pending_rank=config.pending_rank)
    z_all = graph.measurement
    Gz = tangent_frame(z_all)
    Q_all = Gz @ np.linalg.inv(graph.information) @ Gz.transpose(0, 2, 1)
    Q_all = 0.5 * (Q_all + Q_all.transpose(0, 2, 1))
    gps_var = graph.gps.sigma_m**2 if gps_nodes is not None and graph.gps is not None else None
    H_gps = np.eye(2)
    slot = np.full(n, -1, dtype=np.int64)
    slot[anchor] = 0
    t2 = time.perf_counter()

    times = np.zeros(len(kinds))
    sizes = np.zeros(len(kinds), dtype=np.int64)
    gi, gj = graph.i, graph.j
    joseph = config.joseph
    next_slot = 1
    steps = zip(kinds.tolist(), refs.tolist(), srcs.tolist(), strict=True)
    for s, (kind, ref, src) in enumerate(steps):
        ts = time.perf_counter()
        if kind == STEP_AUGMENT:
            z = z_all[ref]
            k = 3 * slot[src]
            x_src = ekf.x[k : k + 3].copy()
            if gi[ref] == src:
                u, J_u = z, np.eye(3)
                new = int(gj[ref])
            else:  # u = z^-1 = between(z, 0), whose Jacobian is between's first
                u, J_u = se2.inverse(z), between_jacobians(z, np.zeros(3))[0]
                new = int(gi[ref])
            J1, J2 = compose_jacobians(x_src, u)
            J_z = J2 @ J_u
            ekf.predict(se2.compose(x_src, u), J1, J_z @ Q_all[ref] @ J_z.T, np.arange(k, k + 3))
            slot[new] = next_slot
            next_slot += 1
        elif kind == STEP_UPDATE:
            a, b = 3 * slot[gi[ref]], 3 * slot[gj[ref]]
            x = ekf.x
            x_a, x_b = x[a : a + 3], x[b : b + 3]
            H_a, H_b = between_jacobians(x_a, x_b)
            cols = np.r_[a : a + 3, b : b + 3]
            ekf.update(
                z_all[ref], np.hstack([H_a, H_b]), Q_all[ref], se2.between(x_a, x_b), cols,
                residual_fn=_wrap_residual, joseph=joseph,
            )
        else:
            assert gps_nodes is not None and gps_var is not None
            k = 3 * slot[gps_nodes[ref]]
            hx = ekf.x[k : k + 2].copy()
            R = np.eye(2) * gps_var[ref]
            ekf.update(gps_xy[ref], H_gps, R, hx, np.r_[k, k + 1], joseph=joseph)
        times[s] = time.perf_counter() - ts
        sizes[s] = ekf.dim
    ekf.flush()  # the corrections still deferred are part of the filter's cost
    t3 = time.perf_counter()

    X = ekf.x.reshape(-1, 3)
    poses = X[slot].copy()
    poses[:, 2] = se2.wrap_angle(poses[:, 2])
    idx = 3 * slot[:, None] + np.arange(3)
    P = ekf.P
    blocks = P[idx[:, :, None], idx[:, None, :]]
    return EkfRun(
        poses=poses,
        pose_covariances=0.5 * (blocks + blocks.transpose(0, 2, 1)),
        P=P,
        slot=slot,
        step_kinds=kinds,
        step_refs=refs,
        step_times=times,
        step_sizes=sizes,
        schedule_s=t1 - t0,
        allocate_s=t2 - t1,
        filter_s=t3 - t2,
    )


def solve(
    graph: PoseGraph, config: EkfConfig, initial: FloatArray | None = None
) -> Estimate:
    """The "ekf" back-end: `run_ekf` (a filter evaluates no objective: the cost is None, and the
    harness scores the poses with `linslam.cost.graph_cost`). A filter starts from the first
    pose, so an initial estimate is refused."""
    if initial is not None:
        raise InputError("ekf: a filter takes no initial estimate")
    run = run_ekf(graph, config)
    kinds = run.step_kinds
    return Estimate(
        poses=run.poses,
        method="ekf",
        config=to_dict(config),
        setup_s=run.schedule_s + run.allocate_s,
        solve_s=run.filter_s,
        phases={"schedule": run.schedule_s, "allocate": run.allocate_s, "filter": run.filter_s},
        iterations=len(kinds),
        cost=None,
        status="ok",
        message=(
            f"{int((kinds == STEP_AUGMENT).sum())} augmentations, "
            f"{int((kinds == STEP_UPDATE).sum())} edge updates, "
            f"{int((kinds == STEP_GPS).sum())} GPS updates"
        ),
        diagnostics={
            "step_times": run.step_times,
            "step_sizes": run.step_sizes,
            "step_kinds": kinds,
            "pose_covariances": run.pose_covariances,
            "memory_estimate_gb": memory_estimate_bytes(graph.n_poses, config.pending_rank) / 1e9,
        },
    )


register(
    "ekf",
    solve,
    EkfConfig,
    "delayed-state EKF over all poses (dense covariance, edges in time order)",
)
