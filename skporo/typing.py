"""The short names of skporo's type hints (checked by mypy: ``[tool.mypy]`` in
``pyproject.toml``).

Every module has ``from __future__ import annotations``, so no hint is evaluated at run
time; the modules import these names under ``if TYPE_CHECKING:`` only, and this module
is never imported when skporo runs. scikit-fem and scipy have no type information: their
objects are hinted by their classes (``skfem.Mesh``, ``skfem.Basis``,
``scipy.sparse.csr_matrix``), which the type checker reads as ``Any``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Array", "ArrayLike", "BoolArray", "Coefficients", "DataCallback", "Inputs",
           "IntArray", "Level", "Sources", "TestCoefficients", "Values"]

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

#: The inputs of an integrand: ``U[role] = (value, reference gradient)`` of the field with
#: that trace role (:mod:`skporo.model.equations`).
Inputs = Mapping[str, tuple[Values, Values]]

#: The coefficient bag of a domain (:data:`skporo.model.weakform.COEFFICIENTS`): arrays at
#: the quadrature points, or numbers broadcast to them.
Coefficients = Mapping[str, Any]

#: What an integrand returns: ``{test role: (cval, cgrad)}`` (either may be None).
TestCoefficients = Mapping[str, tuple[Values, Values | None]]


class Level(Protocol):
    """What the weak form reads of a time level (:class:`skporo.solver.bdf.TimeLevel`):
    the time ``t`` [s], the BDF leading coefficient ``c`` [1/s], the history parts of the
    solid velocity, solid acceleration and state derivative (global vectors), and the
    per-level cache."""

    t: float
    c: float
    h_vs: Array
    h_as: Array
    h_v: Array
    cache: dict[Any, Any]


class Sources(Protocol):
    """Residual sources of a problem (``Problem.sources``; an :class:`mms.Case`):
    ``source(key, X, Y[, Z], t, where)``."""

    def source(self, key: str, *args: Any) -> Any: ...
