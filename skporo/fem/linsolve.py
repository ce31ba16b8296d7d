"""Sparse direct solvers behind one small interface.

``make_solver(name)`` returns an object with ``factor(A)`` and ``solve(b)``. Backends:
``"superlu"`` (scipy, always available) and ``"pardiso"`` (MKL Pardiso through our own
ctypes wrapper; the MKL runtime comes with the ``fast`` extra's pypardiso). ``"auto"``
takes Pardiso when MKL is found. Systems are equilibrated
(row then column scaling by the largest entry) before factorization, since the blocks
differ by orders of magnitude (Pa vs m vs m/s).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla


def _equilibrate(A, overwrite: bool = False):
    """``(D_r A D_c, r, c)``: rows, then columns, scaled by their largest entry. With
    ``overwrite`` a CSR ``A`` is scaled in place (no copy of the matrix; same numbers)."""
    A = sps.csr_matrix(A) if not (overwrite and sps.isspmatrix_csr(A)) else A
    if not overwrite:
        A = A.copy()
    a = np.abs(A.data)
    r = 1.0 / np.maximum(np.maximum.reduceat(a, A.indptr[:-1]) if A.nnz else 0.0, 1e-300)
    r[np.diff(A.indptr) == 0] = 1.0 / 1e-300
    A.data *= np.repeat(r, np.diff(A.indptr))
    cmax = np.zeros(A.shape[1])
    np.maximum.at(cmax, A.indices, np.abs(A.data))
    c = 1.0 / np.maximum(cmax, 1e-300)
    A.data *= c[A.indices]
    return A, r, c


def _check_solution(A, x, b, name):
    """Debug mode: ``RuntimeError`` if the equilibrated system's residual exceeds 1e-8."""
    res = np.abs(A @ x - b).max() / max(np.abs(b).max(), 1e-300)
    if not res < 1e-8:
        raise RuntimeError(f"{name} solution residual {res:.2e} (relative) > 1e-8")


class SuperLU:
    """scipy's SuperLU (COLAMD ordering) on the equilibrated matrix; ``debug=True``
    checks the residual of every solution."""

    name = "superlu"

    def __init__(self, debug: bool = False):
        self.debug = debug

    def factor(self, A, overwrite: bool = False):
        """Factorize ``A`` (``overwrite``: ``A`` may be scaled in place)."""
        As, self.r, self.c = _equilibrate(A, overwrite)
        # SuperLU's ordering sees explicit zeros as structure: drop them, in a copy (with
        # overwrite, As shares its index arrays with the assembler's fixed pattern)
        As = sps.csr_matrix((As.data, As.indices.copy(), As.indptr.copy()), shape=As.shape)
        As.eliminate_zeros()
        self.lu = spla.splu(As.tocsc(), permc_spec="COLAMD")
        if self.debug:
            self.A = As

    def release(self):
        """Drop the factorization."""
        self.lu = None

    release_factor = release

    def solve(self, b):
        rhs = self.r * b
        x = self.lu.solve(rhs)
        if self.debug:
            _check_solution(self.A, x, rhs, "SuperLU")
        return self.c * x


def _mkl_rt():
    """The MKL runtime library (``libmkl_rt``): ``PYPARDISO_MKL_RT``, the library path,
    or the environment's ``lib`` (where the ``mkl`` wheel that pypardiso brings puts it)."""
    import ctypes
    import ctypes.util
    import glob
    import os
    import sys

    path = os.environ.get("PYPARDISO_MKL_RT") or ctypes.util.find_library("mkl_rt")
    candidates = [path] if path else sorted(
        glob.glob(f"{sys.prefix}/lib/libmkl_rt.so*") + glob.glob(f"{sys.prefix}/lib*/**/libmkl_rt*",
                                                                   recursive=True), key=len)
    for c in candidates:
        try:
            return ctypes.CDLL(c)
        except OSError:
            continue
    raise ImportError("MKL runtime (libmkl_rt) not found; install the 'fast' extra "
                      "(pypardiso, which brings mkl) or set PYPARDISO_MKL_RT")


#: MKL Pardiso ``iparm`` (0-based) set explicitly: ``iparm[0] = 1`` means "not the
#: defaults", which with MKL 2025 are reported to give wrong answers on matrices needing
#: pivoting (PyPardiso issue #87). Values for real nonsymmetric saddle-point matrices.
IPARM = {
    0: 1,     # use the values below
    1: 2,     # fill-in reducing ordering: METIS nested dissection
    7: 0,     # iterative refinement only where pivots were perturbed (2 steps then)
    9: 13,    # pivot perturbation 1e-13
    10: 1,    # nonsymmetric permutation and scaling (MC64)
    12: 1,    # maximum weighted matching
    17: -1,   # report the number of nonzeros in the factors
    34: 1,    # zero-based (C) indexing: our CSR arrays as they are
}


class Pardiso:
    """MKL Pardiso (real nonsymmetric, ``mtype = 11``) through a thin ctypes wrapper that
    keeps what a Newton loop reuses: the CSR index arrays (int32, zero-based, converted
    once per pattern), the symbolic analysis (phase 11, redone only when the pattern
    changes), the numeric factorization (phase 22) until the next :meth:`factor`; a
    :meth:`solve` is one back-substitution (phase 33) with no conversion.

    Memory: :meth:`factor` with ``overwrite=True`` scales the caller's matrix in place
    and keeps it (no copy); :meth:`release_factor` frees the numeric factors and keeps
    the analysis. (Single-precision factors with iterative refinement in double,
    ``iparm[27] = 1``, would halve the factors' memory, but the refinement diverged on
    the paper case's Jacobian at n = 128; not offered.)

    ``iparm`` as in :data:`IPARM`; ``debug=True`` checks the matrix (``iparm[26]``) and
    the residual of every solution (a ``RuntimeError`` above ``1e-8`` relative).
    """

    name = "pardiso"

    def __init__(self, debug: bool = False):
        import ctypes

        self._ct = ctypes
        lib = _mkl_rt()
        self._pardiso = lib.pardiso
        i32p = ctypes.POINTER(ctypes.c_int32)
        vp = ctypes.c_void_p
        self._pardiso.argtypes = [vp, i32p, i32p, i32p, i32p, i32p, vp, vp, vp, vp, i32p,
                                  vp, i32p, vp, vp, i32p]
        self._pardiso.restype = None
        self.pt = np.zeros(64, dtype=np.int64)
        self.iparm = np.zeros(64, dtype=np.int32)
        for k, v in IPARM.items():
            self.iparm[k] = v
        self.debug = debug
        if debug:
            self.iparm[26] = 1
        self._pattern = None
        self._factored = False
        self._n = 0
        self.analyses = 0
        self.factorizations = 0

    def _call(self, phase, data, b=None, x=None):
        ct = self._ct
        one = ct.c_int32(1)
        err = ct.c_int32(0)
        nrhs = ct.c_int32(1)
        self._pardiso(self.pt.ctypes.data, ct.byref(one), ct.byref(one),
                      ct.byref(ct.c_int32(11)), ct.byref(ct.c_int32(phase)),
                      ct.byref(ct.c_int32(self._n)),
                      data.ctypes.data, self._indptr.ctypes.data, self._indices.ctypes.data,
                      None, ct.byref(nrhs), self.iparm.ctypes.data, ct.byref(ct.c_int32(0)),
                      None if b is None else b.ctypes.data,
                      None if x is None else x.ctypes.data, ct.byref(err))
        if err.value != 0:
            raise RuntimeError(f"Pardiso error {err.value} in phase {phase}")

    def factor(self, A, overwrite: bool = False):
        """Factorize ``A``; ``overwrite``: ``A`` (CSR) may be scaled in place and kept
        (no copy of the matrix; the caller must not use it afterwards)."""
        As, self.r, self.c = _equilibrate(A, overwrite)
        As.sort_indices()
        indptr = As.indptr.astype(np.int32, copy=False)
        indices = As.indices.astype(np.int32, copy=False)
        new_pattern = (self._pattern is None or self._indptr.shape != indptr.shape
                       or self._indices.shape != indices.shape
                       or not (np.array_equal(self._indptr, indptr)
                               and np.array_equal(self._indices, indices)))
        if new_pattern and self._pattern is not None:
            self.release()
        self.A = As
        self.data = np.ascontiguousarray(As.data, dtype=np.float64)
        if new_pattern:
            self._indptr = np.ascontiguousarray(indptr)
            self._indices = np.ascontiguousarray(indices)
            self._n = As.shape[0]
            self._analyse(As)
        self._call(22, self.data)
        self._factored = True
        self.factorizations += 1

    def _analyse(self, As):
        """Phase 11: ordering and symbolic factorization."""
        self._call(11, self.data)
        self._pattern = True
        self.analyses += 1

    def solve(self, b):
        if not self._factored:
            raise RuntimeError("Pardiso.solve: no factorization (call factor first)")
        rhs = np.ascontiguousarray(self.r * b, dtype=np.float64)
        x = np.empty_like(rhs)
        self._call(33, self.data, rhs, x)
        if self.debug:
            _check_solution(self.A, x, rhs, "Pardiso")
        return self.c * x

    def release_factor(self):
        """Free the numeric factors (phase 0), keeping the analysis: call it before
        assembling the next matrix, so that the old factors and the new matrix are not
        held at the same time."""
        if self._factored:
            self._call(0, self.data)
            self._factored = False

    def release(self):
        """Free Pardiso's internal memory (phase -1) and the matrix."""
        if self._pattern is not None:
            self._call(-1, np.zeros(1))
            self.pt[:] = 0
            self._pattern = None
        self._factored = False
        self.A = self.data = None

    def __del__(self):
        try:
            self.release()
        except Exception:
            pass


def make_solver(name: str = "auto", debug: bool = False):
    """A linear solver by name: ``auto`` (Pardiso if MKL is available, else SuperLU),
    ``pardiso`` or ``superlu``; ``debug`` checks every solution's residual."""
    if name == "auto":
        try:
            return Pardiso(debug)
        except ImportError:
            return SuperLU(debug)
    if name == "superlu":
        return SuperLU(debug)
    if name == "pardiso":
        return Pardiso(debug)
    raise ValueError(f"unknown linear solver {name!r} (use auto, superlu or pardiso)")
