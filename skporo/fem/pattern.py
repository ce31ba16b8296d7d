"""The fixed sparsity pattern of the Jacobian (:class:`Pattern`): the CSR ``indices`` and
``indptr`` of the union of every element block's couplings (and the diagonal), and where
the positions in the CSR ``data`` of every block's local entries are found, so that each
Jacobian adds its element blocks into one data array (:mod:`skporo.fem.assembly`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sps

from . import pattern_merge as _merge

if TYPE_CHECKING:
    from collections.abc import Mapping

    from ..typing import BoolArray, IntArray

    #: ``(term index, test role, trial role)``.
    BlockKey = tuple[int, str, str]


class Pattern:
    """The CSR pattern of a Jacobian of global ``size`` and the positions of its blocks'
    local entries in it.

    ``blocks`` maps every block key ``(term index, test role, trial role)`` to its test
    and trial dofs ``(nloc, ne)`` (``-1``: not a dof); ``diagonal``: the pattern holds
    every diagonal entry; ``engine``: ``"numba"`` builds it by a compiled row-by-row
    merge (:func:`skporo.fem.pattern_merge.pattern_numba`), any other by sparse sums and a
    search (the same pattern). Per block key, :attr:`complete` holds whether all its dofs
    are present and :attr:`segment` the segment of the rows its columns are in.

    A segment of a row is its columns in one range of trial dofs (:func:`segments`: a
    field's, in a layout); :attr:`starts` ``(nseg, size)`` where each begins in the CSR
    ``data`` (it ends where the next begins, the last at the row's end). The numba
    engine stores nothing per local entry: its kernel finds each entry's column in its
    row's segment as it adds it (:func:`skporo.fem.blocks.term_numba`), and
    :meth:`positions` by a compiled search (the offsets of the code before, one uint8
    per local entry, were 496 bytes per unknown of the 3D two cubes, kept for the whole
    run). The other engines (small problems) keep :attr:`off`, the offset of every local
    entry in its row's segment (the smallest unsigned type that holds the longest
    segment), from :attr:`offsets` ``(start, ni nj)`` of each block (where its entries
    begin in :attr:`off` and how many an element has); ``off`` is None for numba."""

    def __init__(self, size: int, diagonal: bool,
                 blocks: Mapping[BlockKey, tuple[IntArray, IntArray]], engine: str) -> None:
        self.size, self.diagonal = size, diagonal
        self.blocks = blocks
        self.keys = sorted(blocks)
        self.offsets: dict[BlockKey, tuple[int, int]] = {}
        self.complete: dict[BlockKey, bool] = {}
        start = 0
        for key in self.keys:
            dt, dr = blocks[key]
            self.offsets[key] = (start, dt.shape[0] * dr.shape[0])
            start += dt.size * dr.shape[0]
            self.complete[key] = bool((dt >= 0).all() and (dr >= 0).all())
        kseg, self.seglo, self.seghi = segments([blocks[k][1] for k in self.keys])
        self.segment = dict(zip(self.keys, kseg.tolist(), strict=True))
        self.off: IntArray | None = None
        if engine == "numba":
            self.indptr, self.indices, self.starts = _merge.pattern_numba(
                size, diagonal, [blocks[k] for k in self.keys], self.seglo)
            self.nnz = int(self.indptr[-1])
        else:
            self._build_numpy(start)

    def stored_bytes(self) -> int:
        """Bytes of the arrays the pattern holds for the run (CSR ``indices`` and
        ``indptr``, the segments' ``starts`` and bounds, the entry offsets :attr:`off` if
        kept; the blocks' dofs are the traces')."""
        arrays = (self.indices, self.indptr, self.starts, self.seglo, self.seghi, self.off)
        return int(sum(a.nbytes for a in arrays if a is not None))

    def _build_numpy(self, start: int) -> None:
        """The pattern without numba: the union of every block's couplings and the
        diagonal, built block by block (one coordinate list of all blocks would take
        gigabytes at n = 128), and the offsets by a search among the sorted (row, col)
        keys of the pattern."""
        n = self.size
        P = (sps.identity(n, format="csr", dtype=np.int32) if self.diagonal
             else sps.csr_matrix((n, n), dtype=np.int32))
        for key in self.keys:
            r, c, ok = self._coordinates(key)
            P = P + sps.csr_matrix((np.ones(np.count_nonzero(ok), dtype=np.int32),
                                    (r[ok], c[ok])), shape=(n, n))
        P.sort_indices()
        self.nnz = P.nnz
        self.indices = P.indices.astype(np.int32)
        self.indptr = P.indptr.astype(np.int32)
        del P
        # position in ``data`` of every local entry, kept as its offset in its row's
        # segment (the smallest unsigned type that holds the longest segment: a quarter
        # of int32 positions or less, 182 -> 46 MB at n = 128)
        keys = (np.repeat(np.arange(n, dtype=np.int64), np.diff(self.indptr)) * n
                + self.indices)
        rows = np.arange(n, dtype=np.int64) * n
        self.starts = np.array([np.searchsorted(keys, rows + lo) for lo in self.seglo],
                               dtype=np.int32).reshape(self.seglo.size, n)
        longest = max([int((np.searchsorted(keys, rows + hi, side="right") - s).max(initial=0))
                       for hi, s in zip(self.seghi, self.starts, strict=True)], default=0)
        del rows
        dtype = next(t for t in (np.uint8, np.uint16, np.uint32) if longest <= np.iinfo(t).max)
        self.off = np.zeros(start, dtype=dtype)
        for key in self.keys:
            r, c, ok = self._coordinates(key)
            s0, _ = self.offsets[key]
            pos = np.searchsorted(keys, r[ok].astype(np.int64) * n + c[ok])
            off = np.zeros(r.size, dtype=np.int64)
            off[ok] = pos - self.starts[self.segment[key]][r[ok]]
            self.off[s0:s0 + r.size] = off
        del keys

    def _coordinates(self, key: BlockKey) -> tuple[IntArray, IntArray, BoolArray]:
        """Global (row, column) of every local entry of a block, element-major like the
        block ``(ne, ni, nj)``, and where both are dofs."""
        dt, dr = self.blocks[key]   # (nloc_t, ne), (nloc_r, ne)
        r = np.broadcast_to(dt.T[:, :, None], (dt.shape[1], dt.shape[0], dr.shape[0])).ravel()
        c = np.broadcast_to(dr.T[:, None, :], (dt.shape[1], dt.shape[0], dr.shape[0])).ravel()
        return r, c, (r >= 0) & (c >= 0)

    def key(self, ti: int, tr: str, ro: str) -> BlockKey:
        """The block key of a coupling; one outside the pattern is an error."""
        key = (ti, tr, ro)
        if key not in self.offsets:
            raise RuntimeError(f"Jacobian coupling {key} outside the probed pattern")
        return key

    def positions(self, key: BlockKey, cells: slice) -> IntArray:
        """Positions in the CSR ``data`` of the local entries of block ``key`` on the
        elements ``cells`` (element-major, as the block ``(nc, ni, nj)``): the row's
        start plus the stored offset, or without :attr:`off` a compiled search of the
        column in the row's segment (:func:`~skporo.fem.pattern_merge.positions_numba`);
        entries of absent dofs go to the dummy slot ``nnz``."""
        if self.off is None:
            dt, dr = self.blocks[key]
            return _merge.positions_numba(self.indptr, self.indices, self.starts,
                                          self.segment[key], dt[:, cells], dr[:, cells])
        start, per = self.offsets[key]
        off = self.off[start + cells.start * per:start + cells.stop * per]
        dt = self.blocks[key][0][:, cells]                   # (ni, nc)
        rows = dt.T[:, :, None]                              # (nc, ni, 1)
        first = self.starts[self.segment[key]].astype(np.int64)
        pos = first[np.maximum(rows, 0)] + off.reshape(rows.shape[0], rows.shape[1], -1)
        if not self.complete[key]:
            dr = self.blocks[key][1][:, cells]
            pos[(rows < 0) | (dr.T[:, None, :] < 0)] = self.nnz
        return pos.ravel()


def segments(trials: list[IntArray]) -> tuple[IntArray, IntArray, IntArray]:
    """The segments of the blocks whose trial dofs are ``trials`` (``(nj, ne)`` each,
    -1: not a dof): the ranges ``[lo, hi]`` of their dofs merged where they overlap
    (disjoint ranges; the dofs of one field are one range of a layout, so a segment is
    within one field). Returns the segment of every block and ``lo``, ``hi`` of every
    segment (int64)."""
    lo = np.array([int(d[d >= 0].min()) if (d >= 0).any() else 0 for d in trials],
                  dtype=np.int64)
    hi = np.array([int(d.max(initial=0)) for d in trials], dtype=np.int64)
    hi = np.maximum(hi, lo)
    order = np.argsort(lo, kind="stable")
    kseg = np.zeros(len(trials), dtype=np.int64)
    slo: list[int] = []
    shi: list[int] = []
    for k in order.tolist():
        if slo and lo[k] <= shi[-1]:
            shi[-1] = max(shi[-1], int(hi[k]))
        else:
            slo.append(int(lo[k]))
            shi.append(int(hi[k]))
        kseg[k] = len(slo) - 1
    return kseg, np.array(slo, dtype=np.int64), np.array(shi, dtype=np.int64)
