"""The one recorder of where a measurement ran: a results folder's `env.json`, and the
`meta` of a benchmark result.

`environment()` (env.json): package versions, Python, CPU, the BLAS/OpenMP libraries loaded
with their thread counts (threadpoolctl), the thread-count environment variables, CHOLMOD
availability, the allocator policy (`linslam.allocator`), and the commit of the code with
whether the working tree had uncommitted changes to tracked files. `bench_metadata(extra)`
(the `meta` of `python -m experiments.bench`): date, commit ("+dirty" with any change,
untracked files included), Python, platform, cores, load average, the benchmark's package
versions, CHOLMOD, the allocator policy, the BLAS pools, plus `extra`.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Any

from linslam.allocator import allocator_policy

PACKAGES = ("linslam", "numpy", "scipy", "gtsam", "pandas", "pyarrow", "pyproj", "matplotlib",
            "threadpoolctl", "tqdm", "scikit-sparse", "dask", "distributed", "psutil")
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                    "BLIS_NUM_THREADS", "NUMEXPR_NUM_THREADS")


def _version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def cholmod_available() -> bool:
    """Whether scikit-sparse's CHOLMOD can be imported."""
    try:
        import sksparse.cholmod  # noqa: F401
    except ImportError:
        return False
    return True


def blas_info() -> list[dict[str, Any]]:
    """The thread pools (BLAS, OpenMP) loaded in this process, with their thread counts."""
    import numpy  # noqa: F401  (load the libraries threadpoolctl inspects)
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_info

    keep = ("user_api", "internal_api", "prefix", "version", "num_threads", "threading_layer")
    return [{k: d.get(k) for k in keep if k in d} for d in threadpool_info()]


def blas_threads() -> int | None:
    """The largest thread count of the loaded BLAS libraries (None when none is found)."""
    counts = [d["num_threads"] for d in blas_info() if d.get("user_api") == "blas"]
    return max(counts) if counts else None


def git_state(root: Path | None = None, untracked: bool = False) -> dict[str, Any]:
    """{"commit", "dirty", "branch"} of the code's repository (None values outside git);
    `dirty` counts changes to tracked files, and untracked files too with `untracked`."""
    root = root or Path(__file__).resolve().parents[1]

    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(["git", "-C", str(root), *args], capture_output=True,
                                 text=True, timeout=20, check=True)
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout.strip()

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", *(() if untracked else ("--untracked-files=no",))) \
        if commit else None
    return {"commit": commit, "dirty": bool(status) if status is not None else None,
            "branch": git("rev-parse", "--abbrev-ref", "HEAD") if commit else None}


def environment() -> dict[str, Any]:
    """Everything `env.json` holds."""
    usable: int | None
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        usable = os.cpu_count()
    return {
        "time_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpu_usable": usable,
        "packages": {name: _version(name) for name in PACKAGES},
        "cholmod": cholmod_available(),
        "thread_pools": blas_info(),
        "thread_variables": {k: os.environ.get(k) for k in THREAD_VARIABLES},
        "allocator": allocator_policy(),
        "git": git_state(),
    }


BENCH_PACKAGES = ("numpy", "scipy", "gtsam", "scikit-sparse", "threadpoolctl", "psutil")
"""The packages whose versions a benchmark result records."""


def commit_label(root: Path | None = None) -> str:
    """The commit of the working tree ("+dirty" when it has any change, untracked files
    included), or "unknown" outside git."""
    state = git_state(root, untracked=True)
    if state["commit"] is None or state["dirty"] is None:
        return "unknown"
    return state["commit"] + ("+dirty" if state["dirty"] else "")


def bench_metadata(extra: dict[str, Any]) -> dict[str, Any]:
    """A benchmark result's `meta`: date, commit, Python, machine, load, versions, CHOLMOD,
    the allocator policy (`linslam.allocator`), BLAS threads (as threadpoolctl reports them),
    plus `extra`."""
    from threadpoolctl import threadpool_info

    return {
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "commit": commit_label(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
        "load_average": list(os.getloadavg()),
        "versions": {d: _version(d) or "not installed" for d in BENCH_PACKAGES},
        "cholmod_available": cholmod_available(),
        "allocator": allocator_policy(),
        "blas": [{"api": p.get("internal_api"), "threads": p.get("num_threads"),
                  "library": p.get("filepath")} for p in threadpool_info()],
        **extra,
    }
