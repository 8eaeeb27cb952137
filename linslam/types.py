"""The numpy array aliases every module uses, defined once."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
"""Real arrays: poses (n, 3), information (m, 3, 3), weights."""
ComplexArray = NDArray[np.complex128]
"""Complex arrays: positions and virtual points as x + iy, equation coefficients."""
IntArray = NDArray[np.int64]
"""Index arrays: edge endpoints, pose ids."""
SparseIndexArray = NDArray[np.int32] | NDArray[np.int64]
"""Sparse-matrix index arrays (CSC indices, indptr): int32 while they fit, as SciPy keeps them."""
BoolArray = NDArray[np.bool_]
"""Masks: kept edges, coincident virtual points."""
