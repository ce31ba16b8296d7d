"""Residual and consistent Jacobian assembly from pointwise integrands.

An integrand (see :mod:`skporo.model.equations`) maps input traces to test coefficients. The
residual is ``R_i = sum_q dx (c_val . phi_i + c_grad : Grad phi_i)``. The Jacobian is
the exact derivative of that, built at quadrature-point level by complex-step
differentiation: each scalar input slot (a component of a value or of a reference
gradient) is perturbed by ``i h`` (``h = 1e-30``), and ``Im(c) / h`` is the derivative to
machine precision (no subtractive cancellation), so the Jacobian is consistent, not
approximate. The sparsity pattern is fixed (reference mesh), found once, and every
Jacobian fills the same CSR data array.
"""

from __future__ import annotations

import itertools

import numpy as np
import scipy.sparse as sps

H = 1e-30


def _slots(ncomp, dim):
    """Scalar input slots of a trace: ('val', c) and ('grad', c, d), ``d < dim``."""
    return [("val", c) for c in range(ncomp)] + [("grad", c, d) for c in range(ncomp)
                                                 for d in range(dim)]


def _test_project(tr, cval, cgrad, dx):
    """The integrand against each local test function, per quadrature point (weighted):
    ``(nloc, ne, nq)``."""
    out = 0.0
    if cval is not None:
        out = out + np.einsum("ceq,jceq->jeq", cval, tr.val)
    if cgrad is not None:
        out = out + np.einsum("cdeq,jcdeq->jeq", cgrad, tr.grad)
    return out * dx


class Term:
    """One integration domain with its integrand ``f(U, C, level) -> {test role: (cval,
    cgrad)}``, a coefficient function ``coefficients(level) -> C`` (histories, sources,
    normals) and the trace roles it reads (``inputs``). ``level`` is the time level being
    solved for (:class:`skporo.solver.bdf.TimeLevel`: ``t``, ``c``, histories), passed
    to both. An optional ``tangent(U, C, level) -> (out, dout)`` gives the integrand and
    its derivatives per input slot directly (a compiled kernel,
    :mod:`skporo.model.kernels`; ``dout[(test role, trial role, slot)] = (dval, dgrad)``,
    absent keys zero); without it the Jacobian is built by complex steps."""

    def __init__(self, domain, integrand, coefficients, inputs, tangent=None):
        self.domain, self.integrand, self.coefficients = domain, integrand, coefficients
        self.inputs = list(inputs)
        self.tangent = tangent

    def evaluate_inputs(self, x):
        return {r: self.domain.traces[r].evaluate(x) for r in self.inputs}


class Assembler:
    """Assembles ``R(x)`` and ``dR/dx`` over a list of :class:`Term` objects.

    ``diagonal``: the pattern holds every diagonal entry (a direct solver wants them);
    a distributed run (:mod:`skporo.parallel`) assembles only its part's couplings and
    adds the diagonal of its own rows itself."""

    def __init__(self, terms, size, diagonal: bool = True):
        self.terms, self.size = terms, size
        self.diagonal = diagonal
        self._pattern_built = False

    # -- residual -----------------------------------------------------------------------
    def residual(self, x, level):
        """``R(x)`` at the time level ``level``."""
        R = np.zeros(self.size)
        for term in self.terms:
            U = term.evaluate_inputs(x)
            out = term.integrand(U, term.coefficients(level), level)
            self._scatter_vec(R, term, out)
        return R

    def _scatter_vec(self, R, term, out):
        dx = term.domain.dx
        for role, (cval, cgrad) in out.items():
            R += term.domain.traces[role].project(cval, cgrad, dx)

    # -- Jacobian -----------------------------------------------------------------------
    def _local_blocks(self, term, U, C, level, cells=slice(None)):
        """Local Jacobian blocks ``{(test role, trial role): K (ne, nloc_test, nloc_trial)}``
        and the integrand's (real) output on the elements ``cells`` of the domain, from
        the inputs ``U`` and coefficients ``C`` restricted to them."""
        dx = term.domain.dx[cells]
        local = {r: _Local(tr, cells) for r, tr in term.domain.traces.items()}
        parts = {}    # (test role, trial role) -> [(W, phi)] over the input slots
        if term.tangent is not None:
            base, dout = term.tangent(U, C, level)
            for (trole, role, slot), (dval, dgrad) in dout.items():
                tr = local[role]
                phi = tr.val[:, slot[1]] if slot[0] == "val" else tr.grad[:, slot[1], slot[2]]
                W = _test_project(local[trole], dval, dgrad, dx)
                parts.setdefault((trole, role), []).append((W, phi))
            return self._element_blocks(parts), base
        base = term.integrand(U, C, level)
        for role in term.inputs:
            tr = local[role]
            val, grad = U[role]
            ncomp = val.shape[0]
            for slot in _slots(ncomp, grad.shape[1]):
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
                    W = _test_project(local[trole], dval, dgrad, dx)
                    parts.setdefault((trole, role), []).append((W, phi))
        return self._element_blocks(parts), base

    @staticmethod
    def _element_blocks(parts):
        """``{(test, trial): K (ne, ni, nj)}`` from the per-slot ``(W, phi)`` lists."""
        blocks = {}
        for key, ps in parts.items():
            # K[e, i, j] = sum over slots and points of W[i, e, q] phi[j, e, q]: one batched
            # matrix product with the slots stacked along the point axis
            W = np.concatenate([w for w, _ in ps], axis=-1)        # (ni, ne, S nq)
            P = np.concatenate([ph for _, ph in ps], axis=-1)      # (nj, ne, S nq)
            blocks[key] = np.matmul(W.transpose(1, 0, 2), P.transpose(1, 2, 0))
        return blocks

    def _chunked(self, term, x, level):
        """``(cells, blocks, base)`` over chunks of :data:`CHUNK_POINTS` quadrature points
        of the term's domain: the element blocks of a whole subdomain at n = 128 would
        take gigabytes at once."""
        U = term.evaluate_inputs(x)
        C = term.coefficients(level)
        shape = term.domain.dx.shape
        for cells in _chunks(*shape):
            Uc = {r: (_restrict(v, cells, shape), _restrict(g, cells, shape))
                  for r, (v, g) in U.items()}
            Cc = {k: _restrict(c, cells, shape) for k, c in C.items()}
            blocks, base = self._local_blocks(term, Uc, Cc, level, cells)
            yield cells, blocks, base

    def _build_pattern(self, x, level):
        """Find the structural couplings with a random probe state and build the CSR:
        ``indices``/``indptr`` (int32) and, per block key, the position in ``data`` of
        every local entry (:meth:`_positions`)."""
        rng = np.random.default_rng(0)
        r = rng.standard_normal(x.size)
        probe = x * (1 + 1e-3 * r) + 1e-9 * r
        present = set()
        for ti, term in enumerate(self.terms):
            # the couplings are the integrand's, the same on every element: the first
            # chunk shows them (a coupling outside the pattern would be an error below)
            for _, blocks, _ in itertools.islice(self._chunked(term, probe, level), 1):
                present.update((ti, tr, ro) for tr, ro in blocks)
        self._keys = sorted(present)
        # the pattern: the union of every block's couplings and the diagonal, built block
        # by block (one coordinate list of all blocks would take gigabytes at n = 128)
        n = self.size
        P = (sps.identity(n, format="csr", dtype=np.int32) if self.diagonal
             else sps.csr_matrix((n, n), dtype=np.int32))
        self._offsets, start = {}, 0
        for key in self._keys:
            r, c, ok = self._block_coordinates(key)
            P = P + sps.csr_matrix((np.ones(np.count_nonzero(ok), dtype=np.int32),
                                    (r[ok], c[ok])), shape=(n, n))
            self._offsets[key] = (start, r.size // self.terms[key[0]].domain.dx.shape[0])
            start += r.size
        P.sort_indices()
        self.nnz = P.nnz
        self.indices = P.indices.astype(np.int32)
        self.indptr = P.indptr.astype(np.int32)
        del P
        # position in ``data`` of every local entry, kept as its offset in its row (the
        # smallest unsigned type that holds the longest row: uint8 here, a quarter of
        # int32 positions, 182 -> 46 MB at n = 128): a search among the sorted (row,
        # col) keys of the pattern
        keys = (np.repeat(np.arange(n, dtype=np.int64), np.diff(self.indptr)) * n
                + self.indices)
        longest = int(np.diff(self.indptr).max(initial=0))
        dtype = next(t for t in (np.uint8, np.uint16, np.uint32) if longest <= np.iinfo(t).max)
        self._off = np.zeros(start, dtype=dtype)
        self._complete = {}
        for key in self._keys:
            r, c, ok = self._block_coordinates(key)
            s0, _ = self._offsets[key]
            pos = np.searchsorted(keys, r[ok].astype(np.int64) * n + c[ok])
            off = np.zeros(r.size, dtype=np.int64)
            off[ok] = pos - self.indptr[r[ok]]
            self._off[s0:s0 + r.size] = off
            self._complete[key] = bool(ok.all())
        del keys
        self._pattern_built = True

    def _positions(self, key, cells):
        """Positions in the CSR ``data`` of the local entries of block ``key`` on the
        elements ``cells`` (element-major, as the block ``(nc, ni, nj)``): the row's
        start plus the stored offset; entries of absent dofs go to the dummy slot
        ``nnz``."""
        start, per = self._offsets[key]
        off = self._off[start + cells.start * per:start + cells.stop * per]
        term = self.terms[key[0]]
        dt = term.domain.traces[key[1]].dofs[:, cells]     # (ni, nc)
        rows = dt.T[:, :, None]                              # (nc, ni, 1)
        pos = self.indptr[np.maximum(rows, 0)] + off.reshape(rows.shape[0], rows.shape[1], -1)
        if not self._complete[key]:
            dr = term.domain.traces[key[2]].dofs[:, cells]
            pos[(rows < 0) | (dr.T[:, None, :] < 0)] = self.nnz
        return pos.ravel()

    def _block_coordinates(self, key):
        """Global (row, column) of every local entry of a block, element-major like the
        block ``(ne, ni, nj)``, and where both are dofs."""
        term = self.terms[key[0]]
        dt = term.domain.traces[key[1]].dofs   # (nloc_t, ne)
        dr = term.domain.traces[key[2]].dofs   # (nloc_r, ne)
        r = np.broadcast_to(dt.T[:, :, None], (dt.shape[1], dt.shape[0], dr.shape[0])).ravel()
        c = np.broadcast_to(dr.T[:, None, :], (dt.shape[1], dt.shape[0], dr.shape[0])).ravel()
        return r, c, (r >= 0) & (c >= 0)

    def jacobian(self, x, level):
        """Return ``(R, K)`` at the time level ``level``, ``K`` the CSR Jacobian (fixed
        pattern), assembled chunk by chunk of elements into one data array."""
        if not self._pattern_built:
            self._build_pattern(x, level)
        R = np.zeros(self.size)
        data = np.zeros(self.nnz + 1)          # the last slot collects absent dofs
        for ti, term in enumerate(self.terms):
            bases = []
            for cells, blocks, base in self._chunked(term, x, level):
                bases.append((cells, base))
                for (tr, ro), K in blocks.items():
                    if (ti, tr, ro) not in self._offsets:
                        raise RuntimeError(f"Jacobian coupling {(ti, tr, ro)} outside the "
                                           "probed pattern")
                    np.add.at(data, self._positions((ti, tr, ro), cells), K.ravel())
            self._scatter_vec(R, term, _joined(term.domain, bases))
        K = sps.csr_matrix((data[:self.nnz], self.indices, self.indptr),
                           shape=(self.size, self.size))
        return R, K


#: Quadrature points per chunk of the Jacobian assembly (memory ~ 1 kB per point).
CHUNK_POINTS = 1 << 16


def _chunks(ne, nq, points=None):
    """Slices of whole elements with about ``points`` quadrature points each."""
    step = max(1, (CHUNK_POINTS if points is None else points) // max(nq, 1))
    return [slice(i, min(i + step, ne)) for i in range(0, ne, step)]


def _restrict(a, cells, shape):
    """``a`` on the elements ``cells`` if it is per quadrature point (trailing axes
    ``shape = (ne, nq)``); constants pass through."""
    if isinstance(a, np.ndarray) and a.ndim >= 2 and a.shape[-2:] == shape:
        return a[..., cells, :]
    return a


class _Local:
    """The dense basis values of a :class:`~skporo.fem.discretization.Trace` on some
    elements."""

    def __init__(self, trace, cells):
        self.val, self.grad = trace.local(cells)


def _joined(domain, bases):
    """The integrand outputs of the chunks of a domain as one output over all elements
    (``{role: (cval, cgrad)}``, each broadcast to the trace's full shape)."""
    if len(bases) == 1:
        return bases[0][1]
    out = {}
    for role in bases[0][1]:
        tr = domain.traces[role]
        joined = []
        for i, shape in ((0, tr.val_shape), (1, tr.grad_shape)):
            if bases[0][1][role][i] is None:
                joined.append(None)
                continue
            joined.append(np.concatenate(
                [np.broadcast_to(b[role][i], shape[:-2] + (c.stop - c.start, shape[-1]))
                 for c, b in bases], axis=-2))
        out[role] = tuple(joined)
    return out
