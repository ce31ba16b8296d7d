"""The block upper-triangular preconditioner (:class:`BlockPreconditioner`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np
import scipy.sparse as sps

from .amg import _BlockSolver
from .modes import MassMoments, mass_fraction
from .options import KrylovOptions
from .schur import _Schur
from .sparse import decoupled_rows, double, matvec, row_view

if TYPE_CHECKING:
    from collections.abc import Mapping

    from ...typing import Array
    from .modes import Modes


class BlockPreconditioner:
    """The block upper-triangular preconditioner of ``K`` (module docstring).

    Parameters
    ----------
    K : scipy.sparse matrix
        The Jacobian (CSR, constraints as identity rows).
    blocks : dict
        Block name (:class:`~skporo.fem.layout.Layout` names) -> slice.
    modes : dict
        Momentum block name -> ``(modes (n_block, k), dim)``: near-nullspace and nodal
        block size.
    options : KrylovOptions
    mass : dict, optional
        Momentum block name -> :class:`MassMoments` (the ``harmonic`` Schur
        approximation needs them).
    dim : int, optional
        Spatial dimension (``schur_solver="auto"`` depends on it); None: from the
        rigid-body modes of the ``u`` block.

    Attributes
    ----------
    theta, alpha : dict
        Per momentum block (``harmonic`` only): the mass fraction of each diagonal entry
        and the mass coefficients per region found (:func:`mass_fraction`).
    """

    def __init__(self, K: sps.spmatrix, blocks: Mapping[str, slice], modes: Modes,
                 options: KrylovOptions, mass: Mapping[str, MassMoments] | None = None,
                 dim: int | None = None) -> None:
        K = sps.csr_matrix(K)
        n = K.shape[0]
        self.decoupled = decoupled_rows(K)     # identity rows (chunked: no row indices)
        self._dinv = 1.0 / double(K.diagonal()[self.decoupled])
        mom = [nm for nm in blocks if nm.split(":")[0] in ("u", "v")]
        con = [nm for nm in blocks if nm.split(":")[0] in ("p", "iota")]
        self.ic = (np.concatenate([np.arange(blocks[nm].start, blocks[nm].stop) for nm in con])
                   if con else np.zeros(0, dtype=int))
        isdec = np.zeros(n, dtype=bool)
        isdec[self.decoupled] = True
        self.mom, self.con, self.blocks = mom, con, blocks
        self.local_dec = {nm: np.nonzero(isdec[blocks[nm]])[0] for nm in mom}
        # the rows of each block: views of K's arrays (no copies), for the products
        self.rows = {nm: row_view(K, blocks[nm]) for nm in mom + con}
        self.theta: dict[str, Array] = {}
        self.alpha: dict[str, Array] = {}
        harmonic = options.schur == "harmonic" and self.ic.size
        if harmonic and (mass is None or any(nm not in mass for nm in mom)):
            missing = [nm for nm in mom if mass is None or nm not in mass]
            raise ValueError(f"Schur approximation 'harmonic' needs the mass moments of "
                             f"the blocks {', '.join(missing)} (Krylov.from_discretization "
                             "builds them)")
        self.solvers: dict[str, _BlockSolver] = {}
        for nm in mom:
            s = blocks[nm]
            Kb = double(K[s, s])                     # (the values of K may be float32)
            if harmonic:
                mm = cast("Mapping[str, MassMoments]", mass)[nm]    # checked above
                self.theta[nm], self.alpha[nm] = mass_fraction(Kb, mm, self.local_dec[nm])
            B, nodal = modes[nm]                     # (not `dim`: the space's, below)
            Kb.eliminate_zeros()                     # Kb is a copy: the solver's own
            self.solvers[nm] = _BlockSolver(Kb, B, nodal, options.momentum,
                                            self.local_dec[nm], self.rows[nm], s.start)
            del Kb
        nodes = {nm: getattr((mass or {}).get(nm), "nodes", None) for nm in mom}
        if dim is None:     # from the rigid-body modes: 3 in 2D, 6 in 3D
            dim = 3 if any(nm.split(":")[0] == "u" and modes[nm][0].shape[1] == 6
                           for nm in mom) else 2
        self.schur = (_Schur(K, blocks, mom, con, options.schur, isdec, self.theta, nodes,
                             options.schur_solver, dim) if self.ic.size else None)

    def stored_bytes(self) -> dict[str, int]:
        """Memory [B] the preconditioner holds, by part: ``"amg"`` (every level's matrix
        and transfer operators; level 0's matrix is the Jacobian's rows where the V-cycle
        works on them, :data:`~skporo.fem.krylov.amg.ROW_LEVEL`, and only their
        positions are counted), ``"schur"`` (the factors, counted as 12 B per nonzero,
        and their permutations) and ``"lu"`` (exact momentum factors, if any); the
        matrix's rows are views of the Jacobian's (not counted)."""
        out = {"amg": 0, "schur": 0, "lu": 0}
        for sv in self.solvers.values():
            if hasattr(sv, "_ml"):
                out["amg"] += sv.stored_bytes()
            else:
                out["lu"] += 12 * sv._lu.nnz
        if self.schur is not None:
            out["schur"] = self.schur.stored_bytes()
        return out

    def apply(self, r: Array) -> Array:
        """``P^{-1} r`` (unscaled unknowns and rows): the identity rows exactly, then
        ``S``, then the momentum blocks in order, each with the parts of ``z`` found so
        far moved to its right-hand side (products with the block's rows of ``K``, the
        block's own part of ``z`` still zero)."""
        z = np.zeros_like(r)
        if self.decoupled.size:
            z[self.decoupled] = self._dinv * r[self.decoupled]
        if self.schur is not None:
            rc = np.concatenate([r[self.blocks[nm]] for nm in self.con])
            if self.decoupled.size:
                rc -= np.concatenate([matvec(self.rows[nm], z) for nm in self.con])
            z[self.ic] = self.schur.solve(rc)
        for nm in self.mom:
            s = self.blocks[nm]
            zb = self.solvers[nm].apply(r[s] - matvec(self.rows[nm], z))
            dec = self.local_dec[nm]
            zb[dec] = z[s][dec]                     # solved exactly above
            z[s] = zb
        return z

