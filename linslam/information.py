"""Edge information matrices: their inverses, for every module that needs edge covariances."""

from __future__ import annotations

import numpy as np

from linslam.types import FloatArray


def covariances(information: FloatArray) -> FloatArray:
    """C = I^-1 for every (symmetric) information matrix, shape (m, 3, 3).

    By the adjugate, vectorised over edges (`np.linalg.inv` on a stack of 3x3 matrices costs
    about twenty times more).
    """
    a, b, c = information[:, 0, 0], information[:, 0, 1], information[:, 0, 2]
    d, e, f = information[:, 1, 1], information[:, 1, 2], information[:, 2, 2]
    A00, A01, A02 = d * f - e * e, c * e - b * f, b * e - c * d
    A11, A12, A22 = a * f - c * c, b * c - a * e, a * d - b * b
    det = a * A00 + b * A01 + c * A02
    C = np.empty_like(information)
    C[:, 0, 0], C[:, 1, 1], C[:, 2, 2] = A00, A11, A22
    C[:, 0, 1] = C[:, 1, 0] = A01
    C[:, 0, 2] = C[:, 2, 0] = A02
    C[:, 1, 2] = C[:, 2, 1] = A12
    return C / det[:, None, None]
