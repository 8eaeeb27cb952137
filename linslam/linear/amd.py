"""SuiteSparse's approximate minimum degree ordering called directly (libamd, through ctypes).

Solver plumbing (beyond the paper). `structure.node_ordering` orders the node graph once per
graph structure. CHOLMOD's analysis with its AMD ordering also builds the elimination tree,
postorders it and counts the factor's columns, none of which the node ordering uses (every
system is analysed again in its own block pattern), so a first solve calls AMD itself: the
same ordering up to the postorder, the same fill. Without the shared library (SuiteSparse not
installed as a system library) the caller falls back to CHOLMOD's analysis.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from functools import cache

import numpy as np
import scipy.sparse as sp

from linslam.types import IntArray

#: the shared library's names tried before a search (the development link, then SuiteSparse 7
#: and 5's sonames)
SONAMES = ("libamd.so", "libamd.so.3", "libamd.so.2")

#: amd_l_order's status codes that come with a valid permutation (AMD_OK, AMD_OK_BUT_JUMBLED)
AMD_VALID = (0, 1)


@cache
def amd_library() -> ctypes.CDLL | None:
    """The libamd handle with `amd_l_order` declared, or None when it cannot be loaded: by the
    dynamic loader's own names first (CHOLMOD has usually loaded it already), then by
    `ctypes.util.find_library`, which runs ldconfig in a subprocess."""
    lib = None
    for name in (*SONAMES, None):
        path = ctypes.util.find_library("amd") if name is None else name
        if path is None:
            continue
        try:
            lib = ctypes.CDLL(path)
            order = lib.amd_l_order
            break
        except (OSError, AttributeError):
            lib = None
    if lib is None:
        return None
    pointer = ctypes.c_void_p
    order.argtypes = [ctypes.c_int64, pointer, pointer, pointer, pointer, pointer]
    order.restype = ctypes.c_int64
    return lib


def amd_order(A: sp.csc_matrix) -> IntArray | None:
    """AMD's fill-reducing permutation of the symmetric pattern `A` (n x n, CSC; the diagonal
    is ignored): position q of the order holds row perm[q]. None when libamd is unavailable or
    refuses the matrix."""
    lib = amd_library()
    if lib is None:
        return None
    n = A.shape[0]
    indptr = np.ascontiguousarray(A.indptr, dtype=np.int64)
    indices = np.ascontiguousarray(A.indices, dtype=np.int64)
    perm = np.empty(n, dtype=np.int64)
    status = lib.amd_l_order(n, indptr.ctypes.data, indices.ctypes.data, perm.ctypes.data,
                             None, None)
    return perm if status in AMD_VALID else None
