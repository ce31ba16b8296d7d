"""What the assembler integrates: a :class:`Term` (a domain, its integrand and the trace
roles it reads), the scalar input slots of a trace, and the chunks of elements a term is
assembled in (inputs evaluated on them, outputs projected chunk by chunk: :class:`Sums`).

The complex-step derivative of an integrand with respect to an input slot perturbs that
slot by ``i H`` and reads ``Im(c) / H`` (:mod:`skporo.fem.assembly`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .trace import Projection

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Mapping

    from ..typing import (
        Array,
        Coefficients,
        Inputs,
        IntArray,
        Level,
        TestCoefficients,
        Values,
    )
    from .discretization import Domain

    #: An input slot: ``("val", c)`` or ``("grad", c, d)``.
    Slot = tuple[Any, ...]
    #: Elements of a chunk: a slice or an index array.
    Cells = slice | IntArray
    #: An integrand's output ``{test role: (cval, cgrad)}`` (either may be None).
    Output = Mapping[str, tuple[Values | None, Values | None]]
    #: Derivatives per ``(test role, trial role, slot)``: ``(dval, dgrad)``.
    DOut = Mapping[tuple[str, str, Slot], tuple[Values, Values]]
    Integrand = Callable[[Inputs, Coefficients, Level], TestCoefficients]
    Tangent = Callable[[Inputs, Coefficients, Level], tuple[Any, Any]]

#: The complex step: an input slot is perturbed by ``i H``.
H = 1e-30

#: Quadrature points per chunk of the Jacobian assembly (memory ~ 1 kB per point).
CHUNK_POINTS = 1 << 16


class Term:
    """One integration domain with its integrand ``f(U, C, level) -> {test role: (cval,
    cgrad)}``, a coefficient function ``coefficients(level) -> C`` (histories, sources,
    normals) and the trace roles it reads (``inputs``). ``level`` is the time level being
    solved for (:class:`skporo.solver.bdf.TimeLevel`: ``t``, ``c``, histories), passed
    to both. An optional ``tangent(U, C, level) -> (out, dout)`` gives the integrand and
    its derivatives per input slot directly (a compiled kernel,
    :mod:`skporo.model.kernels`; ``dout[(test role, trial role, slot)] = (dval, dgrad)``,
    absent keys zero; arrays that are row views of one 2D array, as the compiled
    kernel's are, are read in place); without it the Jacobian is built by complex
    steps."""

    def __init__(self, domain: Domain, integrand: Integrand,
                 coefficients: Callable[[Level], Coefficients], inputs: Iterable[str],
                 tangent: Tangent | None = None) -> None:
        self.domain, self.integrand, self.coefficients = domain, integrand, coefficients
        self.inputs = list(inputs)
        self.tangent = tangent

    def evaluate_inputs(self, x: Values, cells: Cells | None = None
                        ) -> dict[str, tuple[Values, Values]]:
        """The inputs ``{role: (value, gradient)}`` of the global vector ``x`` on every
        element, or on the elements ``cells`` only."""
        return {r: self.domain.traces[r].evaluate(x, cells) for r in self.inputs}

    def inputs_on(self, x: Values) -> Callable[[Cells], Inputs]:
        """``inputs(cells)``: the inputs of ``x`` on the elements ``cells``
        (:meth:`evaluate_inputs`, the same numbers), ``x`` gathered at each trace's dofs
        once: a term's inputs evaluated chunk by chunk, none on every element."""
        traces = {r: self.domain.traces[r] for r in self.inputs}
        xb = {r: tr.gather(x) for r, tr in traces.items()}

        def inputs(cells: Cells) -> Inputs:
            return {r: tr.at(xb[r], cells) for r, tr in traces.items()}
        return inputs


def slots(ncomp: int, dim: int) -> list[Slot]:
    """Scalar input slots of a trace: ('val', c) and ('grad', c, d), ``d < dim``."""
    return [("val", c) for c in range(ncomp)] + [("grad", c, d) for c in range(ncomp)
                                                 for d in range(dim)]


def slot_index(slot: Slot) -> tuple[int, int]:
    """``(b, beta)`` of an input slot: ``("val", b) -> (b, 0)``, ``("grad", b, d) ->
    (b, 1 + d)``."""
    return (slot[1], 0) if slot[0] == "val" else (slot[1], 1 + slot[2])


def count(cells: Cells) -> int:
    """The number of elements of ``cells`` (a slice or an index array)."""
    return cells.stop - cells.start if isinstance(cells, slice) else len(cells)


def chunks(ne: int, nq: int, points: int | None = None) -> list[slice]:
    """Slices of whole elements with about ``points`` (default :data:`CHUNK_POINTS`)
    quadrature points each."""
    step = max(1, (CHUNK_POINTS if points is None else points) // max(nq, 1))
    return [slice(i, min(i + step, ne)) for i in range(0, ne, step)]


def restrict(a: Any, cells: Cells, shape: tuple[int, ...]) -> Any:
    """``a`` on the elements ``cells`` if it is per quadrature point (trailing axes
    ``shape = (ne, nq)``); constants pass through."""
    if isinstance(a, np.ndarray) and a.ndim >= 2 and a.shape[-2:] == shape:
        return a[..., cells, :]
    return a


def restrict_coefficients(C: Coefficients, cells: Cells, shape: tuple[int, ...]
                          ) -> Coefficients:
    """The coefficients ``C`` of a term on the elements ``cells`` (:func:`restrict`)."""
    return {k: restrict(c, cells, shape) for k, c in C.items()}


class Sums:
    """A term's residual summed chunk by chunk of elements: :meth:`add` projects one
    chunk's integrand output onto the test functions
    (:class:`~skporo.fem.trace.Projection` per test role), :meth:`into` adds the sums to
    the global residual. No output of every element is kept; on one chunk of every
    element the numbers are those of projecting the whole output at once."""

    def __init__(self, domain: Domain) -> None:
        self.domain = domain
        self.parts: dict[str, Projection] = {}

    def add(self, out: Mapping[str, tuple[Any, Any]], cells: Cells) -> None:
        """Project the output ``{test role: (cval, cgrad)}`` on the elements ``cells``."""
        dx = self.domain.dx[cells]
        for role, (cval, cgrad) in out.items():
            if role not in self.parts:
                self.parts[role] = Projection(self.domain.traces[role])
            self.parts[role].add(cval, cgrad, dx, cells)

    def into(self, R: Array) -> None:
        """Add the sums to the global residual ``R`` (test roles in the outputs' order)."""
        for p in self.parts.values():
            p.into(R)
