"""The C allocator's policy for large temporaries: freed memory is kept for the next allocation.

Solver plumbing (beyond the paper). glibc's malloc serves a block above its mmap threshold
(128 KiB at start, raised as large blocks are freed) with a fresh mapping of its own, returned
to the system when freed, and it returns the heap's free top above its trim threshold too. The
first solve of a graph larger than any before in the process therefore maps, zero-fills and
unmaps a fresh region for many of its temporaries (the equation blocks, the patterns, CHOLMOD's
factors), where a repeat finds the heap already grown: page faults are a large part of what a
first call costs beyond a repeat, and they fall on whichever method allocates the most
temporaries. `keep_freed_memory` fixes the mmap threshold at glibc's largest
(`MMAP_THRESHOLD`) and raises the trim threshold (`TRIM_THRESHOLD`), so a block below 32 MiB
comes from the heap and freed heap memory is reused instead of being given back and faulted in
again. The peak resident memory is unchanged (it is the high-water mark either way); the
resident memory after a solve stays near that mark instead of falling.

It is applied when `linslam` is imported, so every back-end of the harness, the peers
included, runs under the same policy; `LINSLAM_ALLOCATOR=system` (read at import) leaves the
allocator as the C library set it. Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import os
from typing import Literal

#: glibc's mallopt parameters
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3

#: the largest mmap threshold glibc accepts on 64-bit (HEAP_MAX_SIZE / 2): blocks below it
#: come from the heap
MMAP_THRESHOLD = 32 * 1024 * 1024

#: free memory at the heap's top beyond this is returned to the system
TRIM_THRESHOLD = 1024 * 1024 * 1024

#: the environment variable that selects the policy ("keep", the default, or "system")
ENVIRONMENT = "LINSLAM_ALLOCATOR"

#: the values `ENVIRONMENT` may take
CHOICES = ("keep", "system")

Policy = Literal["keep", "system", "unavailable"]

_state: list[Policy] = ["system"]

#: an `ENVIRONMENT` value that is none of `CHOICES` (the system policy is then left in force,
#: and `check_environment` refuses it)
_invalid: list[str] = []


def keep_freed_memory() -> Policy:
    """Apply the policy `LINSLAM_ALLOCATOR` names: "keep" (the thresholds above) or "system"
    (nothing changed); "unavailable" when the C library has no `mallopt` (not glibc). Any other
    value changes nothing here (an import does not fail) and is refused by
    `check_environment`."""
    value = os.environ.get(ENVIRONMENT, "keep").strip().lower() or "keep"
    if value not in CHOICES:
        _invalid[:] = [os.environ[ENVIRONMENT]]
    if value != "keep":
        _state[0] = "system"
        return _state[0]
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (AttributeError, OSError):
        _state[0] = "unavailable"
        return _state[0]
    mallopt.argtypes = (ctypes.c_int, ctypes.c_int)
    mallopt.restype = ctypes.c_int
    applied = mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
    applied = mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1 and applied
    _state[0] = "keep" if applied else "unavailable"
    return _state[0]


def allocator_policy() -> dict[str, object]:
    """The policy in force, for run and benchmark metadata."""
    policy = _state[0]
    out: dict[str, object] = {"policy": policy}
    if policy == "keep":
        out.update(mmap_threshold=MMAP_THRESHOLD, trim_threshold=TRIM_THRESHOLD)
    return out


def check_environment() -> None:
    """An `InputError` naming the value when `LINSLAM_ALLOCATOR` was none of `CHOICES` (the
    command line calls it first, so a typo is one line and exit 2, not a silent default)."""
    if _invalid:
        from linslam.errors import InputError

        raise InputError(f"{ENVIRONMENT}={_invalid[0]!r}: expected one of {', '.join(CHOICES)}")
