r"""Element blocks of the Jacobian from the pointwise derivatives, and their scatter into
the fixed CSR pattern.

The Jacobian of a term couples a test role ``t`` (ncomp ``m``) and a trial role ``r``
(ncomp ``n``) on every element through

.. math::

    K_{e,ij} = \sum_q dx_{eq} \sum_{\alpha, \beta}
        S^t_{i\alpha}(e, q)\, D_{(a_i \alpha), (b_j \beta)}(e, q)\, S^r_{j\beta}(e, q),

``S_{i0}`` the value and ``S_{i,1+d}`` the reference gradient ``d`` of local function
``i``, ``a_i`` (``b_j``) its one nonzero component, and ``D`` the derivative of the test
coefficient ``(a, alpha)`` (``cval[a]``, ``cgrad[a, alpha - 1]``) with respect to the
trial input slot ``(b, beta)`` (``("val", b)``, ``("grad", b, beta - 1)``). It is
contracted in two steps, trial side first (``E = D S^r`` over the derivative rows that
are present: the *entries* ``(x = a A + alpha, b, beta, row)``, ``A = 1 + dim``), then
the test side (``K = sum_(alpha, q) S^t E``), each local function only with its own
component: per point ``nnz(D) nloc_r / n + nloc_t A nloc_r`` multiply-adds, against the
dense ``(nloc, ncomp, dim)`` tables and one product per slot of the code before.

Two engines compute it, with the same inputs and to round-off the same numbers:

* ``numba`` (:func:`term_numba`): one compiled call per chunk of a term. It works on
  batches of :data:`BATCH` elements, every batch array with the element innermost
  (contiguous, vectorized): the role tables and dofs of the batch are gathered once for
  all the term's (test role, trial role) pairs, then per pair the weighted derivative
  rows, both contractions, and the element blocks are added straight into the CSR
  ``data`` (no block array, no ``np.add.at``), each entry's position found in its row
  as it is added (an element's trial functions in the order of their dofs, each column
  found by walking the row on from the previous one's: nothing stored per local entry). The
  pattern is found by a compiled row-by-row merge
  (:func:`~skporo.fem.pattern_merge.pattern_numba`: linear in the local entries; the
  numpy way sums block matrices and searches 30 M keys, 25 s at 3D n = 8).
* ``numpy`` (:func:`pair_numpy`): per pair the trial contraction entry by entry, the
  test one as a batched matrix product per test component, and ``np.add.at`` into
  ``data``; for installations without numba and small problems.

The compiled functions are built on first use (``numba.njit(cache=True)``: compiled
once, 15-30 s per signature on 2 cores, then loaded from numba's cache next to this
file, about 1 s per process).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from ..typing import Array, BoolArray, IntArray
    from .discretization import Trace

from .pattern_merge import pattern_numba  # noqa: F401  (its old home: re-exported)


@functools.lru_cache(maxsize=1)
def numba_available() -> bool:
    """True iff numba can be imported."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


@dataclass
class RoleTable:
    """The compact basis tables of one trace, as the engines read them: ``val (nloc,
    1 or ne, nq)`` (``vstride`` 0 if the values are the same on every element), ``grad
    (rows, dim, ne, nq)`` (function ``j``'s in row ``grows[j]``, :meth:`grads`), the
    component of every local function ``comp (nloc,)``, the local functions of each
    component ``funs (ncomp, max)`` (``nfun`` of them), and the global dofs ``dofs (nloc,
    ne)`` (-1: not a dof)."""

    val: np.ndarray
    vstride: int
    grad: np.ndarray
    comp: np.ndarray
    funs: np.ndarray
    nfun: np.ndarray
    dofs: np.ndarray
    ncomp: int
    grows: np.ndarray | None = None
    perm: np.ndarray = None  # type: ignore[assignment]
    start: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        self.perm = np.ascontiguousarray(np.argsort(self.comp, kind="stable"), dtype=np.int64)
        self.start = np.concatenate([[0], np.cumsum(self.nfun)[:-1]]).astype(np.int64)

    @classmethod
    def of(cls, trace: Trace) -> RoleTable | None:
        """The table of a :class:`~skporo.fem.trace.Trace` built with dense
        values, or None if its local functions are not one component each (the functions
        of each component in ``funs``, ``perm`` all of them component by component,
        ``start`` where each component begins in ``perm``)."""
        d = trace.data
        if d.basis_grads is None or d.components is None:
            return None
        ncomp = d.val_shape[0]
        val = np.ascontiguousarray(d.basis_values, dtype=float)
        grad = np.ascontiguousarray(d.basis_grads, dtype=float)
        comp = np.asarray(d.components, dtype=np.int64)
        groups = [np.nonzero(comp == c)[0] for c in range(ncomp)]
        nfun = np.array([g.size for g in groups], dtype=np.int64)
        funs = np.zeros((ncomp, max(int(nfun.max(initial=0)), 1)), dtype=np.int64)
        for c, g in enumerate(groups):
            funs[c, :g.size] = g
        return cls(val, 0 if val.shape[1] == 1 else 1, grad, comp, funs, nfun,
                   np.ascontiguousarray(trace.dofs, dtype=np.int64), ncomp, d.grad_rows)

    def grads(self, cells: slice | IntArray) -> Array:
        """The gradients ``(nloc, dim, nc, nq)`` of every local function on ``cells``
        (:attr:`grad` keeps equal rows once: ``grad[grows[j]]`` is function ``j``'s)."""
        g = self.grad[:, :, cells]
        return g if self.grows is None else g[self.grows]

    @property
    def nloc(self) -> int:
        return self.comp.size

    @property
    def dim(self) -> int:
        return self.grad.shape[1]

    def stacked(self, cells: slice) -> Array:
        """``S (nloc, 1 + dim, nc, nq)`` on the elements ``cells``: values, then
        gradients."""
        g = self.grads(cells)
        v = self.val if self.vstride == 0 else self.val[:, cells]
        S = np.empty((g.shape[0], 1 + g.shape[1]) + g.shape[2:])
        S[:, 0] = v
        S[:, 1:] = g
        return S

    def any_slot(self, b: int, beta: int, cells: slice | IntArray) -> bool:
        """Whether the slot ``(b, beta)`` of this role moves any local function on
        ``cells`` (a zero trial table has no coupling)."""
        f = self.funs[b, :self.nfun[b]]
        if beta == 0:
            v = self.val if self.vstride == 0 else self.val[:, cells]
            return bool(np.any(v[f]))
        rows = f if self.grows is None else self.grows[f]
        return bool(np.any(self.grad[rows, beta - 1][:, cells]))


@dataclass
class Entries:
    """The nonzero derivative rows of one (test role, trial role) pair: test coefficient
    ``x = a A + alpha``, trial slot ``(b, beta)`` and row of the derivative array, as
    int64 arrays; ``active[x]`` marks the test coefficients that occur."""

    x: np.ndarray
    b: np.ndarray
    beta: np.ndarray
    row: np.ndarray
    active: np.ndarray

    @classmethod
    def of(cls, slots: Sequence[tuple[int, int, int, int]], ncomp_t: int, dim: int,
           nonzero: BoolArray) -> Entries:
        """From ``slots = [(b, beta, val_row, grad_row)]`` (``-1``: that part absent) of
        a test role with ``ncomp_t`` components, keeping the rows where ``nonzero``."""
        A = 1 + dim
        out = []
        for b, beta, vr, gr in slots:
            for a in range(ncomp_t):
                if vr >= 0:
                    out.append((a * A, b, beta, vr + a))
                if gr >= 0:
                    out += [(a * A + 1 + d, b, beta, gr + a * dim + d) for d in range(dim)]
        out = [e for e in out if nonzero[e[3]]]
        arr = np.array(out, dtype=np.int64).reshape(-1, 4)
        active = np.zeros(ncomp_t * A, dtype=np.bool_)
        active[arr[:, 0]] = True
        cols = [np.ascontiguousarray(arr[:, k]) for k in range(4)]
        return cls(cols[0], cols[1], cols[2], cols[3], active)


# -- the numpy engine -----------------------------------------------------------------------
def pair_numpy(T: RoleTable, R: RoleTable, D: Array, ent: Entries, dx: Array,
               cells: slice) -> Array:
    """The element blocks ``K (nc, nloc_t, nloc_r)`` of one pair on ``cells`` (numpy).
    ``D (rows, nc nq)``: the derivative rows of the chunk; ``dx (ne, nq)``."""
    nc = cells.stop - cells.start
    nq = dx.shape[1]
    A = 1 + R.dim
    Sr, St = R.stacked(cells), T.stacked(cells)
    Dw = D.reshape(D.shape[0], nc, nq)
    w = dx[cells]
    E = np.zeros((ent.active.size, R.nloc, nc, nq))
    for x, b, beta, row in zip(ent.x, ent.b, ent.beta, ent.row, strict=True):
        J = R.funs[b, :R.nfun[b]]
        E[x, J] += (Dw[row] * w) * Sr[J, beta]
    K = np.zeros((nc, T.nloc, R.nloc))
    for a in range(T.ncomp):
        fi = T.funs[a, :T.nfun[a]]
        if not ent.active[a * A:(a + 1) * A].any():
            continue
        At = St[fi].transpose(2, 0, 3, 1).reshape(nc, fi.size, nq * A)
        Bt = E[a * A:(a + 1) * A].transpose(2, 3, 0, 1).reshape(nc, nq * A, R.nloc)
        K[:, fi, :] = np.matmul(At, Bt)
    return K


# -- the numba engine -----------------------------------------------------------------------
#: Elements per batch of :func:`_term_kernel`. The innermost loops run over the elements
#: of a batch, contiguous in memory; the batch size is passed at run time (with a
#: compile-time trip count LLVM unrolls the loop into scalar code instead of vectorizing
#: it). 32 elements: about 2 MB of batch arrays in 3D.
BATCH = 32


def _term_kernel(VAL: Array, GRAD: Array, DOF: IntArray, rtab: IntArray, rdof: IntArray,
                 rnloc: IntArray, rncomp: IntArray, rperm: IntArray, rstart: IntArray,
                 rnfun: IntArray, used: BoolArray, pt: IntArray, pr: IntArray,
                 dmap: IntArray, xbm: BoolArray, D: Array, dx: Array, EB: int,
                 indices: IntArray, starts: IntArray, pseg: IntArray,
                 data: Array) -> None:  # pragma: no cover
    """The element blocks of every pair of a term on the elements of a chunk, added into
    ``data`` (compiled by :func:`_compiled`; the arguments as :func:`term_numba` passes
    them: the chunk's tables ``VAL (rows, nc, nq)``, ``GRAD (rows, dim, nc, nq)`` and
    dofs ``DOF (rows, nc)`` of all roles, role ``r`` at the rows from ``rtab[r]``,
    ``rdof[r]``; the CSR ``indices`` of the pattern and where the segments of its rows
    begin, ``starts``).

    Per batch of ``EB`` elements (the innermost index ``el`` of every batch array):
    gather every role's tables, local functions component by component (``rperm``), as
    ``S[r, beta, j, q, el]`` and its dofs; then per pair ``(pt, pr)`` the weighted
    derivative rows ``Dl[x, b, beta, q, el]`` (``dmap``: the row of ``D`` of test
    coefficient ``x``, trial slot ``(b, beta)``; ``xbm``: the ``(x, b)`` with one), per
    test component ``a`` the trial contraction ``E[alpha, q, j, el] = sum_beta Dl[(a,
    alpha), (b_j, beta)] S[r, beta, j]`` and the test one ``K[i, j, el] = sum_(alpha, q)
    S[t, alpha, i] E[alpha, q, j]``, and add ``K`` into ``data``: per row, the trial
    functions in the order of their dofs (``ORD``, sorted per element and role), each
    column found by walking the row's segment ``pseg[p]`` on from the previous one's
    position (a row's columns ascend; absent dofs, -1, are left out). The additions into
    every entry are those of stored positions, in the same order (an entry gets one per
    row of an element, the trial order does not matter)."""
    R = rnloc.shape[0]
    nc, nq = dx.shape
    A = GRAD.shape[1] + 1
    L = 1
    for r in range(R):
        L = max(L, rnloc[r])
    S = np.zeros((R, A, L, nq, EB))
    ROWS = np.full((R, L, EB), -1, dtype=np.int64)
    ORD = np.zeros((R, L, EB), dtype=np.int64)
    W = np.zeros((nq, EB))
    Dl = np.zeros((dmap.shape[1], dmap.shape[2], A, nq, EB))
    E = np.zeros((A, nq, L, EB))
    K = np.zeros((L, L, EB))
    for blk in range(0, nc, EB):
        nb = min(EB, nc - blk)
        for q in range(nq):
            for el in range(EB):
                W[q, el] = dx[blk + el, q] if el < nb else 0.0
        for r in range(R):
            if not used[r]:
                continue
            for jj in range(rnloc[r]):
                j = rperm[r, jj]
                jt = rtab[r] + j
                jd = rdof[r] + j
                for el in range(nb):
                    ROWS[r, jj, el] = DOF[jd, blk + el]
                    for q in range(nq):
                        S[r, 0, jj, q, el] = VAL[jt, blk + el, q]
                for d in range(A - 1):
                    for el in range(nb):
                        for q in range(nq):
                            S[r, d + 1, jj, q, el] = GRAD[jt, d, blk + el, q]
                for el in range(nb, EB):
                    ROWS[r, jj, el] = -1
            # the local functions of every element in the order of their dofs (stable)
            nl = rnloc[r]
            for el in range(nb):
                for k in range(nl):
                    v = k
                    cv = ROWS[r, k, el]
                    m = k - 1
                    while m >= 0 and ROWS[r, ORD[r, m, el], el] > cv:
                        ORD[r, m + 1, el] = ORD[r, m, el]
                        m -= 1
                    ORD[r, m + 1, el] = v
        for p in range(pt.shape[0]):
            t = pt[p]
            r = pr[p]
            nlt = rnloc[t]
            nlr = rnloc[r]
            # the pair's weighted derivative rows on the batch (zero where absent)
            for x in range(rncomp[t] * A):
                for b in range(rncomp[r]):
                    if not xbm[p, x, b]:
                        continue
                    for beta in range(A):
                        row = dmap[p, x, b, beta]
                        for q in range(nq):
                            for el in range(EB):
                                Dl[x, b, beta, q, el] = 0.0
                        if row >= 0:
                            for el in range(nb):
                                for q in range(nq):
                                    Dl[x, b, beta, q, el] = D[row, (blk + el) * nq + q] * W[q, el]
            for a in range(rncomp[t]):
                # trial side
                for alpha in range(A):
                    x = a * A + alpha
                    for b in range(rncomp[r]):
                        j0 = rstart[r, b]
                        j1 = j0 + rnfun[r, b]
                        for jj in range(j0, j1):
                            for q in range(nq):
                                if not xbm[p, x, b]:
                                    for el in range(EB):
                                        E[alpha, q, jj, el] = 0.0
                                elif A == 4:
                                    for el in range(EB):
                                        E[alpha, q, jj, el] = (
                                            Dl[x, b, 0, q, el] * S[r, 0, jj, q, el]
                                            + Dl[x, b, 1, q, el] * S[r, 1, jj, q, el]
                                            + Dl[x, b, 2, q, el] * S[r, 2, jj, q, el]
                                            + Dl[x, b, 3, q, el] * S[r, 3, jj, q, el])
                                elif A == 3:
                                    for el in range(EB):
                                        E[alpha, q, jj, el] = (
                                            Dl[x, b, 0, q, el] * S[r, 0, jj, q, el]
                                            + Dl[x, b, 1, q, el] * S[r, 1, jj, q, el]
                                            + Dl[x, b, 2, q, el] * S[r, 2, jj, q, el])
                                else:
                                    for el in range(EB):
                                        E[alpha, q, jj, el] = 0.0
                                    for beta in range(A):
                                        for el in range(EB):
                                            E[alpha, q, jj, el] += (Dl[x, b, beta, q, el]
                                                                    * S[r, beta, jj, q, el])
                # test side, two test functions at a time (each row of E read once for both)
                i0 = rstart[t, a]
                i1 = i0 + rnfun[t, a]
                for ii in range(i0, i1):
                    for jj in range(nlr):
                        for el in range(EB):
                            K[ii, jj, el] = 0.0
                for alpha in range(A):
                    live = False
                    for b in range(rncomp[r]):
                        live = live or xbm[p, a * A + alpha, b]
                    if not live:
                        continue
                    for ii in range(i0, i1 - 1, 2):
                        # four points per pass: K read and written once for 8 products
                        # (the sums in the same order as one point at a time)
                        for q in range(0, nq - 3, 4):
                            for jj in range(nlr):
                                for el in range(EB):
                                    e0 = E[alpha, q, jj, el]
                                    e1 = E[alpha, q + 1, jj, el]
                                    e2 = E[alpha, q + 2, jj, el]
                                    e3 = E[alpha, q + 3, jj, el]
                                    k0 = K[ii, jj, el]
                                    k0 += S[t, alpha, ii, q, el] * e0
                                    k0 += S[t, alpha, ii, q + 1, el] * e1
                                    k0 += S[t, alpha, ii, q + 2, el] * e2
                                    k0 += S[t, alpha, ii, q + 3, el] * e3
                                    K[ii, jj, el] = k0
                                    k1 = K[ii + 1, jj, el]
                                    k1 += S[t, alpha, ii + 1, q, el] * e0
                                    k1 += S[t, alpha, ii + 1, q + 1, el] * e1
                                    k1 += S[t, alpha, ii + 1, q + 2, el] * e2
                                    k1 += S[t, alpha, ii + 1, q + 3, el] * e3
                                    K[ii + 1, jj, el] = k1
                        for q in range(nq - nq % 4, nq):
                            for jj in range(nlr):
                                for el in range(EB):
                                    e = E[alpha, q, jj, el]
                                    K[ii, jj, el] += S[t, alpha, ii, q, el] * e
                                    K[ii + 1, jj, el] += S[t, alpha, ii + 1, q, el] * e
                    if (i1 - i0) % 2:
                        ii = i1 - 1
                        for q in range(nq):
                            for jj in range(nlr):
                                for el in range(EB):
                                    K[ii, jj, el] += S[t, alpha, ii, q, el] * E[alpha, q, jj, el]
            # scatter (a test function's block row at a time: K[ii] stays in cache)
            seg = pseg[p]
            for ii in range(nlt):
                for el in range(nb):
                    row = ROWS[t, ii, el]
                    if row < 0:
                        continue
                    lo = starts[seg, row]
                    for k in range(nlr):
                        jj = ORD[r, k, el]
                        c = ROWS[r, jj, el]
                        if c < 0:
                            continue
                        while indices[lo] < c:      # the columns ascend: walk on
                            lo += 1
                        data[lo] += K[ii, jj, el]


@functools.cache
def _compiled() -> dict[str, Callable[..., Any]]:
    """The compiled kernels ``{name: function}`` (numba, cached on disk)."""
    import numba

    jit = numba.njit(cache=True, fastmath=False, nogil=True)
    return {"term": jit(_term_kernel)}


class TermTables:
    """The role tables of one term as the compiled kernel takes them: the distinct bases
    of its roles (the ``u`` and ``v`` traces of a subdomain share one), the rows of each
    role in their concatenation (:meth:`chunk`) and padded per-role index arrays."""

    def __init__(self, tables: dict[str, RoleTable]) -> None:
        self.roles = list(tables)
        self.index = {r: k for k, r in enumerate(self.roles)}
        ts = [tables[r] for r in self.roles]
        self.bases: list[RoleTable] = []
        rtab: list[int] = []
        start: dict[tuple[int, int], int] = {}
        for t in ts:
            key = (id(t.val), id(t.grad))
            if key not in start:
                start[key] = sum(b.nloc for b in self.bases)
                self.bases.append(t)
            rtab.append(start[key])
        self.tables = ts
        self.rtab = np.array(rtab, dtype=np.int64)
        self.rdof = np.concatenate([[0], np.cumsum([t.nloc for t in ts])[:-1]]).astype(np.int64)
        L = max(t.nloc for t in ts)
        C = max(t.ncomp for t in ts)
        self.nloc = np.array([t.nloc for t in ts], dtype=np.int64)
        self.ncomp = np.array([t.ncomp for t in ts], dtype=np.int64)
        self.perm = np.zeros((len(ts), L), dtype=np.int64)
        self.start = np.zeros((len(ts), C), dtype=np.int64)
        self.nfun = np.zeros((len(ts), C), dtype=np.int64)
        for k, t in enumerate(ts):
            self.perm[k, :t.nloc] = t.perm
            self.start[k, :t.ncomp] = t.start
            self.nfun[k, :t.ncomp] = t.nfun
        self.A = 1 + ts[0].dim
        self.maxcomp = C

    def chunk(self, cells: IntArray) -> tuple[Array, Array, IntArray]:
        """The tables ``VAL (rows, nc, nq)``, ``GRAD (rows, dim, nc, nq)`` of the distinct
        bases and the dofs ``DOF (rows, nc)`` of every role on the elements ``cells`` (an
        index array; copies, a few MB per chunk)."""
        nc = len(cells)
        VAL = np.concatenate([np.broadcast_to(b.val, (b.nloc, nc, b.val.shape[2]))
                              if b.vstride == 0 else b.val[:, cells] for b in self.bases])
        GRAD = np.concatenate([b.grads(cells) for b in self.bases])
        DOF = np.concatenate([t.dofs[:, cells] for t in self.tables])
        return VAL, GRAD, DOF


def term_numba(TT: TermTables, pairs: Sequence[tuple[str, str, Entries, int]], D: Array,
               dx: Array, cells: IntArray, indices: IntArray, starts: IntArray,
               data: Array) -> None:
    """Add the element blocks of the pairs ``[(test role, trial role, Entries,
    segment)]`` of one term on the elements ``cells`` (an index array, the order of the
    chunk's points in ``D``) into ``data`` (numba): the local entry ``(i, j)`` of a
    pair's block goes to the position of its column among the columns of its row's
    ``segment``, from ``indices[starts[segment, row]]`` on in the CSR pattern's column
    indices (:class:`~skporo.fem.pattern.Pattern`), found there (nothing stored per
    local entry); entries of absent dofs are left out."""
    if not pairs:
        return
    A, C, P = TT.A, TT.maxcomp, len(pairs)
    dmap = np.full((P, C * A, C, A), -1, dtype=np.int64)
    pt = np.empty(P, dtype=np.int64)
    pr = np.empty(P, dtype=np.int64)
    pseg = np.empty(P, dtype=np.int64)
    for k, (tr, ro, ent, seg) in enumerate(pairs):
        pt[k], pr[k], pseg[k] = TT.index[tr], TT.index[ro], seg
        dmap[k, ent.x, ent.b, ent.beta] = ent.row
    xbm = (dmap >= 0).any(axis=3)
    used = np.zeros(len(TT.roles), dtype=np.bool_)
    used[pt] = True
    used[pr] = True
    VAL, GRAD, DOF = TT.chunk(cells)
    _compiled()["term"](VAL, GRAD, DOF, TT.rtab, TT.rdof, TT.nloc, TT.ncomp, TT.perm,
                        TT.start, TT.nfun, used, pt, pr, dmap, xbm, D,
                        np.ascontiguousarray(dx[cells]), BATCH, indices, starts, pseg,
                        data)
