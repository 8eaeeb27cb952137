"""BLAS threads for one solve of the linear back-end, chosen by the problem size.

Solver plumbing (beyond the paper). The back-end's BLAS calls do dense work only inside
CHOLMOD's supernodal factorization, which `sparse_solve.factorize` uses for systems of more
than `SUPERNODAL_ABOVE` unknowns; below that every BLAS call is small (simplicial LDL^T, batched
2k x 2k blocks) and extra threads only add their wake-up and spinning to each call. So "auto"
(`blas_threads=None`) takes one thread while the largest system is simplicial, whatever the
environment's BLAS setting, and above it the process's usable cores, never more than the BLAS
threads in force when the solve starts (`blas_limit`: a caller's threadpoolctl limit, or the
libraries' own setting), so that a caller who pins BLAS, as the benchmarks and the runner do,
is obeyed; the count is set with threadpoolctl for the solve. An integer fixes it.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from functools import cache

from threadpoolctl import ThreadpoolController

from linslam.linear.sparse_solve import SUPERNODAL_ABOVE


def usable_cores() -> int:
    """The cores this process may run on (its affinity mask where the platform has one)."""
    affinity = getattr(os, "sched_getaffinity", None)
    return len(affinity(0)) if affinity is not None else os.cpu_count() or 1


def choose_blas_threads(largest_system: int, requested: int | None = None) -> int:
    """BLAS threads for a solve whose largest sparse system has `largest_system` unknowns:
    `requested` when given, else 1 up to `SUPERNODAL_ABOVE` unknowns, above it `usable_cores()`
    capped by `blas_limit()`."""
    if requested is not None:
        return requested
    if largest_system <= SUPERNODAL_ABOVE:
        return 1
    return max(1, min(usable_cores(), blas_limit()))


def blas_limit() -> int:
    """The BLAS threads in force now: the fewest any loaded BLAS library is set to use (the
    usable cores when none is loaded)."""
    counts = [lib.num_threads for lib in controller().lib_controllers if lib.user_api == "blas"]
    return min(counts) if counts else usable_cores()


@cache
def controller() -> ThreadpoolController:
    """The process's thread-pool libraries, found once: `threadpool_limits` searches the loaded
    libraries on every call, which costs more than a small solve's factorization. The BLAS
    libraries are loaded with NumPy and CHOLMOD, before any solve."""
    return ThreadpoolController()


@contextmanager
def blas_threads(count: int) -> Iterator[None]:
    """Limit the BLAS libraries loaded in the process to `count` threads inside the block."""
    with controller().limit(limits=count, user_api="blas"):
        yield
