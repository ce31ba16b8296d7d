"""The short names of skporo's type hints (checked by mypy: ``[tool.mypy]`` in
``pyproject.toml``).

Every module has ``from __future__ import annotations``, so no hint is evaluated at run
time; the modules import these names under ``if TYPE_CHECKING:`` only, and this module
is never imported when skporo runs. scikit-fem and scipy have no type information: their
objects are hinted by their classes (``skfem.Mesh``, ``skfem.Basis``,
``scipy.sparse.csr_matrix``), which the type checker reads as ``Any``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Array", "ArrayLike", "BoolArray", "DataCallback", "IntArray", "Values"]

#: Real values: coordinates [m], global vectors, quadrature weights.
Array = NDArray[np.float64]

#: Indices: dofs, elements, facets, vertices (any integer width).
IntArray = NDArray[np.integer[Any]]

#: Masks.
BoolArray = NDArray[np.bool_]

#: Values at quadrature points in scikit-fem's layout (``(i[, j], ne, nq)``), real or
#: complex: the Jacobian is built by complex-step differentiation, so everything the
#: integrands compute may carry an imaginary part.
Values = NDArray[np.inexact[Any]]

#: A data callback of a problem (:mod:`skporo.model.callbacks`: the x form or the split
#: form, read from its signature).
DataCallback = Callable[..., Any]
