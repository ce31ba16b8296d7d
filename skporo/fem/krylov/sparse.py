"""Sparse-matrix helpers of the preconditioner: row views sharing a CSR matrix's
arrays, products with a single-precision CSR matrix accumulated in double
(:func:`matvec`, :func:`to_single`), copies without explicit zeros, stored sizes.

The product kernel of :func:`matvec` is compiled on first use (``numba.njit(cache=True)``,
as :mod:`skporo.fem.blocks`' kernels: a few seconds once per signature, then loaded from
numba's cache); without numba the product upcasts one chunk of rows at a time.
"""

from __future__ import annotations

import functools
import sys
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sps

from ...memory import release_pages
from .. import blocks as _blocks

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

    from ...typing import Array, IntArray


#: Rows per chunk of :func:`abs_product` and :func:`decoupled_rows` (about 28 MB of
#: values at the 3D Jacobian's 173 entries per row).
CHUNK_ROWS = 1 << 14

#: Values per chunk of :func:`to_single` (its float32 temporary, 1 MiB: small enough that
#: glibc's heap, which keeps a freed temporary of a few MB, holds no more than that).
CHUNK_ENTRIES = 1 << 18


def row_chunks(n: int, step: int | None = None) -> Iterator[slice]:
    """Consecutive slices of ``step`` (default :data:`CHUNK_ROWS`) rows covering
    ``range(n)``."""
    step = CHUNK_ROWS if step is None else step
    for r0 in range(0, n, step):
        yield slice(r0, min(r0 + step, n))


def abs_product(K: sps.csr_matrix, v: Array) -> Array:
    """``|K| v`` for the CSR ``K``, a chunk of rows at a time: no copy of ``|K.data|``
    (1.4 KB per unknown of the 3D Jacobian, on top of it at the run's peak). Each row's
    sum is the one scipy's product of the whole ``|K|`` computes (the same entries in
    the same order): the same numbers."""
    out = np.empty(K.shape[0])
    with np.errstate(invalid="ignore", over="ignore"):
        for s in row_chunks(K.shape[0]):
            M = row_view(K, s)
            M.data = np.abs(M.data)
            out[s] = M @ v
    return out


def decoupled_rows(K: sps.csr_matrix) -> IntArray:
    """The rows of the CSR ``K`` with a nonzero diagonal and no other nonzero entry
    (the pattern has explicit zeros; an empty row has diagonal 0 and is not one), a
    chunk of rows at a time (no row index per stored entry)."""
    diag = K.diagonal()
    anyoff = np.zeros(K.shape[0], dtype=bool)
    for s in row_chunks(K.shape[0]):
        M = row_view(K, s)
        rows = np.repeat(np.arange(s.start, s.stop, dtype=K.indices.dtype), np.diff(M.indptr))
        off = (M.data != 0) & (rows != M.indices)
        anyoff[s] = np.logical_or.reduceat(np.append(off, False), M.indptr[:-1])
    return np.nonzero(~anyoff & (diag != 0))[0]


def double(M: Any) -> Any:
    """``M`` (a sparse matrix or an array) with float64 values: ``M`` itself if it has
    them, else a float64 copy (the preconditioner is built in double from a matrix kept
    in single precision, :attr:`KrylovOptions.matrix`)."""
    return M if M.dtype == np.float64 else M.astype(np.float64)


def row_view(K: sps.csr_matrix, s: slice) -> sps.csr_matrix:
    """Rows ``s`` (a slice) of the CSR ``K`` sharing its arrays."""
    a, b = K.indptr[s.start], K.indptr[s.stop]
    M = sps.csr_matrix((s.stop - s.start, K.shape[1]), dtype=K.dtype)
    # set after construction: the constructor copies views of less than half their base
    M.data, M.indices, M.indptr = K.data[a:b], K.indices[a:b], K.indptr[s.start:s.stop + 1] - a
    return M


def matvec(M: sps.csr_matrix, x: Array) -> Array:
    """``M x`` (float64) for the CSR ``M`` and the float64 vector ``x``. A float64 ``M``:
    scipy's product (the same numbers as ``M @ x``); a float32 one (:func:`to_single`):
    each entry widened to float64 as it is read and the row sums accumulated in float64,
    without a float64 copy of ``M.data`` (scipy's ``M @ x`` makes one)."""
    if M.dtype != np.float32:
        return np.asarray(M @ x)
    x = np.ascontiguousarray(x, dtype=np.float64)
    y = np.empty(M.shape[0])
    if _blocks.numba_available():
        _compiled()["csr_matvec"](M.indptr, M.indices, M.data, x, y)
        return y
    for s in row_chunks(M.shape[0]):       # without numba: a chunk of rows upcast at a time
        C = row_view(M, s)
        y[s] = sps.csr_matrix((C.data.astype(np.float64), C.indices, C.indptr),
                              shape=C.shape) @ x
    return y


def to_single(M: sps.csr_matrix, release: bool = False) -> sps.csr_matrix:
    """The CSR ``M`` with its values rounded to float32, in place (``M.data`` replaced;
    the index arrays kept), :data:`CHUNK_ENTRIES` values at a time. Returns ``M``.

    ``release``: the float64 values may be overwritten. When nothing but ``M`` holds
    them (no other view of their array, :func:`_sole_holder`) and the platform can
    release pages (Linux ``madvise``), the float32 values are written over the first
    half of the float64 array and the pages of its second half are given back to the
    system: no second array at any time (a new float32 array would add half the values'
    memory on top of the float64 ones at the moment of the conversion, the run's peak
    on the 3D Krylov path). Otherwise a new float32 array is filled and the float64
    values are freed with the last reference to them."""
    if M.dtype == np.float32:
        return M
    sole = release and _sole_holder(M)           # (before ``d``: a reference too)
    d = M.data
    if sole and d.dtype == np.float64 and d.flags.c_contiguous and d.flags.writeable \
            and release_pages(None, 0):
        half = d.view(np.float32)            # the same bytes: float32 i at byte 4 i
        for a in range(0, d.size, CHUNK_ENTRIES):
            b = min(a + CHUNK_ENTRIES, d.size)
            half[a:b] = d[a:b].astype(np.float32)   # read (a copy) before written over
        out = half[:d.size]
        release_pages(d, 4 * d.size)
    else:
        out = np.empty(d.size, dtype=np.float32)
        for a in range(0, d.size, CHUNK_ENTRIES):
            out[a:a + CHUNK_ENTRIES] = d[a:a + CHUNK_ENTRIES]
    M.data = out
    del d
    return M


def _sole_holder(M: sps.csr_matrix) -> bool:
    """Whether ``M.data``'s array is referenced by ``M`` only (and, if it is a view, its
    base by that view only): no other array or name can see the values change."""
    d = M.data
    base = d.base
    if base is None:
        return sys.getrefcount(d) <= 3           # M's attribute, ``d``, the argument
    if not isinstance(base, np.ndarray) or base.base is not None:
        return False
    return sys.getrefcount(d) <= 3 and sys.getrefcount(base) <= 3   # d, ``base``, arg


def _csr_matvec(indptr: IntArray, indices: IntArray, data: Array, x: Array,
                y: Array) -> None:  # pragma: no cover  (compiled)
    """``y = A x``, ``A`` the CSR ``(indptr, indices, data)``, row sums in float64 in the
    order of the entries (scipy's). Each row's entries are read through slices indexed
    from 0 and the column index as unsigned: no test for a negative index per entry
    (with them the product took 1.3x scipy's float64 one; without, 0.85x)."""
    for i in range(y.size):
        a = np.int64(indptr[i])
        m = np.int64(indptr[i + 1]) - a
        d, c = data[a:a + m], indices[a:a + m]
        acc = 0.0
        for j in range(m):
            acc += np.float64(d[j]) * x[np.uint64(c[j])]
        y[i] = acc


@functools.cache
def _compiled() -> dict[str, Callable[..., Any]]:
    """The compiled kernels ``{name: function}`` (numba, cached on disk)."""
    import numba

    jit = numba.njit(cache=True, fastmath=False, nogil=True)
    return {"csr_matvec": jit(_csr_matvec)}


def _drop_zeros(M: Any) -> sps.csr_matrix:
    """``M`` (a new sparse matrix, e.g. a slice) without its explicit zeros."""
    M = sps.csr_matrix(M)
    M.eliminate_zeros()
    return M



def _csr_bytes(M: Any) -> int:
    return 0 if M is None else sum(getattr(M, a).nbytes for a in ("data", "indices", "indptr"))

