r"""The compiled row-by-row merge that finds the Jacobian's fixed CSR pattern
(:func:`pattern_numba`, used by :class:`skporo.fem.pattern.Pattern` with the numba
engine): linear in the local entries, no sort of coordinate lists (the numpy way sums
block matrices and searches 30 M keys, 25 s at 3D n = 8); and the positions of a block's
local entries in it, found by a binary search in their rows (:func:`positions_numba`).
Compiled on first use (``numba.njit(cache=True)``), like the element-block kernel of
:mod:`skporo.fem.blocks`.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from ..typing import IntArray


def _pattern_count(n: int, diagonal: bool, DR: IntArray, kne: IntArray, knj: IntArray,
                   kdr0: IntArray, inc_ptr: IntArray, inc_k: IntArray, inc_e: IntArray,
                   mark: IntArray, rowlen: IntArray) -> None:  # pragma: no cover
    """Row lengths of the pattern (compiled; see :func:`pattern_numba`)."""
    for r in range(n):
        cnt = 0
        for t in range(inc_ptr[r], inc_ptr[r + 1]):
            k = inc_k[t]
            ne = kne[k]
            base = kdr0[k] + inc_e[t]
            for j in range(knj[k]):
                c = DR[base + j * ne]
                if c >= 0 and mark[c] != r:
                    mark[c] = r
                    cnt += 1
        if diagonal and mark[r] != r:
            mark[r] = r
            cnt += 1
        rowlen[r] = cnt


def _pattern_fill(n: int, diagonal: bool, DR: IntArray, kne: IntArray, knj: IntArray,
                  kdr0: IntArray, inc_ptr: IntArray, inc_k: IntArray, inc_e: IntArray,
                  mark: IntArray, indptr: IntArray, indices: IntArray, seglo: IntArray,
                  starts: IntArray) -> None:  # pragma: no cover
    """Sorted column indices of every row and where each segment of a row begins
    (``starts``; compiled, see :func:`pattern_numba`)."""
    for r in range(n):
        a = indptr[r]
        cnt = 0
        for t in range(inc_ptr[r], inc_ptr[r + 1]):
            k = inc_k[t]
            ne = kne[k]
            base = kdr0[k] + inc_e[t]
            for j in range(knj[k]):
                c = DR[base + j * ne]
                if c >= 0 and mark[c] != r:
                    mark[c] = r
                    indices[a + cnt] = c
                    cnt += 1
        if diagonal and mark[r] != r:
            mark[r] = r
            indices[a + cnt] = r
            cnt += 1
        indices[a:a + cnt].sort()
        for s in range(seglo.size):
            starts[s, r] = a + np.searchsorted(indices[a:a + cnt], seglo[s])


def _positions(indptr: IntArray, indices: IntArray, starts: IntArray, seg: int,
               dt: IntArray, dr: IntArray, nnz: int, pos: IntArray) -> None:  # pragma: no cover
    """``pos[e, i, j]``: the position in the CSR ``data`` of the entry (``dt[i, e]``,
    ``dr[j, e]``), found by a binary search of the column among the row's segment
    ``seg``; ``nnz`` where a dof is absent (compiled; see :func:`positions_numba`)."""
    last = seg + 1 == starts.shape[0]
    for e in range(dt.shape[1]):
        for i in range(dt.shape[0]):
            row = dt[i, e]
            for j in range(dr.shape[0]):
                c = dr[j, e]
                if row < 0 or c < 0:
                    pos[e, i, j] = nnz
                    continue
                lo = starts[seg, row]
                hi = indptr[row + 1] if last else starts[seg + 1, row]
                while lo < hi:
                    m = (lo + hi) >> 1
                    if indices[m] < c:
                        lo = m + 1
                    else:
                        hi = m
                pos[e, i, j] = lo


@functools.cache
def _compiled() -> dict[str, Callable[..., Any]]:
    """The compiled merge kernels ``{name: function}`` (numba, cached on disk)."""
    import numba

    jit = numba.njit(cache=True, fastmath=False, nogil=True)
    return {"count": jit(_pattern_count), "fill": jit(_pattern_fill),
            "positions": jit(_positions)}


def pattern_numba(n: int, diagonal: bool, blocks: Sequence[tuple[IntArray, IntArray]],
                  seglo: IntArray) -> tuple[IntArray, IntArray, IntArray]:
    """The CSR pattern of the couplings of ``blocks`` and the diagonal (if
    ``diagonal``) and where each segment of every row begins.

    ``blocks``: per block, the test and trial dofs ``(dt (ni, ne), dr (nj, ne))`` (-1:
    not a dof); ``seglo``: where each segment of trial dofs begins (ascending,
    :func:`~skporo.fem.pattern.segments`). Returns ``(indptr, indices, starts (nseg,
    n))``, int32 (``starts[s, r]``: where segment ``s`` of row ``r`` begins in the CSR
    ``data``; it ends where the next one begins, the last one at the row's end). A row
    is merged from the elements that hold it: linear in the local entries, no sort of
    coordinate lists. No position of a local entry is stored: the numba engine finds
    each in its row's segment when it adds it (:func:`skporo.fem.blocks.term_numba`),
    :func:`positions_numba` likewise."""
    fns = _compiled()
    kne = np.array([dt.shape[1] for dt, _ in blocks], dtype=np.int64)
    knj = np.array([dr.shape[0] for _, dr in blocks], dtype=np.int64)
    kdr0 = np.concatenate([[0], np.cumsum(kne * knj)[:-1]]).astype(np.int64)
    DR = (np.concatenate([np.ascontiguousarray(dr, dtype=np.int64).ravel()
                          for _, dr in blocks]) if blocks else np.zeros(0, dtype=np.int64))
    # incidence: the (block, e) of every valid test dof, grouped by row
    lk: list[IntArray] = []
    le: list[IntArray] = []
    lr: list[IntArray] = []
    for k, (dt, _) in enumerate(blocks):
        i, e = np.nonzero(dt >= 0)
        lk.append(np.full(i.size, k, dtype=np.int64))
        le.append(e.astype(np.int64))
        lr.append(dt[i, e].astype(np.int64))

    def cat(a: list[IntArray]) -> IntArray:
        return np.concatenate(a) if a else np.zeros(0, dtype=np.int64)

    ks, es, rows = cat(lk), cat(le), cat(lr)
    order = np.argsort(rows, kind="stable")
    inc_k, inc_e = ks[order], es[order]
    inc_ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=inc_ptr[1:])
    del ks, es, rows, order
    rowlen = np.zeros(n, dtype=np.int64)
    fns["count"](n, diagonal, DR, kne, knj, kdr0, inc_ptr, inc_k, inc_e,
                 np.full(n, -1, dtype=np.int64), rowlen)
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(rowlen, out=indptr[1:])
    indices = np.zeros(int(indptr[-1]), dtype=np.int32)
    starts = np.zeros((seglo.size, n), dtype=np.int32)
    fns["fill"](n, diagonal, DR, kne, knj, kdr0, inc_ptr, inc_k, inc_e,
                np.full(n, -1, dtype=np.int64), indptr, indices,
                np.asarray(seglo, dtype=np.int64), starts)
    return indptr.astype(np.int32), indices, starts


def positions_numba(indptr: IntArray, indices: IntArray, starts: IntArray, seg: int,
                    dt: IntArray, dr: IntArray) -> IntArray:
    """Positions in the CSR ``data`` of the local entries ``(e, i, j)`` of a block with
    test and trial dofs ``dt (ni, ne)``, ``dr (nj, ne)`` (-1: not a dof) whose columns
    are in segment ``seg`` of their rows, element-major as ``(ne, ni, nj)`` (int64;
    ``nnz`` where a dof is absent): a binary search of each column in its row's
    segment (compiled)."""
    dt = np.ascontiguousarray(dt, dtype=np.int64)
    dr = np.ascontiguousarray(dr, dtype=np.int64)
    pos = np.empty((dt.shape[1], dt.shape[0], dr.shape[0]), dtype=np.int64)
    _compiled()["positions"](indptr, indices, starts, int(seg), dt, dr, int(indptr[-1]), pos)
    return pos.ravel()
