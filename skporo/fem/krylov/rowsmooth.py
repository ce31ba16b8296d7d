r"""The finest level of a momentum block's V-cycle on the Jacobian's own rows
(:class:`RowLevel`): no copy of the block.

pyamg's finest level holds the block scaled to unit diagonal as a nodal-block BSR matrix
(461 B per unknown of the 3D two cubes), while the Jacobian, which GMRES multiplies with
anyway, holds the same numbers. :class:`RowLevel` smooths and forms the residual on the
block's rows of the Jacobian (a :func:`~skporo.fem.krylov.sparse.row_view`, its columns
restricted to the block's own range ``[c0, c0 + n)``) with the symmetric unit-diagonal
scaling ``s_i a_ij s_j`` applied on the fly: it works in the unscaled unknowns
``w = S x`` of the scaled system ``S A S x = S r``, so a row's sum is ``s_i sum_j a_ij
w_j`` and no entry is scaled. The mathematics is pyamg's ``block_gauss_seidel`` with
block size ``dim`` (the nodes are the consecutive groups of ``dim`` unknowns): one
forward sweep from zero, the residual ``b - A x``, and after the coarse correction one
backward sweep, each node's ``dim x dim`` diagonal block inverted once (pyamg's
inverses). From zero, the forward sweep reads only the columns before a node's (the
later unknowns are still zero) and the residual of a node is what its equation left
(``b_I - L_I x - D_I x_I``, zero up to round-off where ``D_I`` is invertible) minus
the columns after it: one pass over the block's entries for both, one more for the
backward sweep (pyamg's BSR: three).

The rows' column indices must be sorted (the assembled Jacobian's are); each row's
first and last position in the block's range is found once per build (two int32 per
row). The block's segment of a row lies between the row's other columns, which defeats
the hardware's stream prefetch: the kernels prefetch the rows ahead (:data:`AHEAD`). At
3D n = 8 (two cubes) a V-cycle of the ``u`` block then takes the time pyamg's takes
on its BSR copy (10 to 14 ms each; 2.5x pyamg's without the prefetch). The values may
be float32 or float64 (numba compiles a kernel per type); vectors and sums are float64.
The kernels are compiled with numba on first use (``numba.njit(cache=True)``, as
:mod:`skporo.fem.blocks`'s); without numba, :func:`available` is False and the V-cycle
stays pyamg's own.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Callable

    import scipy.sparse as sps

    from ...typing import Array, IntArray


def available() -> bool:
    """True iff numba can be imported (the kernels are compiled with it)."""
    from ..blocks import numba_available

    return numba_available()


def _positions(indptr: IntArray, indices: IntArray, c0: int, c1: int, lo: IntArray,
               hi: IntArray) -> bool:  # pragma: no cover
    """Each row's first position with column ``>= c0`` (``lo``) and ``>= c1`` (``hi``);
    False if a row's columns are not sorted (compiled)."""
    for r in range(indptr.size - 1):
        a, b = indptr[r], indptr[r + 1]
        lo[r] = b
        hi[r] = b
        for p in range(a, b):
            if p > a and indices[p] < indices[p - 1]:
                return False
        for p in range(a, b):
            if indices[p] >= c0:
                lo[r] = p
                break
        for p in range(lo[r], b):
            if indices[p] >= c1:
                hi[r] = p
                break
    return True


def _forward(indices: IntArray, data: Array, lo: IntArray, hi: IntArray, c0: int,
             s: Array, dinv: Array, b: Array, w: Array,
             res: Array) -> None:  # pragma: no cover
    """One forward nodal-block Gauss-Seidel sweep from zero on ``S A S x = b`` (``w = S
    x`` out) and its residual ``res = b - S A w`` (compiled; module docstring): a node's
    rows up to its own columns in the sweep, the rest of every row after it (each
    entry read once, the rows front to back)."""
    dim = dinv.shape[1]
    acc = np.empty(dim)
    pos = np.empty(dim, dtype=np.int64)
    mid = np.empty(s.size, dtype=np.int64)
    nn = s.size // dim
    for node in range(nn):
        r0 = node * dim
        cn0 = c0 + r0
        cn1 = cn0 + dim
        if node + 1 < nn:
            for k in range(dim):
                r = r0 + dim + k
                for q in range(lo[r], hi[r], 8):
                    _prefetch(data, q)
                for q in range(lo[r], hi[r], 16):
                    _prefetch(indices, q)
        for k in range(dim):
            r = r0 + k
            t = 0.0
            p = lo[r]
            e = hi[r]
            while p < e:
                c = indices[p]
                if c >= cn0:
                    break
                t += data[p] * w[np.uintp(c - c0)]
                p += 1
            pos[k] = p
            acc[k] = b[r] - s[r] * t
        for k in range(dim):
            t = 0.0
            for m in range(dim):
                t += dinv[node, k, m] * acc[m]
            w[r0 + k] = s[r0 + k] * t
        for k in range(dim):
            r = r0 + k
            t = 0.0
            p = pos[k]
            e = hi[r]
            while p < e:
                c = indices[p]
                if c >= cn1:
                    break
                t += data[p] * w[np.uintp(c - c0)]
                p += 1
            mid[r] = p
            res[r] = acc[k] - s[r] * t
    for r in range(s.size):
        if r + AHEAD < s.size:
            for q in range(mid[r + AHEAD], hi[r + AHEAD], 8):
                _prefetch(data, q)
            for q in range(mid[r + AHEAD], hi[r + AHEAD], 16):
                _prefetch(indices, q)
        t = 0.0
        for p in range(mid[r], hi[r]):
            t += data[p] * w[np.uintp(indices[p] - c0)]
        res[r] -= s[r] * t


def _backward(indices: IntArray, data: Array, lo: IntArray, hi: IntArray, c0: int,
              s: Array, dinv: Array, b: Array, w: Array) -> None:  # pragma: no cover
    """One backward nodal-block Gauss-Seidel sweep on ``S A S x = b``, ``w = S x`` in
    place (compiled; module docstring; each row read front to back, its node's own
    columns skipped)."""
    dim = dinv.shape[1]
    acc = np.empty(dim)
    for node in range(s.size // dim - 1, -1, -1):
        r0 = node * dim
        cn0 = c0 + r0
        cn1 = cn0 + dim
        if node > 0:
            for k in range(dim):
                r = r0 - dim + k
                for q in range(lo[r], hi[r], 8):
                    _prefetch(data, q)
                for q in range(lo[r], hi[r], 16):
                    _prefetch(indices, q)
        for k in range(dim):
            r = r0 + k
            t = 0.0
            p = lo[r]
            e = hi[r]
            while p < e:
                c = indices[p]
                if c >= cn0:
                    break
                t += data[p] * w[np.uintp(c - c0)]
                p += 1
            while p < e and indices[p] < cn1:
                p += 1
            for q in range(p, e):
                t += data[q] * w[np.uintp(indices[q] - c0)]
            acc[k] = b[r] - s[r] * t
        for k in range(dim):
            t = 0.0
            for m in range(dim):
                t += dinv[node, k, m] * acc[m]
            w[r0 + k] = s[r0 + k] * t


#: Rows ahead whose entries the kernels prefetch (the rows' block segments are
#: separated by their other columns, which defeats the hardware's stream prefetch: a
#: product over the 3D ``u`` rows took 7.4 ms without, 4.2 ms with, at n = 8).
AHEAD = 4

#: The prefetch intrinsic (:func:`_prefetch_intrinsic`, set by :func:`_compiled`).
_prefetch: Any = None


def _prefetch_intrinsic() -> Any:
    """``prefetch(array, index)``: LLVM's read prefetch of the element's cache line
    (locality 3, data), a numba intrinsic."""
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def prefetch(typingctx: Any, arr: Any, idx: Any) -> Any:
        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            aryty = signature.args[0]
            ary = context.make_array(aryty)(context, builder, args[0])
            ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [args[1]],
                                           wraparound=False)
            i8p = builder.bitcast(ptr, ir.IntType(8).as_pointer())
            i32 = ir.IntType(32)
            fn = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(ir.VoidType(), [i8p.type, i32, i32, i32]),
                "llvm.prefetch.p0i8")
            builder.call(fn, [i8p, ir.Constant(i32, 0), ir.Constant(i32, 3),
                              ir.Constant(i32, 1)])
            return context.get_dummy_value()
        return types.void(arr, idx), codegen

    return prefetch


@functools.cache
def _compiled() -> dict[str, Callable[..., Any]]:
    """The compiled kernels ``{name: function}`` (numba, cached on disk)."""
    import numba

    global _prefetch
    _prefetch = _prefetch_intrinsic()
    jit = numba.njit(cache=True, fastmath=False, nogil=True)
    return {"positions": jit(_positions), "forward": jit(_forward),
            "backward": jit(_backward)}


class RowLevel:
    """The finest level's smoother and residual on the rows ``rows`` of the Jacobian
    (module docstring).

    Parameters
    ----------
    rows : scipy.sparse.csr_matrix
        The block's rows of the Jacobian (a view: kept, not copied; its values must not
        change while this level is used), sorted column indices.
    c0 : int
        The block's first column (its columns are ``c0 .. c0 + n - 1``, ``n`` its rows).
    s : numpy.ndarray
        The scaling ``1 / sqrt(|a_ii|)`` (1 where ``a_ii = 0``), shape ``(n,)``.
    dinv : numpy.ndarray
        The inverse of each node's diagonal block of the scaled block, ``(n / dim, dim,
        dim)`` (pyamg's ``get_block_diag(..., inv_flag=True)``).

    Raises
    ------
    ValueError
        If a row's column indices are not sorted (:meth:`of` returns None instead).
    """

    def __init__(self, rows: sps.csr_matrix, c0: int, s: Array, dinv: Array) -> None:
        n = rows.shape[0]
        kind = np.int32 if rows.nnz < np.iinfo(np.int32).max else np.int64
        self.lo = np.empty(n, dtype=kind)
        self.hi = np.empty(n, dtype=kind)
        if not _compiled()["positions"](rows.indptr, rows.indices, c0, c0 + n, self.lo,
                                        self.hi):
            raise ValueError("RowLevel: the rows' column indices are not sorted")
        self.rows = rows
        self.c0, self.s, self.dinv = int(c0), s, dinv

    @classmethod
    def of(cls, rows: sps.csr_matrix, c0: int, s: Array, dinv: Array) -> RowLevel | None:
        """The level, or None where the rows' column indices are not sorted."""
        try:
            return cls(rows, c0, s, dinv)
        except ValueError:
            return None

    def forward(self, b: Array) -> tuple[Array, Array]:
        """``(w, res)``: the forward sweep from zero on ``S A S x = b`` (``b`` scaled),
        ``w = S x``, and its residual ``res = b - S A w``."""
        w = np.empty_like(b)
        res = np.empty_like(b)
        M = self.rows
        _compiled()["forward"](M.indices, M.data, self.lo, self.hi, self.c0, self.s,
                               self.dinv, b, w, res)
        return w, res

    def backward(self, w: Array, b: Array) -> None:
        """The backward sweep on ``S A S x = b``, ``w = S x`` in place."""
        M = self.rows
        _compiled()["backward"](M.indices, M.data, self.lo, self.hi, self.c0, self.s,
                                self.dinv, b, w)

    def stored_bytes(self) -> int:
        """Memory [B] of the level's own index arrays (the rows are the Jacobian's; the
        scaling and the block inverses are held whichever level 0 is used)."""
        return self.lo.nbytes + self.hi.nbytes
