"""The distributed Jacobian and linear solver on PETSc (petsc4py).

Every rank assembles the Jacobian of its own elements in the global numbering (a CSR
over the rows it touches; :class:`skporo.fem.assembly.Assembler` with ``diagonal=False``),
and :meth:`Distribution.matrix` adds those values into one PETSc ``MPIAIJ`` matrix whose
rows are distributed by :class:`~skporo.parallel.partition.Numbering`. Entries of rows
another rank owns travel through PETSc's stash at assembly. The pattern is preallocated
once, from every rank's counts (an upper bound where two ranks touch one entry), and
each later Jacobian only zeroes and adds values (new nonzeros are an error).

The solver (:class:`PetscSolver`) is a KSP, ``preonly`` + LU with MUMPS by default, set
up after the defaults from the PETSc options database: ``PETSC_OPTIONS="-ksp_type gmres
-pc_factor_mat_solver_type superlu_dist"`` or a field split replace it without code. With
``-pc_type fieldsplit`` the solver defines two splits: ``momentum`` (the ``u`` and ``v``
blocks) and ``constraint`` (``p`` and ``iota``), so ``-pc_fieldsplit_type schur`` and
``-fieldsplit_momentum_...`` / ``-fieldsplit_constraint_...`` options apply
(docs/distributed.md).
"""

from __future__ import annotations

import numpy as np

from .partition import Numbering


def _petsc():
    try:
        from petsc4py import PETSc
    except ImportError as exc:
        raise ImportError("the petsc backend needs petsc4py (see the README, "
                          "'Distributed runs')") from exc
    return PETSc


class Distribution:
    """The rows of this rank, and the collective operations on global vectors.

    ``comm``: mpi4py communicator; ``owner``: owning rank of every global dof
    (:func:`~skporo.parallel.partition.dof_owners`)."""

    def __init__(self, comm, owner):
        self.comm = comm
        self.rank, self.size = comm.rank, comm.size
        self.numbering = Numbering(owner, comm.size)
        self.N = owner.size
        self.start, self.stop = self.numbering.ranges[self.rank]
        self.counts = [b - a for a, b in self.numbering.ranges]
        #: global dofs of this rank's rows, in PETSc order
        self.rows = self.numbering.order[self.start:self.stop]
        self._mat = None
        self.splits = {}

    def set_splits(self, blocks: dict):
        """The field splits for ``-pc_type fieldsplit``: split name -> global dof ranges
        (slices); kept as this rank's rows in the PETSc numbering."""
        for name, slices in blocks.items():
            g = np.concatenate([np.arange(s.start, s.stop) for s in slices])
            rows = np.sort(self.numbering.index[g])
            self.splits[name] = rows[(rows >= self.start) & (rows < self.stop)]

    # -- vectors ------------------------------------------------------------------------
    def reduce(self, R):
        """``R`` summed over the ranks, in place (every rank's part of a residual)."""
        from mpi4py import MPI

        self.comm.Allreduce(MPI.IN_PLACE, R, op=MPI.SUM)
        return R

    def gather(self, own):
        """The global vector (global order) from every rank's rows (PETSc order)."""
        from mpi4py import MPI

        buf = np.empty(self.N)
        self.comm.Allgatherv(np.ascontiguousarray(own, dtype=float),
                             [buf, self.counts, None, MPI.DOUBLE])
        return buf[self.numbering.index]

    def any(self, flag) -> bool:
        """Whether ``flag`` holds on some rank."""
        return bool(self.comm.allreduce(bool(flag)))

    def first(self, item):
        """The first non-None of every rank's ``item`` (by rank), on every rank."""
        return next((v for v in self.comm.allgather(item) if v is not None), None)

    # -- the matrix ---------------------------------------------------------------------
    def matrix(self, K, fixed) -> DistributedJacobian:
        """The global Jacobian: ``K`` (this rank's elements' part, CSR in the global
        numbering, fixed rows and columns zeroed) summed over the ranks, with 1 on the
        diagonal of the fixed dofs ``fixed``."""
        PETSc = _petsc()
        if self._mat is None or self._mat[1] is not K.indices:
            self._setup(K, PETSc)
        A = self._mat[0]
        A.zeroEntries()
        A.setValuesIJV(self._indptr, self._cols, K.data, addv=PETSc.InsertMode.ADD_VALUES,
                       rowmap=self._rowmap)
        diag = np.zeros(self.stop - self.start)
        isfix = np.zeros(self.N, dtype=bool)
        isfix[fixed] = True
        diag[isfix[self.rows]] = 1.0
        own = np.arange(self.start, self.stop, dtype=PETSc.IntType)
        A.setValuesIJV(np.arange(own.size + 1, dtype=PETSc.IntType), own, diag,
                       addv=PETSc.InsertMode.ADD_VALUES, rowmap=own)
        A.assemble()
        bad = np.nonzero(~np.isfinite(K.data))[0]
        row = None
        if bad.size:
            row = int(np.searchsorted(K.indptr, bad[0], "right") - 1)
        return DistributedJacobian(self, A, self.first(row))

    def _setup(self, K, PETSc):
        """Preallocate the PETSc matrix for the pattern of ``K`` (every rank's)."""
        idx = self.numbering.index
        owner = self.numbering.owner
        counts = np.diff(K.indptr)
        touched = np.nonzero(counts)[0]
        self._rowmap = idx[touched].astype(PETSc.IntType)
        self._indptr = np.append(K.indptr[touched], K.indptr[-1]).astype(PETSc.IntType)
        self._cols = idx[K.indices].astype(PETSc.IntType)
        rows = np.repeat(np.arange(self.N), counts)
        same = owner[rows] == owner[K.indices]
        dn = np.bincount(idx[rows[same]], minlength=self.N).astype(np.int64)
        on = np.bincount(idx[rows[~same]], minlength=self.N).astype(np.int64)
        del rows, same
        dn[self.start:self.stop] += 1                       # the diagonal
        self.reduce_int(dn)
        self.reduce_int(on)
        n = self.stop - self.start
        d = np.minimum(dn[self.start:self.stop], n).astype(PETSc.IntType)
        o = np.minimum(on[self.start:self.stop], self.N - n).astype(PETSc.IntType)
        A = PETSc.Mat().createAIJ(size=((n, self.N), (n, self.N)), nnz=(d, o),
                                  comm=self.comm)
        A.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
        self._mat = (A, K.indices)

    def reduce_int(self, a):
        from mpi4py import MPI

        self.comm.Allreduce(MPI.IN_PLACE, a, op=MPI.SUM)
        return a

    def destroy(self):
        if self._mat is not None:
            self._mat[0].destroy()
            self._mat = None


class DistributedJacobian:
    """The assembled global Jacobian (a PETSc matrix) with what Newton asks of a
    Jacobian: :meth:`nonfinite_row` and :meth:`abs_product`."""

    def __init__(self, dist, mat, bad_row):
        self.dist, self.mat, self._bad = dist, mat, bad_row
        self.shape = (dist.N, dist.N)

    def nonfinite_row(self):
        """A global row with a non-finite entry (the same on every rank), or None."""
        return self._bad

    def abs_product(self, v):
        """``|K| v`` for a global vector ``v >= 0`` (global order, on every rank)."""
        ai, aj, av = self.mat.getValuesCSR()
        vp = v[self.dist.numbering.order]
        with np.errstate(invalid="ignore", over="ignore"):
            prod = np.abs(av) * vp[aj]
        own = np.add.reduceat(prod, ai[:-1]) if prod.size else np.zeros(ai.size - 1)
        own[np.diff(ai) == 0] = 0.0
        return self.dist.gather(own)


class PetscSolver:
    """A PETSc KSP on the distributed Jacobian: ``preonly`` + LU (MUMPS) unless the
    options database says otherwise. ``factor(K)`` sets up (factorizes) the operator,
    reusing the symbolic analysis while the pattern stays; ``solve(b)`` takes and
    returns global vectors (global order, the same on every rank). ``debug=True`` checks
    every solution's residual (``RuntimeError`` above 1e-8 relative)."""

    name = "petsc"

    def __init__(self, dist, debug: bool = False):
        PETSc = _petsc()
        self.PETSc, self.dist, self.debug = PETSc, dist, debug
        ksp = PETSc.KSP().create(dist.comm)
        ksp.setType("preonly")
        pc = ksp.getPC()
        pc.setType("lu")
        pc.setFactorSolverType("mumps")
        ksp.setFromOptions()
        if pc.getType() == "fieldsplit":
            for name, rows in dist.splits.items():
                pc.setFieldSplitIS((name, PETSc.IS().createGeneral(
                    rows.astype(PETSc.IntType), comm=dist.comm)))
        self.ksp = ksp
        self.A = None
        self.factorizations = 0

    def factor(self, K, overwrite: bool = False):
        self.A = K.mat
        self.ksp.setOperators(K.mat)
        try:
            self.ksp.setUp()
        except self.PETSc.Error as exc:
            raise RuntimeError(f"PETSc factorization failed (error {exc.ierr}; "
                               f"{self.ksp.getPC().getFactorSolverType()})") from None
        self.factorizations += 1
        self._vecs = K.mat.createVecs()

    def solve(self, b, rtol=None):
        """``K^-1 b`` (``rtol`` is not used: the KSP's own tolerances apply)."""
        x, rhs = self._vecs
        rhs.setArray(np.ascontiguousarray(b[self.dist.rows], dtype=float))
        self.ksp.solve(rhs, x)
        reason = self.ksp.getConvergedReason()
        if reason < 0:
            raise RuntimeError(f"PETSc KSP did not converge (reason {reason})")
        if self.debug:
            r = rhs.duplicate()
            self.A.mult(x, r)
            r.axpy(-1.0, rhs)
            res = r.norm(self.PETSc.NormType.INFINITY) / max(rhs.norm(
                self.PETSc.NormType.INFINITY), 1e-300)
            if not res < 1e-8:
                raise RuntimeError(f"PETSc solution residual {res:.2e} (relative) > 1e-8")
        return self.dist.gather(x.getArray(readonly=True))

    def release_factor(self):
        """Kept: the next :meth:`factor` refactorizes in place (MUMPS holds its factors
        until then)."""

    def release(self):
        self.ksp.reset()
        self.A = None
