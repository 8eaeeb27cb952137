"""A growing-state extended Kalman filter in the style of filterpy, written for this project.

`ExtendedKalmanFilter` keeps the mean `x` and covariance `P` of a state whose dimension grows:
storage for the largest state is allocated once (`capacity`) and `x`/`P` are views of the
active block, so appending a block never copies the covariance. As in filterpy, the matrices
of the last step stay on the object (`F`, `Q`, `H`, `R`, and the innovation `y`, its covariance
`S` and the gain `K`) for inspection.

- `predict(x_new, F, Q, src)` is the delayed-state prediction: nothing is marginalised, the new
  block x_new = f(x[src], u) is appended and its covariance follows from F = df/dx[src] and the
  noise Q that f picks up from u: P_new,new = F P_src,src F^T + Q, P_new,: = F P_src,:.
- `update(z, H, R, hx, cols, residual_fn)` is the EKF update with a Jacobian that touches only
  the state entries `cols` (or the whole state when `cols` is None).

Every update changes all of P by a correction of rank 2r (Joseph) or r (short form), r the
measurement size. Applying each one at once is a memory-bound pass over P per update; instead
the corrections are kept as factors, P = P_stored - U W^T, and applied in one matrix product
(BLAS level 3) when their rank reaches `max_pending_rank` or when `P` is read. The columns an
update needs are read through the factors (O(dim * rank)); a prediction, being linear in P,
is applied to the stored P and to the factors separately. This is the same arithmetic in a
different order: the results agree with immediate application to rounding (tested);
`max_pending_rank=0` applies every correction immediately.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from linslam.types import FloatArray, IntArray

ResidualFn = Callable[[FloatArray, FloatArray], FloatArray]


class ExtendedKalmanFilter:
    """EKF over a state that grows by `predict` up to `capacity` entries."""

    def __init__(
        self,
        x0: ArrayLike,
        P0: ArrayLike,
        capacity: int | None = None,
        max_pending_rank: int = 192,
    ):
        x0 = np.asarray(x0, dtype=np.float64).reshape(-1)
        P0 = np.asarray(P0, dtype=np.float64)
        d = len(x0)
        if P0.shape != (d, d):
            raise ValueError(f"P0 has shape {P0.shape}, expected ({d}, {d})")
        cap = d if capacity is None else int(capacity)
        if cap < d:
            raise ValueError(f"capacity {cap} is smaller than the initial state ({d})")
        if max_pending_rank < 0:
            raise ValueError(f"max_pending_rank must be >= 0, got {max_pending_rank}")
        self.capacity = cap
        """Largest state dimension the storage holds."""
        self.max_pending_rank = int(max_pending_rank)
        """Rank of deferred covariance corrections before they are applied to P."""
        self._x = np.zeros(cap)
        # np.zeros maps untouched pages lazily: a large capacity costs memory only as it fills
        self._P = np.zeros((cap, cap))
        self._scratch = np.zeros(cap * cap)  # the product U W^T when corrections are applied
        self._U = np.zeros((cap, self.max_pending_rank))
        self._W = np.zeros((cap, self.max_pending_rank))
        self._rank = 0
        self._x[:d] = x0
        self._P[:d, :d] = P0
        self.dim = d
        """Current state dimension."""
        self.F: FloatArray = np.eye(d)
        """Jacobian of the last prediction with respect to its source block."""
        self.Q: FloatArray = np.zeros((d, d))
        """Noise added to the block appended by the last prediction."""
        self.H: FloatArray = np.zeros((0, d))
        """Measurement Jacobian of the last update (columns `cols` of the state)."""
        self.R: FloatArray = np.zeros((0, 0))
        """Measurement noise of the last update."""
        self.y: FloatArray = np.zeros(0)
        """Innovation of the last update."""
        self.S: FloatArray = np.zeros((0, 0))
        """Innovation covariance of the last update."""
        self.K: FloatArray = np.zeros((d, 0))
        """Kalman gain of the last update."""

    @property
    def x(self) -> FloatArray:
        """Mean of the active state (a view)."""
        return self._x[: self.dim]

    @property
    def P(self) -> FloatArray:
        """Covariance of the active state (a view; pending corrections are applied first)."""
        self.flush()
        return self._P[: self.dim, : self.dim]

    def flush(self) -> None:
        """Apply the pending corrections: P_stored -= U W^T."""
        r = self._rank
        if r:
            self._rank = 0
            self._apply(self._U[: self.dim, :r], self._W[: self.dim, :r])

    def _apply(self, U: FloatArray, W: FloatArray) -> None:
        k = self.dim
        X = self._scratch[: k * k].reshape(k, k)  # contiguous, allocated once
        np.matmul(U, W.T, out=X)
        P = self._P[:k, :k]
        np.subtract(P, X, out=P)

    def _columns(self, sel: IntArray) -> FloatArray:
        """P[:, sel] including pending corrections, shape (dim, len(sel))."""
        k, r = self.dim, self._rank
        out = self._P[:k, sel]
        if r:
            out -= self._U[:k, :r] @ self._W[sel, :r].T
        return out

    def _defer(self, U: FloatArray, W: FloatArray) -> None:
        """Record the correction P -= U W^T (U, W of shape (dim, c))."""
        c = U.shape[1]
        if self._rank + c > self.max_pending_rank:
            self.flush()
        if c > self.max_pending_rank:
            self._apply(U, W)
            return
        r, k = self._rank, self.dim
        self._U[:k, r : r + c] = U
        self._W[:k, r : r + c] = W
        self._rank = r + c

    def predict(self, x_new: ArrayLike, F: ArrayLike, Q: ArrayLike, src: ArrayLike) -> None:
        """Append the block x_new = f(x[src], u) with F = df/dx[src] and Q = the noise from u."""
        x_new = np.asarray(x_new, dtype=np.float64).reshape(-1)
        F = np.asarray(F, dtype=np.float64)
        Q = np.asarray(Q, dtype=np.float64)
        src = np.asarray(src, dtype=np.int64)
        k, c = self.dim, len(x_new)
        if k + c > self.capacity:
            raise ValueError(f"state of {k + c} entries exceeds the capacity {self.capacity}")
        if F.shape != (c, len(src)) or Q.shape != (c, c):
            raise ValueError(f"F {F.shape} / Q {Q.shape} do not match a block of {c}")
        # The new rows are F times the source rows and the new columns the source columns times
        # F^T. That map is linear, so it is applied to the stored P and to the factors apart:
        # P_new,: = F (P_src,: - U_src W^T) = F P_src,: - (F U_src) W^T, and likewise for the
        # columns with W. The pending factors (dim x rank) are never read here.
        r = self._rank
        P = self._P
        rows = F @ P[src, :k]  # (c, k)
        cols = P[:k, src] @ F.T  # (k, c)
        block = rows[:, src] @ F.T + Q  # F P_src,src F^T + Q (stored part)
        self._x[k : k + c] = x_new
        P[k : k + c, :k] = rows
        P[:k, k : k + c] = cols
        P[k : k + c, k : k + c] = block
        if r:
            self._U[k : k + c, :r] = F @ self._U[src, :r]
            self._W[k : k + c, :r] = F @ self._W[src, :r]
        self.dim = k + c
        self.F, self.Q = F, Q

    def update(
        self,
        z: ArrayLike,
        H: ArrayLike,
        R: ArrayLike,
        hx: ArrayLike,
        cols: ArrayLike | None = None,
        residual_fn: ResidualFn | None = None,
        joseph: bool = True,
    ) -> None:
        """Fuse measurement z with prediction hx = h(x), Jacobian H (on `cols`) and noise R.

        `residual_fn(z, hx)` gives the innovation (default z - hx; pass one that wraps angles).
        With `joseph` the covariance becomes (I - K H) P (I - K H)^T + K R K^T, which for any
        gain K equals P - K C^T - C K^T with C = P H^T - K S / 2 (S = H P H^T + R): a
        symmetric correction of rank 2r, first-order insensitive to errors in K (the property
        the Joseph form is used for). Without it, the short form P - K H P (rank r).
        """
        z = np.asarray(z, dtype=np.float64).reshape(-1)
        hx = np.asarray(hx, dtype=np.float64).reshape(-1)
        H = np.atleast_2d(np.asarray(H, dtype=np.float64))
        R = np.atleast_2d(np.asarray(R, dtype=np.float64))
        r = len(z)
        if cols is None:
            sel = np.arange(self.dim)
        else:
            sel = np.asarray(cols, dtype=np.int64)
        if H.shape != (r, len(sel)) or R.shape != (r, r) or hx.shape != (r,):
            raise ValueError(f"H {H.shape}, R {R.shape}, hx {hx.shape} do not match z ({r},)")
        y = z - hx if residual_fn is None else np.asarray(residual_fn(z, hx), dtype=np.float64)
        if cols is None:
            PHt = self.P @ H.T
        else:
            PHt = self._columns(sel) @ H.T  # (dim, r)
        S = H @ PHt[sel] + R
        S = 0.5 * (S + S.T)
        K = np.linalg.solve(S, PHt.T).T  # P H^T S^-1
        self._x[: self.dim] += K @ y
        if joseph:
            C = PHt - 0.5 * (K @ S)
            self._defer(np.hstack([K, C]), np.hstack([C, K]))
        else:
            self._defer(K, PHt)
        self.H, self.R, self.y, self.S, self.K = H, R, y, S, K
