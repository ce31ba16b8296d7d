"""The Krylov linear solver (:class:`Krylov`): GMRES with the block preconditioner, with
the interface of the direct solvers."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, cast

import numpy as np
import scipy.sparse as sps

from ...errors import LinearSolverError
from .block import BlockPreconditioner
from .gmres import fgmres
from .modes import MassMoments, momentum_modes
from .options import KrylovOptions
from .sparse import _csr_bytes, matvec, to_single

if TYPE_CHECKING:
    from collections.abc import Mapping

    from ...typing import Array
    from ..discretization import Discretization
    from .modes import Modes


class Krylov:
    """GMRES with the block preconditioner (module docstring), with the interface of
    the direct solvers (:mod:`skporo.fem.linsolve`): :meth:`factor` builds the
    preconditioner and keeps the matrix, :meth:`solve` ``(b, rtol)`` iterates.

    Parameters
    ----------
    blocks : dict
        Block name -> slice of the unknowns (:class:`~skporo.fem.layout.Layout`).
    modes : dict
        Momentum block name -> ``(near-nullspace (n_block, k), dim)``
        (:meth:`from_discretization` builds them).
    options : KrylovOptions, optional
    mass : dict, optional
        Momentum block name -> :class:`MassMoments` (needed by ``schur="harmonic"``, the
        default; :meth:`from_discretization` builds them).
    debug : bool
        Every solve to :attr:`KrylovOptions.rtol` whatever ``rtol`` it is given, and its
        residual checked (``RuntimeError`` above 1e-8 relative, as the direct solvers').

    Attributes
    ----------
    builds : int
        Preconditioner builds (``factor`` calls).
    solves, iterations : int
        Solves and GMRES iterations in all.
    last_iterations : int
        Iterations of the last solve.
    setup_s : float
        Wall time [s] of the builds.
    """

    name = "krylov"

    def __init__(self, blocks: Mapping[str, slice], modes: Modes,
                 options: KrylovOptions | None = None, debug: bool = False,
                 mass: Mapping[str, MassMoments] | None = None) -> None:
        self.blocks, self.modes = dict(blocks), dict(modes)
        self.mass = None if mass is None else dict(mass)
        self.options = KrylovOptions() if options is None else options
        self.debug = debug
        self.builds = self.solves = self.iterations = self.last_iterations = 0
        self.setup_s = 0.0
        self.history: list[int] = []
        self.A: sps.csr_matrix | None = None
        self.prec: BlockPreconditioner | None = None
        self.schur_method: str | None = None

    @property
    def factorizations(self) -> int:
        """Preconditioner builds (:attr:`builds`, under the direct solvers' name)."""
        return self.builds

    @classmethod
    def from_discretization(cls, disc: Discretization, options: KrylovOptions | None = None,
                            debug: bool = False) -> Krylov:
        """The solver for the layout of ``disc``
        (:class:`~skporo.fem.discretization.Discretization`): its block slices, the
        rigid-body modes of ``u`` and the constant modes of each ``v``."""
        L = disc.layout
        blocks = {nm: L.slice(nm) for nm in L.fields}
        return cls(blocks, momentum_modes(disc), options, debug,
                   MassMoments.of_discretization(disc))

    def factor(self, A: sps.spmatrix, overwrite: bool = False) -> None:
        """Build the preconditioner of ``A`` and keep ``A`` for the products (CSR;
        ``overwrite``: ``A`` may be kept as it is, not copied; with
        :attr:`KrylovOptions.matrix` ``"single"`` a CSR ``A`` is rounded in place first,
        its float64 values replaced, so that the caller's reference does not keep them
        alive)."""
        t0 = time.perf_counter()
        if not overwrite:
            A = sps.csr_matrix(A, copy=True)
        elif not sps.isspmatrix_csr(A):
            A = sps.csr_matrix(A)
        self.release_factor()
        if self.options.matrix == "single":     # before the build: no double values kept
            to_single(A, release=True)          # A: the caller's to overwrite, or our copy
        self.prec = BlockPreconditioner(A, self.blocks, self.modes, self.options, self.mass)
        self.schur_method = None if self.prec.schur is None else self.prec.schur.method
        a, ip = A.data, A.indptr[:-1]                # max |a| per row, without |A.data|
        rmax = (np.maximum(np.maximum.reduceat(a, ip), -np.minimum.reduceat(a, ip)) if A.nnz
                else np.zeros(A.shape[0]))
        rmax[np.diff(A.indptr) == 0] = 1.0
        self.r = 1.0 / np.where(rmax > 0, rmax, 1.0).astype(np.float64)
        del a, ip, rmax
        self.A = A
        self.builds += 1
        self.setup_s += time.perf_counter() - t0

    def stored_bytes(self) -> dict[str, int]:
        """Memory [B] the solver holds: ``"matrix"`` (the Jacobian kept for the
        products: values, column indices and row pointers; the values 4 B each with
        ``matrix="single"``, 8 B with ``"double"``; the indices of an assembled
        Jacobian are the assembler's pattern's, shared) and the preconditioner's parts
        (:meth:`BlockPreconditioner.stored_bytes`); zeros before :meth:`factor`."""
        out = {"matrix": _csr_bytes(self.A), "amg": 0, "schur": 0, "lu": 0}
        if self.prec is not None:
            out.update(self.prec.stored_bytes())
        return out

    def release_factor(self) -> None:
        """Drop the preconditioner and the matrix (Newton calls it before assembling the
        next Jacobian)."""
        self.A = self.prec = None

    release = release_factor

    def solve(self, b: Array, rtol: float | None = None) -> Array:
        """``A^{-1} b`` to the relative residual ``rtol`` (module docstring; ``None`` or
        ``0``: :attr:`KrylovOptions.rtol`); :class:`~skporo.errors.LinearSolverError`
        if GMRES does not reach it in :attr:`KrylovOptions.maxiter` iterations."""
        if self.prec is None:
            raise RuntimeError("Krylov.solve: no preconditioner (call factor first)")
        o = self.options
        goal = o.rtol if (rtol is None or rtol <= 0 or self.debug) else rtol
        A, r, prec = cast("sps.csr_matrix", self.A), self.r, self.prec    # set with prec
        x, its, res = fgmres(lambda z: r * matvec(A, z), lambda v: prec.apply(v / r),
                             r * np.asarray(b, dtype=float), goal, o.restart, o.maxiter,
                             flexible=False)
        self.solves += 1
        self.iterations += its
        self.last_iterations = its
        self.history.append(its)
        if not res <= goal:
            raise LinearSolverError(
                f"linear solver 'krylov' (GMRES, restart {o.restart}, {o.momentum}/"
                f"{o.schur} preconditioner) did not converge: relative residual "
                f"{res:.2e} > {goal:.1e} after {its} iterations")
        if self.debug:   # as linsolve's debug check (not imported: no circle)
            rb = r * b
            res = np.abs(r * matvec(A, x) - rb).max() / max(np.abs(rb).max(), 1e-300)
            if not res < 1e-8:
                raise RuntimeError(f"Krylov solution residual {res:.2e} (relative) > 1e-8")
        return x
