"""One V-cycle of smoothed aggregation (pyamg) on a momentum block (:class:`_BlockSolver`),
or its exact LU."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla

if TYPE_CHECKING:
    from collections.abc import Callable

    from ...typing import Array, IntArray
    from .rowsmooth import RowLevel


#: Strength-of-connection threshold of the momentum blocks' aggregation (pyamg's
#: ``symmetric`` measure). pyamg's default 0 makes every P2 neighbour strong: aggregates
#: of 20 to 60 dofs, two or three levels, and a V-cycle whose quality falls with ``h``
#: where a block is a vector Laplacian (the viscous variant: 21, 21, 28 GMRES
#: iterations at n = 16, 32, 64 against 14, 15, 19 with exact blocks). 0.05 coarsens by
#: about 5 per level (operator complexity 1.2 to 1.5 against 1.03 to 1.08): 17, 18, 21
#: there, 30 -> 25 on the paper's case at n = 16, 27 -> 21 at n = 64, 34 -> 30 on the
#: two cubes at n = 8, at the same time per solve. 0.15 already fails on some blocks
#: (51 iterations at n = 32, dt = 1e-3 s), 0.25 on most.
AMG_THETA = 0.05

#: The coarsest level's size of the momentum blocks' hierarchies (factorized by SuperLU).
AMG_MAX_COARSE = 300

#: The finest level of a momentum block's V-cycle on the Jacobian's own rows
#: (:class:`~skporo.fem.krylov.rowsmooth.RowLevel`, once pyamg has built the hierarchy
#: its level-0 matrix is released); False: pyamg's own level 0, as without numba, for a
#: block of nodal size 1 or unsorted rows, and for a hierarchy of one level.
ROW_LEVEL = True


class _BlockSolver:
    """Approximate inverse of one square momentum block: one V-cycle of smoothed
    aggregation AMG with near-nullspace ``modes`` (nodal blocks of ``dim`` dofs when the
    dofs come in such blocks), on the block scaled symmetrically to unit diagonal,
    strength threshold :data:`AMG_THETA`, one forward nodal-block Gauss-Seidel sweep
    before the coarse correction and one backward after (pyamg's default, a symmetric
    sweep on each side, took 1.6x the time per iteration for 2 iterations less in 35 at
    n = 32); or an exact sparse LU. With numba and nodal blocks the finest level's
    smoother and residual work on the block's rows of the whole matrix
    (:class:`~skporo.fem.krylov.rowsmooth.RowLevel`, :data:`ROW_LEVEL`): the same
    V-cycle to round-off, without pyamg's BSR copy of the block (461 B per unknown of
    the 3D two cubes)."""

    def __init__(self, A: sps.spmatrix, modes: Array, dim: int, kind: str,
                 decoupled: IntArray, rows: sps.csr_matrix | None = None,
                 c0: int = 0) -> None:
        """``A``: the block (CSR, this solver's own copy: it is scaled in place, and once
        the hierarchy's first level has its own copy, the nodal-block BSR, it is left an
        empty matrix of its shape: no second copy of the block while pyamg builds the
        coarser levels). ``rows``: the block's rows of the whole matrix (a view, columns
        from ``c0`` on the block's): with them the finest level works on them once the
        hierarchy is built (:data:`ROW_LEVEL`)."""
        self._row: RowLevel | None = None
        given, A = A, sps.csr_matrix(A)
        if kind == "lu":
            self._lu = spla.splu(A.tocsc(), permc_spec="COLAMD")
            self.apply: Callable[[Array], Array] = self._lu.solve
            return
        import pyamg

        n = A.shape[0]
        d = np.abs(A.diagonal())
        d[d == 0] = 1.0
        self._s = 1.0 / np.sqrt(d)
        A.data *= np.repeat(self._s, np.diff(A.indptr)) * self._s[A.indices]
        B = modes / self._s[:, None]                 # the modes in the scaled unknowns
        B[decoupled] = 0.0                           # identity rows: no coarse part
        A.sort_indices()
        As = A.tobsr(blocksize=(dim, dim)) if dim > 1 and n % dim == 0 else A
        nodal = As is not A
        if nodal and isinstance(given, sps.csr_matrix):
            _empty(given)
        del A, given
        self._ml = pyamg.smoothed_aggregation_solver(
            As, B=np.ascontiguousarray(B), strength=("symmetric", {"theta": AMG_THETA}),
            max_coarse=AMG_MAX_COARSE, coarse_solver="splu",
            presmoother=("block_gauss_seidel", {"sweep": "forward"}),
            postsmoother=("block_gauss_seidel", {"sweep": "backward"}))
        self._ml.solve(np.zeros(n), maxiter=1, tol=1e-300)   # the coarse LU now
        self.apply = self._vcycle
        if rows is not None and nodal:
            self._release_level0(rows, c0, dim)

    def _release_level0(self, rows: sps.csr_matrix, c0: int, dim: int) -> None:
        """Level 0 on the rows of the matrix (:class:`RowLevel`, with the block inverses
        pyamg's smoother took) and its BSR matrix and near-nullspace released, where
        :data:`ROW_LEVEL`, numba, a hierarchy of more than one level and sorted rows
        allow it."""
        from . import rowsmooth

        lv = self._ml.levels[0]
        if not (ROW_LEVEL and rowsmooth.available() and len(self._ml.levels) > 1):
            return
        from pyamg.util.utils import get_block_diag

        dinv = get_block_diag(lv.A, blocksize=dim, inv_flag=True)   # the smoother's own
        self._row = rowsmooth.RowLevel.of(rows, c0, self._s, dinv)
        if self._row is None:
            return
        lv.A = lv.B = lv.presmoother = lv.postsmoother = None
        self.apply = self._vcycle_rows

    def _vcycle(self, r: Array) -> Array:
        return self._s * _vcycle(self._ml, 0, self._s * r)

    def _vcycle_rows(self, r: Array) -> Array:
        """The V-cycle with level 0 on the matrix's rows (:class:`RowLevel`: in the
        unscaled unknowns ``w = S x``, which are the result)."""
        row = cast("RowLevel", self._row)
        lv = self._ml.levels[0]
        b = self._s * r
        w, res = row.forward(b)
        w += self._s * (lv.P @ _vcycle(self._ml, 1, lv.R @ res))
        row.backward(w, b)
        return w

    def stored_bytes(self) -> int:
        """Memory [B] of the hierarchy: every level's matrix (none on level 0 when it is
        on the matrix's rows) and transfer operators, and the row level's index arrays."""
        def nb(M: Any) -> int:
            return 0 if M is None else sum(getattr(M, a).nbytes for a in
                                           ("data", "indices", "indptr"))
        out = sum(nb(lv.A) + nb(getattr(lv, "P", None)) + nb(getattr(lv, "R", None))
                  for lv in self._ml.levels)
        return out + (0 if self._row is None else self._row.stored_bytes())



def _empty(M: sps.csr_matrix) -> None:
    """Make the CSR ``M`` an empty matrix of its shape (its arrays freed)."""
    M.data = np.zeros(0, dtype=M.dtype)
    M.indices = np.zeros(0, dtype=M.indices.dtype)
    M.indptr = np.zeros(M.shape[0] + 1, dtype=M.indptr.dtype)


def _vcycle(ml: Any, k: int, b: Array) -> Array:
    """One V-cycle of the pyamg hierarchy ``ml`` from zero on level ``k`` (pyamg's
    ``solve(maxiter=1)`` without its residual norms)."""
    levels = ml.levels
    lv = levels[k]
    if k == len(levels) - 1:
        return ml.coarse_solver(lv.A, b).reshape(b.shape)
    x = np.zeros_like(b)
    lv.presmoother(lv.A, x, b)
    x += lv.P @ _vcycle(ml, k + 1, lv.R @ (b - lv.A @ x))
    lv.postsmoother(lv.A, x, b)
    return x

