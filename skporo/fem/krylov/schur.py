"""The Schur-complement approximations of the pressures and multipliers (:class:`_Schur`)
and their solvers: exact LU (:class:`_SchurLU`) or one V-cycle of smoothed aggregation
(:class:`_SchurAMG`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, cast

import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla

from .amg import _vcycle
from .sparse import _csr_bytes, _drop_zeros, double, row_view

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping, Sequence

    from ...typing import Array, BoolArray, IntArray


#: Smallest and largest mass fraction the ``harmonic`` Schur approximation uses: the
#: parts ``C (theta D)^{-1} B^T`` and ``C ((1 - theta) D)^{-1} B^T`` stay within 1e8 of
#: the diagonal's ``C D^{-1} B^T`` (a factorization's backward error of 1e-8 relative).
THETA_MIN = 1e-8

#: While every fluid block's median mass fraction is at least this (Darcy drag and
#: inertia dominate the viscosity at the element scale) the fluid part is the plain
#: ``C_v D_v^{-1} B_v^T``, within ``1 / theta`` (2) of the harmonic form on every mode;
#: otherwise (a Brinkman or Stokes fluid somewhere) it takes the harmonic form as the
#: solid's, one part for all fluid blocks (measured on the viscous variant, n = 16: 24
#: iterations plain, 21 harmonic at dt = 1e-3 s, 38 and 27 at 1e-2 s; one part per
#: block: 26 and 29).
FLUID_PLAIN_THETA = 0.5



class _SchurLU:
    """The exact sparse LU (SuperLU, ordering ``permc``) of the Schur approximation."""

    def __init__(self, S: sps.spmatrix, permc: str) -> None:
        self.lu = spla.splu(sps.csc_matrix(S), permc_spec=permc)
        self.solve: Callable[[Array], Array] = self.lu.solve

    def stored_bytes(self) -> int:
        """The factors (12 B per nonzero) and their permutations."""
        return 12 * self.lu.nnz + 16 * self.lu.shape[0]


#: Strength-of-connection threshold of the Schur approximation's aggregation: its rows
#: (pressure to pressure through the velocity's stencil, two rings of P1 nodes) are
#: all strong. Measured on the two cubes, n = 8 (GMRES to 1e-6): 33 iterations with
#: 0 (against 31 with the exact LU), 37 with 0.05 (and operator complexity 11 against
#: 1.05), 41 with 0.25.
SCHUR_AMG_THETA = 0.0

#: Largest coarsest level of the Schur approximation's hierarchy (factorized exactly).
SCHUR_AMG_COARSE = 300


class _SchurAMG:
    """One V-cycle of smoothed-aggregation AMG (pyamg, symmetric Gauss-Seidel, constant
    near-nullspace per kind of row) on the Schur approximation ``S`` with its rows
    of negative diagonal negated: the approximation ``-C D^{-1} B^T`` is negative
    (semi)definite, and the ``harmonic`` form's augmented matrix ``[[-(S_r + E), E],
    [-E, E + S_m]]`` (class docstring of :class:`_Schur`) is, with its first block row
    negated, ``[[S_r + E, -E], [-E, E + S_m]]``: (nearly, up to ``C != B``) symmetric
    positive definite, the sum of two Laplacian-like parts and ``[[E, -E], [-E, E]]``.
    A fixed linear map (the outer GMRES needs no flexible variant)."""

    def __init__(self, S: sps.spmatrix) -> None:
        import pyamg

        S = sps.csr_matrix(S)
        d = S.diagonal()
        self.sign = np.where(d < 0, -1.0, 1.0)
        A = sps.diags(self.sign) @ S
        A = _drop_zeros(A)
        A.sort_indices()
        n = A.shape[0]
        # constant near-nullspace of the pressure rows and of the augmented rows
        kinds = (d < 0).astype(int)
        B = np.column_stack([(kinds == k).astype(float) for k in (0, 1) if (kinds == k).any()])
        self._ml = pyamg.smoothed_aggregation_solver(
            A, B=B, strength=("symmetric", {"theta": SCHUR_AMG_THETA}),
            max_coarse=SCHUR_AMG_COARSE, coarse_solver="splu")
        self._ml.solve(np.zeros(n), maxiter=1, tol=1e-300)   # the coarse LU now

    def solve(self, r: Array) -> Array:
        return _vcycle(self._ml, 0, self.sign * r)

    def stored_bytes(self) -> int:
        """Every level's matrix and transfer operators."""
        return sum(_csr_bytes(lv.A) + _csr_bytes(getattr(lv, "P", None))
                   + _csr_bytes(getattr(lv, "R", None)) for lv in self._ml.levels)




#: ``schur_solver="auto"``: AMG (:class:`_SchurAMG`) in 3D from this many unknowns of the
#: Schur approximation (the augmented matrix's, for ``harmonic``), exact LU below and in
#: 2D. Measured on the two cubes (``harmonic``, GMRES to 1e-6, Newton's first system):
#: n = 4, 8, 12 (525, 2 997, 8 957 unknowns): 27, 31, 31 iterations with the LU, whose
#: factors take 1.3, 28.5, 347 MB (growing as N^(4/3)), 29, 33, 34 with AMG in 0.3, 2.3,
#: 7.6 MB, the preconditioner's build at n = 12 11 s against 35 s. In 2D the LU's fill
#: is N log N (66 MB at n = 64, 361 MB at n = 128) while the hierarchy of the P1-P1
#: two-ring stencil is dense (operator complexity 12 to 18) and weak: 43 to 49
#: iterations against 25 at n = 64.
SCHUR_AMG_MIN = 2_000


def schur_method(solver: str, size: int, dim: int = 3) -> str:
    """``"lu"`` or ``"amg"``: how ``schur_solver = solver`` solves a Schur approximation of
    ``size`` unknowns in ``dim`` dimensions (``auto``: AMG in 3D from
    :data:`SCHUR_AMG_MIN`)."""
    if solver == "auto":
        return "amg" if dim == 3 and size >= SCHUR_AMG_MIN else "lu"
    return solver




def _node_coupling(K: sps.csr_matrix, blocks: Mapping[str, slice], umom: Sequence[str],
                   vmom: Sequence[str],
                   nodes: Mapping[str, IntArray | None] | None) -> sps.csr_matrix:
    """The coupling ``A_vu`` of the fluid rows to ``u`` (rows: the ``v`` blocks in
    ``vmom`` order, columns: the ``u`` block), kept at the same node only where ``nodes``
    (``v`` block name -> the ``u``-block index of each dof, or None) has every block:
    with ``A_vv`` and ``A_vu`` mass matrices of one basis (Darcy drag, the fluid's
    inertia), ``A_vv^{-1} A_vu`` is about ``diag(A_vv)^{-1}`` times the same-node
    entries, and ``X`` keeps the stencil of ``C_u`` (measured on the paper's case,
    n = 16: the same iteration counts as the whole ``A_vu``, 22 % less fill in the Schur
    factors)."""
    (u,) = umom
    su = blocks[u]
    if nodes is None or any(nodes.get(nm) is None for nm in vmom):
        iv = np.concatenate([np.arange(blocks[nm].start, blocks[nm].stop) for nm in vmom])
        return double(_drop_zeros(K[iv][:, su]))
    rows: list[IntArray] = []
    cols: list[IntArray] = []
    vals: list[Array] = []
    off = 0
    for nm in vmom:
        sv, nd = blocks[nm], cast("IntArray", nodes[nm])
        Kv = row_view(K, sv)                   # (not K[sv]: a copy of the rows)
        vals.append(np.asarray(Kv[np.arange(nd.size), su.start + nd]).ravel())
        rows.append(off + np.arange(nd.size))
        cols.append(nd)
        off += nd.size
    nu = su.stop - su.start
    M = sps.csr_matrix((double(np.concatenate(vals)),
                        (np.concatenate(rows), np.concatenate(cols))), shape=(off, nu))
    return _drop_zeros(M)



class _Schur:
    """The factorized Schur-complement approximation ``S`` (module docstring; it keeps
    the identity rows of constrained pressures as they are).

    ``"lumped"``: when the solid part's target ``C_u A_uu^{-1} B_u^T`` has the constant
    pressure in its kernel (``B_u^T 1 = 0``: the displacement prescribed on the whole
    outer boundary, so a common constant added to every pressure exerts no force on the
    solid), its lumped diagonal ``E`` does not, and ``S`` would overestimate the true
    Schur complement on that mode by a large factor (measured 45 on the paper's case);
    ``E`` is then replaced by its ``E``-orthogonal projection off the constant,
    ``E - E 1 1^T E / (1^T E 1)`` (a rank-one update, applied by Sherman-Morrison).

    ``"harmonic"``: each part ``C A_bb^{-1} B_b^T`` (solid: ``C = X``, the block
    triangle's row; fluid: ``C_v``) as ``H = (S_m^{-1} + E_k^{-1})^{-1}`` with
    ``S_m = C (theta D)^{-1} B^T`` (the mass part of the diagonal ``D``) and ``E_k =
    diag(C ((1 - theta) D)^{-1} B^T)`` (its stiffness part, lumped), on the rows where
    ``E_k`` is not zero. ``H`` is not sparse, but ``S = Z - S_rest - P^T H P`` is the
    Schur complement of the sparse augmented matrix ``[[Z - S_rest - P^T E_k P,
    P^T E_k], [-E_k P, E_k + S_m]]`` (one more unknown per such row: ``a = (E_k +
    S_m)^{-1} E_k z``, ``H z = E_k (z - a)``), which is factorized instead. ``H 1 = 0``
    where ``S_m 1 = 0``: the constant pressure needs no deflation. In ``X = C_u - C_v
    D_v^{-1} A_vu`` the coupling ``A_vu`` (drag and the fluid's share of the solid
    velocity, a mass matrix like ``A_vv``'s) is kept at the same node only, where
    ``nodes`` (the ``u`` dof of each ``v`` dof) gives it (:func:`_node_coupling`).
    """

    def __init__(self, K: sps.csr_matrix, blocks: Mapping[str, slice], mom: Sequence[str],
                 con: Sequence[str], kind: str, isdec: BoolArray,
                 theta: Mapping[str, Array] | None = None,
                 nodes: Mapping[str, IntArray | None] | None = None, solver: str = "lu",
                 dim: int = 3) -> None:
        def cat(names: Sequence[str]) -> IntArray:
            return np.concatenate([np.arange(blocks[nm].start, blocks[nm].stop)
                                   for nm in names])

        umom = [nm for nm in mom if nm.split(":")[0] == "u"]
        vmom = [nm for nm in mom if nm.split(":")[0] == "v"]
        iu, iv, ic = cat(umom), cat(vmom), cat(con)
        D = double(K.diagonal())                # (the values of K may be float32)
        Du, Dv = sps.diags(1.0 / D[iu]), sps.diags(1.0 / D[iv])
        Kc = double(_drop_zeros(K[ic]))
        Cu, Cv = Kc[:, iu], Kc[:, iv]
        Kcol = double(_drop_zeros(K[:, ic]))
        But, Bvt = Kcol[iu], Kcol[iv]
        Z = Kc[:, ic]
        del Kc, Kcol        # (their parts are copies: not held through the AMG setup)
        self.u: Array | None = None
        self.m = ic.size
        self.harmonic_rows = 0
        if kind == "selfp":
            S = Z - Cu @ Du @ But - Cv @ Dv @ Bvt
        elif kind == "harmonic":
            theta = cast("Mapping[str, Array]", theta)     # given for this kind
            X = _drop_zeros(Cu - Cv @ Dv @ _node_coupling(K, blocks, umom, vmom, nodes))
            parts = [(X, But, D[iu], np.concatenate([theta[nm] for nm in umom]))]
            if any(np.median(theta[nm][~isdec[blocks[nm]]]) < FLUID_PLAIN_THETA
                   for nm in vmom if (~isdec[blocks[nm]]).any()):
                parts.append((Cv, Bvt, D[iv], np.concatenate([theta[nm] for nm in vmom])))
                rest = Z
            else:
                rest = Z - Cv @ Dv @ Bvt
            S = self._augmented(rest, parts)
        else:
            Gu = Du @ But
            X = Cu - Cv @ Dv @ double(_drop_zeros(K[iv][:, iu]))
            solid = np.asarray(X.multiply(Gu.T.tocsr()).sum(axis=1)).ravel()
            S = Z - sps.diags(solid) - Cv @ Dv @ Bvt
            kinds = np.concatenate([np.full(blocks[nm].stop - blocks[nm].start,
                                            nm.split(":")[0]) for nm in con])
            c = ((kinds == "p") & ~isdec[ic]).astype(float)
            u = solid * c
            alpha = float(c @ u)
            kernel = np.abs(But @ c).sum() <= 1e-12 * (abs(But) @ c).sum()
            if kernel and c.any() and alpha != 0.0 and np.isfinite(alpha):
                self.u, self.alpha = u, alpha
        # the blocks and parts are not held through the factorization or AMG setup
        Cu = Cv = But = Bvt = Z = X = Gu = rest = None  # noqa: F841
        parts = []  # noqa: F841
        self.size = S.shape[0]
        self.method = schur_method(solver, self.size, dim)
        self.inverse: _SchurAMG | _SchurLU
        if self.method == "amg":
            self.inverse = _SchurAMG(S)
        else:
            self.inverse = _SchurLU(S, "MMD_AT_PLUS_A" if kind == "harmonic" else "COLAMD")
        del S
        if self.u is not None:
            self.s = self.inverse.solve(self.u)
            self.den = self.alpha + float(self.u @ self.s)

    def _augmented(self, rest: Any, parts: Sequence[tuple[Any, Any, Array, Array]]) -> Any:
        """The augmented matrix of the ``harmonic`` form (class docstring): ``rest``
        (``Z`` minus the parts taken whole) and per part ``(C, B^T, D, theta)``."""
        m = self.m
        top: list[Any] = [rest]
        cols: list[Any] = []
        lower: list[tuple[Any, Any]] = []
        for C, Bt, d, th in parts:
            th = np.clip(th, THETA_MIN, 1.0 - THETA_MIN)
            Sm = C @ sps.diags(1.0 / (th * d)) @ Bt
            Gk = (sps.diags(1.0 / ((1.0 - th) * d)) @ Bt).T.tocsr()
            E = np.asarray(_drop_zeros(C).multiply(Gk).sum(axis=1)).ravel()
            J = np.nonzero(E != 0)[0]
            P = sps.csr_matrix((np.ones(J.size), (np.arange(J.size), J)), shape=(J.size, m))
            EJ = sps.diags(E[J])
            top.append(-(P.T @ EJ @ P))
            cols.append(P.T @ EJ)
            lower.append((-(EJ @ P), EJ + P @ Sm @ P.T))
            self.harmonic_rows += J.size
        k = len(parts)
        grid: list[list[Any]] = [[sum(top[1:], top[0])] + cols]
        for i, (left, diag) in enumerate(lower):
            grid.append([left] + [diag if j == i else None for j in range(k)])
        return sps.bmat(grid, format="csc")

    def stored_bytes(self) -> int:
        """Memory [B] of the factors or the AMG hierarchy."""
        return self.inverse.stored_bytes()

    def solve(self, r: Array) -> Array:
        if self.size > self.m:
            w = self.inverse.solve(np.concatenate([r, np.zeros(self.size - self.m)]))[:self.m]
        else:
            w = self.inverse.solve(r)
        if self.u is not None:
            w -= self.s * (float(self.u @ w) / self.den)
        return w

