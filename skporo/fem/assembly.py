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

import numpy as np
import scipy.sparse as sps

H = 1e-30


def _slots(ncomp):
    """Scalar input slots of a trace: ('val', c) and ('grad', c, d)."""
    return [("val", c) for c in range(ncomp)] + [("grad", c, d) for c in range(ncomp)
                                                 for d in range(2)]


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
    """Assembles ``R(x)`` and ``dR/dx`` over a list of :class:`Term` objects."""

    def __init__(self, terms, size):
        self.terms, self.size = terms, size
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
    def _local_blocks(self, term, x, level):
        """Local Jacobian blocks ``{(test role, trial role): K (ne, nloc_test, nloc_trial)}``
        and the integrand's (real) output at ``x``."""
        U = term.evaluate_inputs(x)
        C = term.coefficients(level)
        dx = term.domain.dx
        parts = {}    # (test role, trial role) -> [(W, phi)] over the input slots
        if term.tangent is not None:
            base, dout = term.tangent(U, C, level)
            for (trole, role, slot), (dval, dgrad) in dout.items():
                tr = term.domain.traces[role]
                phi = tr.val[:, slot[1]] if slot[0] == "val" else tr.grad[:, slot[1], slot[2]]
                W = _test_project(term.domain.traces[trole], dval, dgrad, dx)
                parts.setdefault((trole, role), []).append((W, phi))
            return self._element_blocks(parts), base
        base = term.integrand(U, C, level)
        for role in term.inputs:
            tr = term.domain.traces[role]
            val, grad = U[role]
            ncomp = val.shape[0]
            for slot in _slots(ncomp):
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
                    W = _test_project(term.domain.traces[trole], dval, dgrad, dx)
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

    def _build_pattern(self, x, level):
        """Find the structural couplings with a random probe state and build the CSR."""
        rng = np.random.default_rng(0)
        r = rng.standard_normal(x.size)
        probe = x * (1 + 1e-3 * r) + 1e-9 * r
        rows, cols, self._keys = [], [], []
        for ti, term in enumerate(self.terms):
            blocks, _ = self._local_blocks(term, probe, level)
            for (trole, role) in sorted(blocks):
                dt = term.domain.traces[trole].dofs   # (nloc_t, ne)
                dr = term.domain.traces[role].dofs    # (nloc_r, ne)
                r = np.broadcast_to(dt.T[:, :, None], (dt.shape[1], dt.shape[0], dr.shape[0]))
                c = np.broadcast_to(dr.T[:, None, :], r.shape)
                self._keys.append((ti, trole, role))
                rows.append(r.ravel())
                cols.append(c.ravel())
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        ok = (rows >= 0) & (cols >= 0)
        diag = np.arange(self.size)
        key = (np.concatenate([rows[ok], diag]).astype(np.int64) * self.size
               + np.concatenate([cols[ok], diag]))
        ukey, inv = np.unique(key, return_inverse=True)
        self.indices = (ukey % self.size).astype(np.int32)
        self.indptr = np.searchsorted(ukey // self.size, np.arange(self.size + 1)).astype(np.int32)
        self._ok = ok
        self._pos = inv[:ok.sum()]
        self.nnz = ukey.size
        self._pattern_built = True

    def jacobian(self, x, level):
        """Return ``(R, K)`` at the time level ``level``, ``K`` the CSR Jacobian (fixed
        pattern)."""
        if not self._pattern_built:
            self._build_pattern(x, level)
        R = np.zeros(self.size)
        blocks = {}
        for ti, term in enumerate(self.terms):
            b, base = self._local_blocks(term, x, level)
            self._scatter_vec(R, term, base)
            blocks.update({(ti, tr, ro): K for (tr, ro), K in b.items()})
        missing = set(blocks) - set(self._keys)
        if missing:
            raise RuntimeError(f"Jacobian couplings outside the probed pattern: {sorted(missing)}")
        parts = []
        for key in self._keys:
            K = blocks.get(key)
            if K is None:
                term = self.terms[key[0]]
                dt, dr = term.domain.traces[key[1]].dofs, term.domain.traces[key[2]].dofs
                K = np.zeros((dt.shape[1], dt.shape[0], dr.shape[0]))
            parts.append(K.ravel())
        vals = np.concatenate(parts)[self._ok]
        data = np.bincount(self._pos, weights=vals, minlength=self.nnz)
        K = sps.csr_matrix((data, self.indices, self.indptr), shape=(self.size, self.size))
        return R, K
