"""The reference engine's element blocks (:mod:`skporo.fem.assembly`, ``engine =
"reference"``): per input slot the derivative of the integrand (complex steps, one
evaluation per slot, or the term's compiled tangent) projected onto the dense local test
functions, and the blocks ``K (ne, ni, nj)`` as one batched matrix product per (test
role, trial role) with the slots stacked along the point axis. This is the original
algorithm, kept bit for bit; it serves small problems and traces whose local
functions are not one component each.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .term import H, chunks, restrict_coefficients, slots

if TYPE_CHECKING:
    from collections.abc import Iterator, Mapping

    from ..typing import Array, Coefficients, Inputs, Level, Values
    from .discretization import Trace
    from .term import Cells, Output, Term

    #: Element blocks ``{(test role, trial role): K (ne, ni, nj)}``.
    Blocks = dict[tuple[str, str], Array]


class Local:
    """The dense basis values of a :class:`~skporo.fem.trace.Trace` on some
    elements."""

    def __init__(self, trace: Trace, cells: Cells) -> None:
        self.val, self.grad = trace.local(cells)


def project_on_tests(tr: Local, cval: Values | None, cgrad: Values | None,
                 dx: Array) -> Values:
    """The integrand against each local test function, per quadrature point (weighted):
    ``(nloc, ne, nq)``."""
    out: Any = 0.0
    if cval is not None:
        out = out + np.einsum("ceq,jceq->jeq", cval, tr.val)
    if cgrad is not None:
        out = out + np.einsum("cdeq,jcdeq->jeq", cgrad, tr.grad)
    return out * dx


def local_blocks(term: Term, U: Inputs, C: Coefficients, level: Level,
                 cells: slice = slice(None)) -> tuple[Blocks, Output]:
    """Local Jacobian blocks ``{(test role, trial role): K (ne, nloc_test, nloc_trial)}``
    and the integrand's (real) output on the elements ``cells`` of the domain, from
    the inputs ``U`` and coefficients ``C`` restricted to them."""
    dx = term.domain.dx[cells]
    local = {r: Local(tr, cells) for r, tr in term.domain.traces.items()}
    # (test role, trial role) -> [(W, phi)] over the input slots
    parts: dict[tuple[str, str], list[tuple[Values, Array]]] = {}
    if term.tangent is not None:
        base, dout = term.tangent(U, C, level)
        for (trole, role, slot), (dval, dgrad) in dout.items():
            tr = local[role]
            phi = tr.val[:, slot[1]] if slot[0] == "val" else tr.grad[:, slot[1], slot[2]]
            W = project_on_tests(local[trole], dval, dgrad, dx)
            parts.setdefault((trole, role), []).append((W, phi))
        return element_blocks(parts), base
    base = term.integrand(U, C, level)
    for role in term.inputs:
        tr = local[role]
        val, grad = U[role]
        ncomp = val.shape[0]
        for slot in slots(ncomp, grad.shape[1]):
            Uc = dict(U)
            v2, g2 = val.astype(complex), grad.astype(complex)
            if slot[0] == "val":
                v2[slot[1]] += 1j * H
                phi = tr.val[:, slot[1]]
            else:
                g2[slot[1], slot[2]] += 1j * H
                phi = tr.grad[:, slot[1], slot[2]]
            if not np.any(phi):
                continue
            Uc[role] = (v2, g2)
            out = term.integrand(Uc, C, level)
            for trole, (cval, cgrad) in out.items():
                dval = None if cval is None else np.imag(cval) / H
                dgrad = None if cgrad is None else np.imag(cgrad) / H
                if not ((dval is not None and np.any(dval)) or
                        (dgrad is not None and np.any(dgrad))):
                    continue
                W = project_on_tests(local[trole], dval, dgrad, dx)
                parts.setdefault((trole, role), []).append((W, phi))
    return element_blocks(parts), base


def element_blocks(parts: Mapping[tuple[str, str], list[tuple[Values, Array]]]) -> Blocks:
    """``{(test, trial): K (ne, ni, nj)}`` from the per-slot ``(W, phi)`` lists."""
    blocks: Blocks = {}
    for key, ps in parts.items():
        # K[e, i, j] = sum over slots and points of W[i, e, q] phi[j, e, q]: one batched
        # matrix product with the slots stacked along the point axis
        W = np.concatenate([w for w, _ in ps], axis=-1)        # (ni, ne, S nq)
        P = np.concatenate([ph for _, ph in ps], axis=-1)      # (nj, ne, S nq)
        blocks[key] = np.matmul(W.transpose(1, 0, 2), P.transpose(1, 2, 0))
    return blocks


def chunked(term: Term, x: Array, level: Level) -> Iterator[tuple[slice, Blocks, Output]]:
    """``(cells, blocks, base)`` over chunks of :data:`skporo.fem.term.CHUNK_POINTS`
    quadrature points of the term's domain: the element blocks of a whole subdomain at
    n = 128 would take gigabytes at once; the inputs are evaluated chunk by chunk too)."""
    inputs = term.inputs_on(x)
    C = term.coefficients(level)
    shape = term.domain.dx.shape
    for cells in chunks(*shape):
        blocks, base = local_blocks(term, inputs(cells), restrict_coefficients(C, cells, shape),
                                    level, cells)
        yield cells, blocks, base
