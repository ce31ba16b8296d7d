"""Tensor helpers on scikit-fem's array layout: a vector is ``(i, ne, nq)``, a tensor
``(i, j, ne, nq)`` (any trailing axes). Taken from :mod:`skfem.helpers` where it has them
(``det``, ``inv``, ``dot``, ``ddot``, ``transpose``, ``trace``, ``eye``, matrix-vector
``mul``); the rest written on the same layout. Dimension-generic (2 and 3) and free of
``abs``/``conj``/branches on values, so complex-step derivatives pass through exactly.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from skfem.helpers import ddot, det, dot, eye, inv, trace, transpose
from skfem.helpers import mul as matvec

if TYPE_CHECKING:
    from ..typing import Values

__all__ = ["cofactor", "ddot", "det", "dot", "eye", "eye_like", "inv", "matmul", "matvec",
           "norm", "sym", "trace", "transpose"]


def matmul(A: Values, B: Values) -> Values:
    """Matrix product ``A B``."""
    return np.einsum("ik...,kj...->ij...", A, B)


def sym(A: Values) -> Values:
    """Symmetric part ``(A + A^T) / 2``."""
    return 0.5 * (A + transpose(A))


def eye_like(w: Values, dim: int = 2) -> Values:
    """The identity tensor at every point of the scalar array ``w``."""
    return eye(np.ones_like(w), dim)


def cofactor(A: Values) -> Values:
    """``cof A = det(A) A^{-T}``, as a polynomial in the entries (no division)."""
    if A.shape[0] == 2:
        return np.array([[A[1, 1], -A[1, 0]], [-A[0, 1], A[0, 0]]])
    c = np.empty_like(A)
    for i in range(3):
        for j in range(3):
            i1, i2 = (i + 1) % 3, (i + 2) % 3
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            c[i, j] = A[i1, j1] * A[i2, j2] - A[i1, j2] * A[i2, j1]
    return c


def norm(a: Values) -> Values:
    """Euclidean norm of a vector field, ``sqrt(a . a)`` (complex-step safe)."""
    return np.sqrt(dot(a, a))
